//! The job list of a `reproduce` run and what each job returns.
//!
//! A [`Job`] is pure in its inputs: it depends on the settings and on the artifacts it names
//! (datasets, models, tuned gains, recorded situations), which are themselves deterministic
//! functions of the settings, so any shard computes them identically. Outputs are plain data
//! ([`JobOutput`]) serialised into a shard's `jobs.json`.

use serde::{Deserialize, Serialize};

use super::settings::{PAPER_CONDITION, ReproduceSettings};
use crate::control::{AdaptiveCompensationStats, CompensationKind, EmMpcPreset, PidGains};
use crate::experiments::diagnostics::RunDiagnostics;
use crate::experiments::faults::ControllerFault;
use crate::experiments::generalisation::GeneralisationTest;
use crate::experiments::{Condition, FaultRow};
use crate::identify::{Formulation, PredictionErrors};
use crate::plant::SensorFault;

/// Which data a model is identified on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ModelSource {
    /// The collect grid (16 conditions in the full run).
    Grid,
    /// The paper's condition (8, 4.8) alone (Section 4.3's main model).
    PaperCondition,
}

impl ModelSource {
    /// The name in reports.
    pub fn name(self) -> &'static str {
        match self {
            Self::Grid => "grid",
            Self::PaperCondition => "(8, 4.8) alone",
        }
    }
}

/// The controller of a row.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ControllerChoice {
    /// The PID with `tune-pid`'s gains for the row's condition.
    Pid,
    /// The EM-MPC on a model (its PID, until the vibration locks, with the same gains).
    EmMpc {
        /// The model's formulation.
        formulation: Formulation,
        /// The settings preset.
        preset: EmMpcPreset,
        /// The model's data.
        model: ModelSource,
        /// The compensation in the rollouts (the paper's is fitted on the grid data).
        compensation: CompensationKind,
    },
}

impl ControllerChoice {
    /// The EM-MPC without compensation.
    pub fn em_mpc(formulation: Formulation, preset: EmMpcPreset, model: ModelSource) -> Self {
        Self::EmMpc {
            formulation,
            preset,
            model,
            compensation: CompensationKind::None,
        }
    }

    /// This controller with `compensation` (the PID has none).
    pub fn compensated(self, compensation: CompensationKind) -> Self {
        match self {
            Self::Pid => Self::Pid,
            Self::EmMpc {
                formulation,
                preset,
                model,
                ..
            } => Self::EmMpc {
                formulation,
                preset,
                model,
                compensation,
            },
        }
    }

    /// A short label, e.g. `EM-MPC tuned, hybrid (grid)`.
    pub fn label(&self) -> String {
        match self {
            Self::Pid => "PID, tune-pid's gains".to_owned(),
            Self::EmMpc {
                formulation,
                preset,
                model,
                compensation,
            } => {
                let preset = match preset {
                    EmMpcPreset::Paper => "paper",
                    EmMpcPreset::Tuned => "tuned",
                };
                let comp = match compensation {
                    CompensationKind::None => String::new(),
                    CompensationKind::Paper => ", paper's compensation".to_owned(),
                    CompensationKind::Adaptive => ", ours (adaptive)".to_owned(),
                    other => format!(", {}", other.name()),
                };
                format!(
                    "EM-MPC {preset}, {} ({}){comp}",
                    formulation.name(),
                    model.name()
                )
            }
        }
    }
}

/// An experiment of the report (the `experiment` field of `results.json`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Experiment {
    /// PID vs EM-MPC per condition (Section 4.2, Fig. 4).
    Control,
    /// The paper preset on each formulation at the paper's condition.
    Formulations,
    /// The model identified at the paper's condition alone at other conditions (Section 4.3,
    /// Fig. 6).
    Generalisation,
}

impl Experiment {
    /// The name in `results.json`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Control => "control",
            Self::Formulations => "formulations",
            Self::Generalisation => "generalisation",
        }
    }
}

/// A scripted change of the plant during a row's runs.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PlantChange {
    /// The plant as configured.
    #[default]
    None,
    /// The friction times `scale` from `at_s` on.
    Friction {
        /// Time of the change, s.
        at_s: f64,
        /// Factor on the friction.
        scale: f64,
    },
}

impl PlantChange {
    /// A label for reports, e.g. `friction x1.5 from 7 s` (`None` for no change).
    pub fn label(&self) -> Option<String> {
        match *self {
            Self::None => None,
            Self::Friction { at_s, scale } => Some(format!("friction x{scale} from {at_s} s")),
        }
    }

