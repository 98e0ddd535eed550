//! System identification of the platform from `collect` datasets, and the model directory.
//!
//! - [`data`]: reading a dataset (metadata and CSV, with their SHA-256), or making one of runs
//!   recorded elsewhere ([`LoadedDataset::from_runs`]).
//! - [`features`]: the [`Formulation`]s and their feature specs; [`PlatformSeries`], what the
//!   controller measures over a recorded run (bias-corrected rates, gyro-integrated angles).
//! - [`fit`]: [`IdentifySettings`] and [`identify`], with held-out one-step and multi-step
//!   errors of the rate and the angle.
//! - [`model_dir`]: [`write_model`] / [`read_model`] (`model.json` + LightGBM `trees.txt`,
//!   and `compensation.json` when fitted).
//! - [`compensation`]: the paper's compensation of a model, fitted from datasets of other
//!   vibration conditions ([`fit_compensation`]).
//!
//! The model is a [`sampo_core::learned::IntegratedNarx`]: the regressor predicts the rate, the
//! state carries the integrated angle (which the MPC's cost acts on), and the training rows and
//! the controller's rollouts are built by the same feature code.
//!
//! From runs of your own (here recorded from the simulator; a rig's log has the same shape:
//! per control step the PWM applied and the two readings at its end) to an EM-MPC:
//!
//! ```
//! use inertial_platform::control::{EmMpc, EmMpcSettings, Pid, RunSettings, run_closed_loop};
//! use inertial_platform::experiments::{Condition, ExcitationSettings, Excited};
//! use inertial_platform::identify::{
//!     IdentifySettings, LoadedDataset, RecordedRun, RecordedStep, TreeSettings, identify,
//! };
//! use inertial_platform::plant::{NoiseSettings, PlantParams, Simulator};
//!
//! let plant = PlantParams { inertia: 2e-3, ..PlantParams::default() };
//! let condition = Condition::new(6.0, 4.8);
//! let settings = RunSettings { duration_s: 6.0, ..RunSettings::default() };
//! let mut runs = Vec::new();
//! for seed in 1..=2 {
//!     let mut sim = Simulator::new(plant, condition.vibration(), NoiseSettings::ON, seed)?;
//!     // The PWM must move for the model to learn its effect: add an excitation.
//!     let mut pid = Excited::new(Pid::default(), ExcitationSettings::default(), seed)?;
//!     let run = run_closed_loop(&mut sim, &mut pid, &settings)?;
//!     let steps = run.trajectory.iter().map(|r| RecordedStep { pwm: r.u, y_p: r.y_p, y_b: r.y_b });
//!     runs.push(RecordedRun { condition, seed, steps: steps.collect() });
//! }
//! let dataset = LoadedDataset::from_runs(plant, runs)?;
//! // The linear part alone (no residual trees): quick.
//! let residual = TreeSettings { n_estimators: 0, ..TreeSettings::residual() };
//! let identified = identify(&[dataset], &IdentifySettings { residual, ..Default::default() })?;
//! assert_eq!(identified.record.plant, plant);
//! let mpc = EmMpc::new(identified.model, EmMpcSettings::default())?;
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod compensation;
pub mod data;
pub mod error;
pub mod features;
pub mod fit;
pub mod model_dir;
pub mod regressor;

pub use compensation::{
    COMPENSATION_FILE, CompensationFitSettings, FittedCompensation, fit_compensation,
};
pub use data::{DataFile, LoadedDataset, RecordedRun, RecordedStep, parse_dataset, read_dataset};
pub use error::{IdentifyError, IdentifyResult};
pub use features::{Formulation, PlatformSeries, narx_spec, paper_spec};
pub use fit::{
    Identified, IdentifySettings, MAX_TREES, PredictionErrors, RunRole, TrainingRecord,
    TreeSettings, identify,
};
pub use model_dir::{
    LoadedModel, MODEL_FILE, ModelExpectations, TREES_FILE, parse_model, plant_mismatch,
    read_model, write_model, write_model_with,
};
pub use regressor::{PlatformModel, PlatformRegressor};
