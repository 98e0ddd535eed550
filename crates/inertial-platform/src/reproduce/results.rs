//! The rows of `results.json`, aggregated over seeds from the job outputs.

use serde::Serialize;

use super::jobs::{
    ClosedLoopOutput, ControllerChoice, CurveOutput, Experiment, IdentificationOutput, Job,
    JobOutput, ModelSource, RowSpec, Sweep, TuneOutput,
};
use super::settings::ReproduceSettings;
use crate::control::{AdaptiveCompensationStats, EmMpcPreset};
use crate::estimate::median;
use crate::experiments::diagnostics::RunDiagnostics;
use crate::experiments::{Condition, FaultRow};
use crate::identify::Formulation;

/// One row of `results.json` (the fields, and the plant change of a row that has one).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ResultRow {
    /// `control`, `formulations` or `generalisation`.
    pub experiment: String,
    /// The model's formulation (`null` for the PID).
    pub formulation: Option<String>,
    /// The EM-MPC preset (`null` for the PID).
    pub preset: Option<String>,
    /// `pid` or `em-mpc`.
    pub controller: String,
    /// The rollouts' compensation (`null` for the PID).
    pub compensation: Option<String>,
    /// Vibration amplitude, deg.
    pub amplitude_deg: f64,
    /// Vibration frequency, Hz.
    pub frequency_hz: f64,
    /// The plant's scripted change, e.g. `friction x1.5 from 7 s` (`null`: none).
    pub plant_change: Option<String>,
    /// The seeds averaged.
    pub seeds: Vec<u64>,
    /// Mean over seeds of the mean |true angle| over (5, 14] s, deg.
    pub mean_abs_angle_deg: Option<f64>,
    /// Mean over seeds of the mean |gyro-integrated angle|, deg.
    pub mean_abs_angle_gyro_deg: f64,
    /// Smallest PWM over the seeds' windows.
    pub pwm_min: f64,
    /// Largest PWM over the seeds' windows.
    pub pwm_max: f64,
    /// Median over seeds of each run's median controller step time, us (`null` with timing
    /// off).
    pub step_time_us_median: Option<f64>,
    /// Largest over seeds of each run's 99th-percentile step time, us (`null` with timing off).
    pub step_time_us_p99: Option<f64>,
    /// Generalisation rows: per seed, the run's diagnostics over its metric window at the
    /// row's frequency (as the `generalisation` command's rows; absent for other rows).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub per_seed_diagnostics: Vec<Option<RunDiagnostics>>,
    /// Generalisation rows: per seed, the adaptive compensation's state at the run's end
    /// (`null` for rows whose compensation does not use it; absent for other rows).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub per_seed_compensation: Vec<Option<AdaptiveCompensationStats>>,
}

/// A row with what the report shows beside the JSON fields.
#[derive(Debug, Clone, PartialEq)]
pub struct RowSummary {
    /// What the row is.
    pub spec: RowSpec,
    /// The JSON row.
    pub row: ResultRow,
    /// Mean |theta| per seed, deg.
    pub per_seed: Vec<Option<f64>>,
    /// Median over seeds of the mean optimisation time per MPC step, us.
    pub optimisation_us: Option<f64>,
    /// Mean fraction of steps decided by the MPC.
    pub mpc_fraction: Option<f64>,
    /// The first seed's trajectory, if recorded.
    pub trajectory: Option<ClosedLoopOutput>,
}

/// Everything the report is made of, taken from the job outputs.
#[derive(Debug, Clone, Default)]
pub struct Results {
    /// The rows, in report order.
    pub rows: Vec<RowSummary>,
    /// The PID searches, by condition.
    pub tuned: Vec<(Condition, TuneOutput)>,
    /// The identifications.
    pub identified: Vec<(Formulation, ModelSource, IdentificationOutput)>,
    /// The learning curves.
    pub curves: Vec<(Sweep, CurveOutput)>,
    /// The rows of the fault section, in job-list order.
    pub faults: Vec<FaultRow>,
}

fn mean(values: impl Iterator<Item = f64>) -> Option<f64> {
    let (sum, n) = values.fold((0.0, 0usize), |(s, n), v| (s + v, n + 1));
    (n > 0).then(|| sum / n as f64)
}