    /// The generalisation experiment's test at `condition` with this change.
    pub fn test(&self, condition: Condition) -> GeneralisationTest {
        match *self {
            Self::None => GeneralisationTest::at(condition.amplitude_deg, condition.frequency_hz),
            Self::Friction { at_s, scale } => GeneralisationTest::friction_change(
                condition.amplitude_deg,
                condition.frequency_hz,
                at_s,
                scale,
            ),
        }
    }
}

/// One row of the results: an experiment, a condition, a plant change and a controller, over
/// the seeds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RowSpec {
    /// The experiment.
    pub experiment: Experiment,
    /// The vibration condition.
    pub condition: Condition,
    /// The plant's scripted change (generalisation rows only).
    #[serde(default)]
    pub plant: PlantChange,
    /// The controller.
    pub controller: ControllerChoice,
}

impl RowSpec {
    /// Whether both rows run the same closed loop (the experiment is only a label).
    pub fn same_run(&self, other: &Self) -> bool {
        self.condition == other.condition
            && self.plant == other.plant
            && self.controller == other.controller
    }
}

/// A parameter of the Fig. 5 sweeps.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Sweep {
    /// Sample number M_s (with the sample sweep's elite number).
    Samples(usize),
    /// Elite number (M_s = 50, phi 0.02).
    Elites(usize),
    /// Rank slope phi (M_s = 50, 40 elites).
    Phi(f64),
}

impl Sweep {
    /// The sweep's name (CSV file and figure panel).
    pub fn parameter(&self) -> &'static str {
        match self {
            Self::Samples(_) => "samples",
            Self::Elites(_) => "elites",
            Self::Phi(_) => "phi",
        }
    }

    /// The swept value.
    pub fn value(&self) -> f64 {
        match *self {
            Self::Samples(m) => m as f64,
            Self::Elites(e) => e as f64,
            Self::Phi(phi) => phi,
        }
    }

    /// (samples, elites, phi) of the optimisation.
    pub fn parameters(&self, elites_of_sample_sweep: usize) -> (usize, usize, f64) {
        match *self {
            Self::Samples(m) => (m, elites_of_sample_sweep, 0.02),
            Self::Elites(e) => (50, e, 0.02),
            Self::Phi(phi) => (50, 40, phi),
        }
    }
}

/// What fails in a job of the fault section.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FaultCase {
    /// A gyro.
    Sensor(SensorFault),
    /// The EM-MPC's model or clock.
    Controller(ControllerFault),
}

/// The controller of a job of the fault section.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FaultController {
    /// The PID with tune-pid's gains at the paper's condition.
    Pid,
    /// The tuned EM-MPC on the grid's hybrid model (its PID with the same gains).
    EmMpc,
}

impl FaultController {
    /// The name in the fault table.
    pub fn name(self) -> &'static str {
        match self {
            Self::Pid => "pid",
            Self::EmMpc => "em-mpc",
        }
    }
}

/// One unit of work.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Job {
    /// The PID search at a condition (its gains are an artifact the rows use).
    TunePid {
        /// The condition.
        condition: Condition,
    },
    /// A model's held-out errors (and, for the hybrid on the grid, the Fig. 3 trace).
    Identification {
        /// The formulation.
        formulation: Formulation,
        /// The data.
        model: ModelSource,
    },
    /// One closed-loop run of a row.
    ClosedLoop {
        /// The row.
        row: RowSpec,
        /// The seed.
        seed: u64,
        /// Keep the trajectory (for a figure).
        record: bool,
    },
    /// One learning curve of Fig. 5.
    LearningCurve {
        /// The swept parameter and its value.
        sweep: Sweep,
    },
    /// One row of the fault section: a fault against a controller.
    Fault {
        /// What fails.
        fault: FaultCase,
        /// The controller.
        controller: FaultController,
    },
}

/// What a [`Job::TunePid`] found.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TuneOutput {
    /// The gains the rows use: the best accepted ones, else the defaults.
    pub gains: PidGains,
    /// Whether the search accepted any gains.
    pub accepted: bool,
    /// Mean |theta| of the best gains, deg.
    pub best_deg: Option<f64>,
    /// Mean |theta| of the default PID, deg.
    pub default_pid_deg: f64,
    /// Mean |theta| with the PWM held at 50, deg.
    pub hold_deg: f64,
}

