//! Experiments on the simulated platform: single closed-loop runs ([`simulate`](mod@simulate)),
//! data collection with excitation ([`collect`](mod@collect)) and the PID gain search
//! ([`tune_pid`](mod@tune_pid)), and the generalisation experiments with and without the
//! vibration compensation ([`generalisation`](mod@generalisation)), and sensor faults in the
//! closed loop ([`faults`](mod@faults)); [`diagnostics`](mod@diagnostics) of a run's PWM and of
//! its components at the vibration frequency, and the split of its angle offset (true minus
//! gyro-integrated) into its sources ([`angle_offset`](mod@angle_offset)).
//!
//! Controllers are chosen as data ([`controller::ControllerSpec`]) so settings can come from a
//! config file and be stored in a dataset's metadata.

pub mod angle_offset;
pub mod collect;
pub mod controller;
pub mod diagnostics;
pub mod excitation;
pub mod faults;
pub mod generalisation;
pub mod simulate;
pub mod tune_pid;

pub use angle_offset::{AngleOffset, angle_offset};
pub use collect::{
    BoxedController, CollectSettings, CollectedRun, Condition, Dataset, RunContext, collect,
    collect_with, spec_controller,
};
pub use controller::{ControllerKind, ControllerSpec};
pub use diagnostics::{FrequencyComponent, RunDiagnostics};
pub use excitation::{ExcitationSettings, ExcitationSignal, Excited};
pub use faults::{ControllerUnderTest, FaultRow, FaultSettings, fault_experiment};
pub use generalisation::{
    GeneralisationReport, GeneralisationRow, GeneralisationSettings, GeneralisationTest, RowKind,
    generalisation, generalisation_with,
};
pub use simulate::{
    SimulateResult, SimulateSettings, simulate, simulate_with, simulate_with_faults,
    simulate_with_schedule,
};
pub use tune_pid::{
    GainEvaluation, TuneOutcome, TuneSettings, Verdict, evaluate_pid, tune_pid,
    tune_pid_with_progress,
};