impl Results {
    /// Gathers the outputs of the whole job list (in job-list order).
    pub fn new(settings: &ReproduceSettings, outputs: &[(Job, JobOutput)]) -> Self {
        let mut results = Self::default();
        for (job, output) in outputs {
            match (job, output) {
                (Job::TunePid { condition }, JobOutput::TunePid(t)) => {
                    results.tuned.push((*condition, t.clone()));
                }
                (Job::Identification { formulation, model }, JobOutput::Identification(i)) => {
                    results.identified.push((*formulation, *model, i.clone()));
                }
                (Job::LearningCurve { sweep }, JobOutput::LearningCurve(c)) => {
                    results.curves.push((*sweep, c.clone()));
                }
                (Job::Fault { .. }, JobOutput::Fault(row)) => results.faults.push(row.clone()),
                _ => {}
            }
        }
        for spec in super::jobs::rows(settings) {
            let runs: Vec<&ClosedLoopOutput> = outputs
                .iter()
                .filter_map(|(job, output)| match (job, output) {
                    (Job::ClosedLoop { row, .. }, JobOutput::ClosedLoop(o))
                        if row.same_run(&spec) =>
                    {
                        Some(o)
                    }
                    _ => None,
                })
                .collect();
            results.rows.push(summarise(settings, spec, &runs));
        }
        results
    }

    /// The row of `experiment` at `condition` with `controller`.
    pub fn row(&self, spec: &RowSpec) -> Option<&RowSummary> {
        self.rows.iter().find(|r| r.spec == *spec)
    }
}

fn summarise(
    settings: &ReproduceSettings,
    spec: RowSpec,
    runs: &[&ClosedLoopOutput],
) -> RowSummary {
    let (formulation, preset, compensation) = match spec.controller {
        ControllerChoice::Pid => (None, None, None),
        ControllerChoice::EmMpc {
            formulation,
            preset,
            compensation,
            ..
        } => (
            Some(formulation.name().to_owned()),
            Some(
                match preset {
                    EmMpcPreset::Paper => "paper",
                    EmMpcPreset::Tuned => "tuned",
                }
                .to_owned(),
            ),
            Some(compensation.name().to_owned()),
        ),
    };
    let per_seed: Vec<Option<f64>> = runs.iter().map(|r| r.mean_abs_angle_deg).collect();
    let all_angles = per_seed.iter().all(Option::is_some);
    let mut medians: Vec<f64> = runs.iter().filter_map(|r| r.step_time_us_median).collect();
    let mut optimisation: Vec<f64> = runs
        .iter()
        .filter_map(|r| r.optimisation_time_us_mean)
        .collect();
    let p99 = runs
        .iter()
        .filter_map(|r| r.step_time_us_p99)
        .reduce(f64::max);
    // The per-seed diagnostics and compensation states of the generalisation rows.
    let generalisation = spec.experiment == Experiment::Generalisation;
    let per_seed_diagnostics = if generalisation {
        runs.iter().map(|r| r.diagnostics).collect()
    } else {
        Vec::new()
    };
    let per_seed_compensation = if generalisation {
        runs.iter().map(|r| r.compensation).collect()
    } else {
        Vec::new()
    };
    let row = ResultRow {
        experiment: spec.experiment.name().to_owned(),
        formulation,
        preset,
        controller: match spec.controller {
            ControllerChoice::Pid => "pid",
            ControllerChoice::EmMpc { .. } => "em-mpc",
        }
        .to_owned(),
        compensation,
        amplitude_deg: spec.condition.amplitude_deg,
        frequency_hz: spec.condition.frequency_hz,
        plant_change: spec.plant.label(),
        seeds: settings.seeds.clone(),
        mean_abs_angle_deg: if all_angles {
            mean(per_seed.iter().flatten().copied())
        } else {
            None
        },
        mean_abs_angle_gyro_deg: mean(runs.iter().map(|r| r.mean_abs_angle_gyro_deg))
            .unwrap_or(f64::NAN),
        pwm_min: runs.iter().map(|r| r.pwm_min).fold(f64::INFINITY, f64::min),
        pwm_max: runs
            .iter()
            .map(|r| r.pwm_max)
            .fold(f64::NEG_INFINITY, f64::max),
        step_time_us_median: median(&mut medians),
        step_time_us_p99: p99,
        per_seed_diagnostics,
        per_seed_compensation,
    };
    RowSummary {
        spec,
        row,
        per_seed,
        optimisation_us: median(&mut optimisation),
        mpc_fraction: mean(runs.iter().filter_map(|r| r.mpc_fraction)),
        trajectory: runs
            .iter()
            .find(|r| !r.trajectory.is_empty())
            .map(|r| (*r).clone()),
    }
}