/// One time of the Fig. 3 trace.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TracePoint {
    /// Time, s.
    pub t_s: f64,
    /// PWM applied from this time on.
    pub pwm: f64,
    /// Measured platform rate one step later, deg/s.
    pub measured_dps: f64,
    /// The model's one-step prediction of it, deg/s.
    pub predicted_dps: f64,
}

/// What a [`Job::Identification`] measured.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IdentificationOutput {
    /// Training rows.
    pub training_rows: usize,
    /// Held-out errors.
    pub held_out: PredictionErrors,
    /// Persistence's errors on the same runs.
    pub persistence: PredictionErrors,
    /// One-step predictions on a held-out run at the paper's condition (hybrid on the grid
    /// only; empty otherwise).
    pub trace: Vec<TracePoint>,
}

/// One step of a recorded closed-loop trajectory.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TrajectoryPoint {
    /// End time of the step, s.
    pub t_s: f64,
    /// True platform angle, deg.
    pub theta_deg: Option<f64>,
    /// Gyro-integrated angle, deg.
    pub gyro_angle_deg: Option<f64>,
    /// PWM command.
    pub pwm: f64,
}

/// What a [`Job::ClosedLoop`] measured.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClosedLoopOutput {
    /// Mean |true angle| over the metric window, deg.
    pub mean_abs_angle_deg: Option<f64>,
    /// Mean |gyro-integrated angle|, deg.
    pub mean_abs_angle_gyro_deg: f64,
    /// Smallest PWM in the window.
    pub pwm_min: f64,
    /// Largest PWM in the window.
    pub pwm_max: f64,
    /// Median controller step time, us (`None` with timing off).
    pub step_time_us_median: Option<f64>,
    /// 99th percentile of the step time, us (`None` with timing off).
    pub step_time_us_p99: Option<f64>,
    /// Mean optimisation time per MPC step, us (EM-MPC with timing on).
    pub optimisation_time_us_mean: Option<f64>,
    /// Fraction of the steps decided by the MPC (EM-MPC only).
    pub mpc_fraction: Option<f64>,
    /// MPC steps that ended in a numerical error (EM-MPC only).
    pub numerical_errors: Option<usize>,
    /// The run's diagnostics over its metric window at the vibration frequency (generalisation
    /// rows only, as the `generalisation` command's `per_seed_diagnostics`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub diagnostics: Option<RunDiagnostics>,
    /// The adaptive compensation's state at the run's end (generalisation rows whose
    /// compensation uses it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub compensation: Option<AdaptiveCompensationStats>,
    /// The trajectory (empty unless recorded).
    pub trajectory: Vec<TrajectoryPoint>,
}

/// What a [`Job::LearningCurve`] measured: per EM iteration, over the recorded situations.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CurveOutput {
    /// Mean over situations of the mean sample cost after each iteration.
    pub mean_cost: Vec<f64>,
    /// Mean over situations of the best sample cost after each iteration.
    pub best_cost: Vec<f64>,
    /// Situations averaged.
    pub situations: usize,
}

/// A job's result.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum JobOutput {
    /// Of [`Job::TunePid`].
    TunePid(TuneOutput),
    /// Of [`Job::Identification`].
    Identification(IdentificationOutput),
    /// Of [`Job::ClosedLoop`].
    ClosedLoop(ClosedLoopOutput),
    /// Of [`Job::LearningCurve`].
    LearningCurve(CurveOutput),
    /// Of [`Job::Fault`].
    Fault(FaultRow),
}

/// The rows of the results, in report order.
pub fn rows(settings: &ReproduceSettings) -> Vec<RowSpec> {
    let hybrid = Formulation::Hybrid;
    let mut rows = Vec::new();
    for &condition in &settings.conditions {
        for controller in [
            ControllerChoice::Pid,
            ControllerChoice::em_mpc(hybrid, EmMpcPreset::Tuned, ModelSource::Grid),
            ControllerChoice::em_mpc(hybrid, EmMpcPreset::Paper, ModelSource::Grid),
        ] {
            rows.push(RowSpec {
                experiment: Experiment::Control,
                condition,
                plant: PlantChange::None,
                controller,
            });
        }
    }
    for &formulation in &settings.formulations {
        rows.push(RowSpec {
            experiment: Experiment::Formulations,
            condition: PAPER_CONDITION,
            plant: PlantChange::None,
            controller: ControllerChoice::em_mpc(
                formulation,
                EmMpcPreset::Paper,
                ModelSource::Grid,
            ),
        });
    }
    let changes = settings.friction_change.map(|f| {
        let change = PlantChange::Friction {
            at_s: f.at_s,
            scale: f.scale,
        };
        (f.condition, change)
    });
    let tests = settings
        .generalisation
        .iter()
        .map(|&c| (c, PlantChange::None))
        .chain(changes);
    for (condition, plant) in tests {
        for controller in generalisation_controllers() {
            rows.push(RowSpec {
                experiment: Experiment::Generalisation,
                condition,
                plant,
                controller,
            });
        }
    }
    rows
}

/// The generalisation rows at each condition: the model of the paper's condition alone
/// without compensation, with the paper's (fitted on the grid data) and with ours (adaptive),
/// and the grid-trained model as the upper reference.
pub fn generalisation_controllers() -> Vec<ControllerChoice> {
    let hybrid = Formulation::Hybrid;
    let main = ControllerChoice::em_mpc(hybrid, EmMpcPreset::Tuned, ModelSource::PaperCondition);
    vec![
        main,
        main.compensated(CompensationKind::Paper),
        main.compensated(CompensationKind::Adaptive),
        ControllerChoice::em_mpc(hybrid, EmMpcPreset::Tuned, ModelSource::Grid),
    ]
}

/// Whether a row's first-seed trajectory is kept: the paper's condition in the control
/// experiment (Fig. 4), the first generalisation condition (Fig. 6).
fn records(settings: &ReproduceSettings, row: &RowSpec) -> bool {
    match row.experiment {
        Experiment::Control => {
            row.condition == PAPER_CONDITION
                && matches!(
                    row.controller,
                    ControllerChoice::Pid
                        | ControllerChoice::EmMpc {
                            preset: EmMpcPreset::Tuned,
                            ..
                        }
                )
        }
        Experiment::Formulations => false,
        Experiment::Generalisation => {
            row.plant == PlantChange::None
                && settings.generalisation.first() == Some(&row.condition)
        }
    }
}

/// The whole job list, in a fixed order (shards take every N-th job of it).
pub fn job_list(settings: &ReproduceSettings) -> Vec<Job> {
    let mut jobs = Vec::new();
    let mut tuned: Vec<Condition> = Vec::new();
    let friction = settings.friction_change.map(|f| f.condition);
    for &c in settings
        .conditions
        .iter()
        .chain(&settings.generalisation)
        .chain(friction.as_ref())
    {
        if !tuned.contains(&c) {
            tuned.push(c);
            jobs.push(Job::TunePid { condition: c });
        }
    }
    jobs.push(Job::Identification {
        formulation: Formulation::Hybrid,
        model: ModelSource::Grid,
    });
    for &formulation in &settings.formulations {
        jobs.push(Job::Identification {
            formulation,
            model: ModelSource::Grid,
        });
    }
    if !settings.generalisation.is_empty() || settings.friction_change.is_some() {
        jobs.push(Job::Identification {
            formulation: Formulation::Hybrid,
            model: ModelSource::PaperCondition,
        });
    }
    // A run that two rows share (the grid model at a condition of both experiments) is one
    // job, kept under the first row and recorded if either row records it.
    let first_loop = jobs.len();
    for row in rows(settings) {
        for (i, &seed) in settings.seeds.iter().enumerate() {
            let record = i == 0 && records(settings, &row);
            let shared = jobs[first_loop..].iter_mut().find_map(|job| match job {
                Job::ClosedLoop {
                    row: r,
                    seed: s,
                    record,
                } if r.same_run(&row) && *s == seed => Some(record),
                _ => None,
            });
            match shared {
                Some(recorded) => *recorded |= record,
                None => jobs.push(Job::ClosedLoop { row, seed, record }),
            }
        }
    }
    let s = &settings.sweeps;
    let sweeps = s
        .samples
        .iter()
        .map(|&m| Sweep::Samples(m))
        .chain(s.elites.iter().map(|&e| Sweep::Elites(e)))
        .chain(s.phis.iter().map(|&p| Sweep::Phi(p)));
    jobs.extend(sweeps.map(|sweep| Job::LearningCurve { sweep }));
    if let Some(section) = &settings.faults {
        for fault in section.sensor_faults() {
            for controller in [FaultController::Pid, FaultController::EmMpc] {
                jobs.push(Job::Fault {
                    fault: FaultCase::Sensor(fault),
                    controller,
                });
            }
        }
        for fault in section.controller_faults() {
            jobs.push(Job::Fault {
                fault: FaultCase::Controller(fault),
                controller: FaultController::EmMpc,
            });
        }
    }
    jobs
}
