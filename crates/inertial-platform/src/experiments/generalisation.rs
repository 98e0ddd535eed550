//! The generalisation experiments of issue 10 (the paper's Section 4.3, Fig. 6): a model
//! identified at one vibration condition alone, controlled at others, with no compensation, the
//! paper's, ours, and a model trained on the whole grid as the upper reference.
//!
//! [`generalisation`] does everything from scratch: it collects PID data at the main condition
//! ([`GeneralisationSettings::main`]) and on the grid ([`GeneralisationSettings::grid`]),
//! identifies the main model on the main data alone and the reference model on the grid, fits
//! the paper's compensation of the main model on the grid ([`fit_compensation`]), then runs the
//! EM-MPC at every test ([`GeneralisationTest`]: a condition, optionally with a scripted plant
//! change such as friction +50 % at half the run) for every row kind ([`RowKind`]) and seed.
//! [`generalisation_with`] takes the two datasets instead of collecting them.
//!
//! Every run is seeded (data, identification, optimiser, plant), so the rows are the same for
//! any thread count; runs go in parallel with rayon.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::collect::{CollectSettings, Condition, collect};
use super::controller::ControllerSpec;
use super::diagnostics::RunDiagnostics;
use super::simulate::{
    SimulateResult, SimulateSettings, metric_window_for, simulate_with_schedule,
};
use crate::control::{
    AdaptiveCompensationStats, CompensationKind, EmMpc, EmMpcError, EmMpcSettings, PidGains,
    RunSettings, SafetyGuard,
};
use crate::error::Result;
use crate::identify::{
    CompensationFitSettings, FittedCompensation, IdentifyError, IdentifySettings, LoadedDataset,
    PlatformModel, fit_compensation, identify,
};
use crate::plant::{NoiseSettings, PlantParams, PlantSchedule};
use sampo_core::compensation::PaperCompensation;

/// One test of the experiment: a condition and the plant's scripted changes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GeneralisationTest {
    /// A short label for reports, e.g. `(5, 3.2)` or `friction +50 % at 7 s`.
    pub label: String,
    /// The vibration condition (phase drawn from each run's seed).
    pub condition: Condition,
    /// Scripted plant changes during each run (empty: none).
    pub schedule: PlantSchedule,
}

impl GeneralisationTest {
    /// The test at `condition` on the unchanged plant.
    pub fn at(amplitude_deg: f64, frequency_hz: f64) -> Self {
        Self {
            label: format!("({amplitude_deg}, {frequency_hz})"),
            condition: Condition::new(amplitude_deg, frequency_hz),
            schedule: PlantSchedule::none(),
        }
    }

    /// The test at `condition` with the friction times `scale` from `at_s` on.
    pub fn friction_change(amplitude_deg: f64, frequency_hz: f64, at_s: f64, scale: f64) -> Self {
        Self {
            label: format!("({amplitude_deg}, {frequency_hz}), friction x{scale} from {at_s} s"),
            condition: Condition::new(amplitude_deg, frequency_hz),
            schedule: PlantSchedule::friction_step(at_s, scale),
        }
    }
}

/// What a row runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RowKind {
    /// The main model with the given compensation.
    Main(CompensationKind),
    /// The grid-trained model without compensation (the upper reference).
    GridTrained,
}

impl RowKind {
    /// The row's model: `main` or `grid`.
    pub fn model(self) -> &'static str {
        match self {
            Self::Main(_) => "main",
            Self::GridTrained => "grid",
        }
    }

    /// The row's compensation name (`none` for the grid-trained model).
    pub fn compensation(self) -> &'static str {
        match self {
            Self::Main(c) => c.name(),
            Self::GridTrained => CompensationKind::None.name(),
        }
    }

    /// A label for reports.
    pub fn label(self) -> String {
        match self {
            Self::Main(CompensationKind::None) => "main model, no compensation".to_owned(),
            Self::Main(CompensationKind::Paper) => "main model, paper's compensation".to_owned(),
            Self::Main(CompensationKind::Adaptive) => "main model, ours (adaptive)".to_owned(),
            Self::Main(c) => format!("main model, {}", c.name()),
            Self::GridTrained => "grid-trained model (reference)".to_owned(),
        }
    }
}

/// Settings of [`generalisation`].
#[derive(Debug, Clone, PartialEq)]
pub struct GeneralisationSettings {
    /// The main model's data: PID runs at the main condition alone. Default (8, 4.8), seeds
    /// 1-6, 30 s (as `scripts/em_mpc_table.sh`), the rest [`CollectSettings::default`].
    pub main: CollectSettings,
    /// The grid data (the paper's compensation and the reference model are fitted on it).
    /// Default [`CollectSettings::default`] (16 conditions x seeds 1-4 x 14 s).
    pub grid: CollectSettings,
    /// Identification of both models. Default [`IdentifySettings::default`] (hybrid).
    pub identify: IdentifySettings,
    /// The paper's compensation fit. Default [`CompensationFitSettings::default`].
    pub compensation: CompensationFitSettings,
    /// The tests. Default [`GeneralisationSettings::default_tests`].
    pub tests: Vec<GeneralisationTest>,
    /// The rows per test. Default none, paper, adaptive, grid-trained.
    pub rows: Vec<RowKind>,
    /// The closed-loop seeds. Default 1, 2, 3.
    pub seeds: Vec<u64>,
    /// Duration of each closed-loop run, s (metrics over (5, 14] s clipped to it). Default 14.
    pub duration_s: f64,
    /// The EM-MPC (its `compensation.kind` is set per row, its seed per run). Default the
    /// `tuned` preset with the PID gains `tune-pid` finds at (8, 4.8) for the handover.
    pub em_mpc: EmMpcSettings,
    /// Noise in the closed-loop runs. Default on.
    pub noise: NoiseSettings,
    /// The plant. Default [`PlantParams::default`] (the data's plants are overridden by it).
    pub plant: PlantParams,
}

impl Default for GeneralisationSettings {
    fn default() -> Self {
        let plant = PlantParams::default();
        Self {
            main: CollectSettings {
                conditions: vec![Condition::new(8.0, 4.8)],
                seeds: (1..=6).collect(),
                duration_s: 30.0,
                plant,
                ..CollectSettings::default()
            },
            grid: CollectSettings {
                plant,
                ..CollectSettings::default()
            },
            identify: IdentifySettings::default(),
            compensation: CompensationFitSettings::default(),
            tests: Self::default_tests(),
            rows: vec![
                RowKind::Main(CompensationKind::None),
                RowKind::Main(CompensationKind::Paper),
                RowKind::Main(CompensationKind::Adaptive),
                RowKind::GridTrained,
            ],
            seeds: vec![1, 2, 3],
            duration_s: 14.0,
            em_mpc: EmMpcSettings {
                pid: PidGains {
                    kp: 4.362,
                    ki: 0.0021,
                    kd: 0.180,
                },
                ..EmMpcSettings::default()
            },
            noise: NoiseSettings::ON,
            plant,
        }
    }
}

impl GeneralisationSettings {
    /// The tests: (5, 3.2) (the paper's Fig. 6), two conditions off the grid, one
    /// between its points (7, 4) and one beyond it (11, 5.6), and the main condition with the
    /// friction +50 % from half the 14 s run.
    pub fn default_tests() -> Vec<GeneralisationTest> {
        vec![
            GeneralisationTest::at(5.0, 3.2),
            GeneralisationTest::at(7.0, 4.0),
            GeneralisationTest::at(11.0, 5.6),
            GeneralisationTest::friction_change(8.0, 4.8, 7.0, 1.5),
        ]
    }

    /// A small budget for tests and `--quick` runs: 3 main seeds of 20 s, the grid's
    /// (6, 8) x (3.2, 4.8) corners with 2 seeds of 10 s, 8 PWM clusters for the paper's
    /// compensation, M_s 100 and 3 EM iterations, runs of 10 s.
    pub fn quick() -> Self {
        let d = Self::default();
        let mut grid = Vec::new();
        for a in [6.0, 8.0] {
            for f in [3.2, 4.8] {
                grid.push(Condition::new(a, f));
            }
        }
        Self {
            main: CollectSettings {
                seeds: vec![1, 2, 3],
                duration_s: 20.0,
                ..d.main
            },
            grid: CollectSettings {
                conditions: grid,
                seeds: vec![1, 2],
                duration_s: 10.0,
                ..d.grid
            },
            compensation: CompensationFitSettings {
                clusters: 8,
                ..CompensationFitSettings::default()
            },
            duration_s: 10.0,
            em_mpc: EmMpcSettings {
                samples: 100,
                iterations: 3,
                ..d.em_mpc
            },
            ..d
        }
    }

    /// Checks the parts.
    ///
    /// # Errors
    /// [`Error::InvalidSetting`](crate::Error::InvalidSetting) naming the field.
    pub fn validate(&self) -> Result<()> {
        self.main.validate()?;
        self.grid.validate()?;
        let invalid = |field: &'static str, value: String, rule: &'static str| {
            crate::Error::InvalidSetting(sampo_core::InvalidSetting::new(field, value, rule))
        };
        if self.tests.is_empty() {
            return Err(invalid(
                "generalisation.tests",
                "[]".into(),
                "needs at least one test",
            ));
        }
        if self.rows.is_empty() {
            return Err(invalid(
                "generalisation.rows",
                "[]".into(),
                "needs at least one row",
            ));
        }
        if self.seeds.is_empty() {
            return Err(invalid(
                "generalisation.seeds",
                "[]".into(),
                "needs at least one seed",
            ));
        }
        crate::error::check::distinct_seeds("generalisation.seeds", &self.seeds)?;
        for t in &self.tests {
            t.condition.vibration().validate()?;
            t.schedule.validate(&self.plant)?;
        }
        self.em_mpc.validate().map_err(|e| {
            invalid(
                "generalisation.em_mpc",
                e.to_string(),
                "invalid EM-MPC settings",
            )
        })?;
        RunSettings {
            duration_s: self.duration_s,
            metric_window: metric_window_for(self.duration_s),
            ..RunSettings::default()
        }
        .validate()
    }
}

/// One row of the experiment: a test, a model and compensation, over the seeds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GeneralisationRow {
    /// The test's label.
    pub test: String,
    /// The test's amplitude, deg.
    pub amplitude_deg: f64,
    /// The test's frequency, Hz.
    pub frequency_hz: f64,
    /// The test's scripted plant changes.
    pub schedule: PlantSchedule,
    /// What ran.
    pub kind: RowKind,
    /// `main` or `grid`.
    pub model: String,
    /// `none`, `paper`, `adaptive`, ...
    pub compensation: String,
    /// The seeds.
    pub seeds: Vec<u64>,
    /// Mean |theta| per seed, deg.
    pub per_seed_deg: Vec<f64>,
    /// Mean over the seeds of the true mean |theta|, deg.
    pub mean_abs_angle_deg: f64,
    /// Mean over the seeds of the gyro-integrated mean |angle| (what the controller sees), deg.
    pub mean_abs_angle_gyro_deg: f64,
    /// Smallest PWM over the runs' metric windows.
    pub pwm_min: f64,
    /// Largest PWM over the runs' metric windows.
    pub pwm_max: f64,
    /// Mean over the seeds of the median controller step time, us.
    pub step_time_us_median: f64,
    /// Mean over the seeds of the 99th-percentile controller step time, us.
    pub step_time_us_p99: f64,
    /// Per seed, the run's diagnostics over its metric window at the test's frequency (PWM
    /// near the bounds, RMS change, the PWM's and the angle's components with phases against
    /// the base angle's; [`RunDiagnostics`]).
    #[serde(default)]
    pub per_seed_diagnostics: Vec<Option<RunDiagnostics>>,
    /// Per seed, the adaptive compensation's state at the run's end (`None` for rows whose
    /// compensation does not use it; [`AdaptiveCompensationStats`]).
    #[serde(default)]
    pub per_seed_compensation: Vec<Option<AdaptiveCompensationStats>>,
}

/// The models of the experiment.
#[derive(Debug, Clone)]
pub struct GeneralisationModels {
    /// The model identified at the main condition alone.
    pub main: PlatformModel,
    /// The paper's compensation of the main model, fitted on the grid.
    pub compensation: FittedCompensation,
    /// The model identified on the grid.
    pub grid: PlatformModel,
}

/// The result of [`generalisation`].
#[derive(Debug, Clone)]
pub struct GeneralisationReport {
    /// The models.
    pub models: GeneralisationModels,
    /// One row per (test, row kind), tests outer.
    pub rows: Vec<GeneralisationRow>,
}

fn identify_error(e: IdentifyError) -> crate::Error {
    crate::Error::InvalidSetting(sampo_core::InvalidSetting::new(
        "generalisation.identify",
        e.to_string(),
        "identification failed",
    ))
}

fn em_mpc_error(e: EmMpcError) -> crate::Error {
    crate::Error::InvalidSetting(sampo_core::InvalidSetting::new(
        "generalisation.em_mpc",
        e.to_string(),
        "the EM-MPC could not be built",
    ))
}

/// Runs the experiment from scratch (collect, identify, fit, control); `progress` is called
/// with a short description after each stage and each row.
///
/// # Errors
/// Invalid settings, or a failed collection, identification, fit or run.
pub fn generalisation(
    settings: &GeneralisationSettings,
    progress: &(dyn Fn(&str) + Sync),
) -> Result<GeneralisationReport> {
    settings.validate()?;
    let with_plant = |c: &CollectSettings| CollectSettings {
        plant: settings.plant,
        ..c.clone()
    };
    let main = LoadedDataset::from_dataset(&collect(&with_plant(&settings.main), &|| {})?);
    progress("collected the main condition's data");
    let grid = LoadedDataset::from_dataset(&collect(&with_plant(&settings.grid), &|| {})?);
    progress("collected the grid data");
    generalisation_with(settings, &main, &grid, progress)
}

/// The models of the experiment from the main and grid datasets.
///
/// # Errors
/// A failed identification or fit.
pub fn generalisation_models(
    settings: &GeneralisationSettings,
    main: &LoadedDataset,
    grid: &LoadedDataset,
) -> Result<GeneralisationModels> {
    let main_model = identify(std::slice::from_ref(main), &settings.identify)
        .map_err(identify_error)?
        .model;
    let compensation = fit_compensation(
        &main_model,
        std::slice::from_ref(grid),
        settings.identify.gyro,
        &settings.compensation,
    )
    .map_err(identify_error)?;
    let grid_model = identify(std::slice::from_ref(grid), &settings.identify)
        .map_err(identify_error)?
        .model;
    Ok(GeneralisationModels {
        main: main_model,
        compensation,
        grid: grid_model,
    })
}

/// [`generalisation`] on given datasets (the main condition's and the grid's).
///
/// # Errors
/// Invalid settings, or a failed identification, fit or run.
pub fn generalisation_with(
    settings: &GeneralisationSettings,
    main: &LoadedDataset,
    grid: &LoadedDataset,
    progress: &(dyn Fn(&str) + Sync),
) -> Result<GeneralisationReport> {
    settings.validate()?;
    let models = generalisation_models(settings, main, grid)?;
    progress("identified the models and fitted the paper's compensation");
    let mut rows = Vec::with_capacity(settings.tests.len() * settings.rows.len());
    for test in &settings.tests {
        for &kind in &settings.rows {
            let row = run_row(settings, &models, test, kind)?;
            progress(&format!(
                "{}: {}: {:.4} deg",
                test.label,
                kind.label(),
                row.mean_abs_angle_deg
            ));
            rows.push(row);
        }
    }
    Ok(GeneralisationReport { models, rows })
}

/// One closed-loop run of the experiment: the EM-MPC of `settings.em_mpc` (its seed and
/// compensation set here) on `model` with `compensation` (the paper's needs `paper`), at
/// `test` (its condition and plant changes) with plant seed `seed`, the trajectory kept if
/// `record`. Returns the run and the controller (for its statistics). [`generalisation`] runs
/// every row and seed through it; `reproduce` runs its generalisation jobs through it.
///
/// # Errors
/// The EM-MPC could not be built (e.g. the paper's compensation without `paper`), or the run
/// failed.
pub fn run_seed(
    settings: &GeneralisationSettings,
    model: &PlatformModel,
    paper: Option<&PaperCompensation>,
    test: &GeneralisationTest,
    compensation: CompensationKind,
    seed: u64,
    record: bool,
) -> Result<(SimulateResult, EmMpc)> {
    let mut em = settings.em_mpc;
    em.seed = seed;
    em.compensation.kind = compensation;
    let paper = paper.filter(|_| compensation.uses_paper()).cloned();
    let mpc = EmMpc::with_compensation(model.clone(), paper, em).map_err(em_mpc_error)?;
    let mut controller = SafetyGuard::new(mpc);
    let sim = SimulateSettings {
        plant: settings.plant,
        condition: test.condition.vibration(),
        noise: settings.noise,
        seed,
        controller: ControllerSpec {
            kind: super::ControllerKind::EmMpc,
            gains: em.pid,
            ..ControllerSpec::default()
        },
        run: RunSettings {
            duration_s: settings.duration_s,
            metric_window: metric_window_for(settings.duration_s),
            record_trajectory: record,
            ..RunSettings::default()
        },
    };
    let result = simulate_with_schedule(&sim, &test.schedule, &mut controller)?;
    Ok((result, controller.into_inner()))
}

/// The closed-loop runs of one row, one per seed (in parallel).
fn run_row(
    settings: &GeneralisationSettings,
    models: &GeneralisationModels,
    test: &GeneralisationTest,
    kind: RowKind,
) -> Result<GeneralisationRow> {
    let (model, compensation) = match kind {
        RowKind::Main(c) => (&models.main, c),
        RowKind::GridTrained => (&models.grid, CompensationKind::None),
    };
    let paper = Some(&models.compensation.paper);
    let window = metric_window_for(settings.duration_s);
    let frequency_hz = test.condition.frequency_hz;
    let per_seed: Vec<_> = settings
        .seeds
        .par_iter()
        .map(|&seed| {
            run_seed(settings, model, paper, test, compensation, seed, true).map(|(r, mpc)| {
                let diagnostics = RunDiagnostics::new(&r.run.trajectory, window, frequency_hz);
                (r.run.metrics, diagnostics, mpc.stats().compensation)
            })
        })
        .collect::<Result<_>>()?;
    let runs: Vec<_> = per_seed.iter().map(|(m, _, _)| *m).collect();
    let n = runs.len() as f64;
    let mean = |f: &dyn Fn(&crate::control::RunMetrics) -> f64| runs.iter().map(f).sum::<f64>() / n;
    let per_seed_deg: Vec<f64> = runs
        .iter()
        .map(|m| m.mean_abs_angle_deg.unwrap_or(f64::NAN))
        .collect();
    Ok(GeneralisationRow {
        test: test.label.clone(),
        amplitude_deg: test.condition.amplitude_deg,
        frequency_hz: test.condition.frequency_hz,
        schedule: test.schedule.clone(),
        kind,
        model: kind.model().to_owned(),
        compensation: kind.compensation().to_owned(),
        seeds: settings.seeds.clone(),
        mean_abs_angle_deg: per_seed_deg.iter().sum::<f64>() / n,
        per_seed_deg,
        mean_abs_angle_gyro_deg: mean(&|m| m.mean_abs_angle_gyro_deg),
        pwm_min: runs.iter().map(|m| m.pwm_min).fold(f64::INFINITY, f64::min),
        pwm_max: runs
            .iter()
            .map(|m| m.pwm_max)
            .fold(f64::NEG_INFINITY, f64::max),
        step_time_us_median: mean(&|m| m.step_time_us_median.unwrap_or(f64::NAN)),
        step_time_us_p99: mean(&|m| m.step_time_us_p99.unwrap_or(f64::NAN)),
        per_seed_diagnostics: per_seed.iter().map(|(_, d, _)| *d).collect(),
        per_seed_compensation: per_seed.iter().map(|(_, _, c)| *c).collect(),
    })
}

/// The rows as a Markdown table (test, row, mean |theta|, gyro-integrated, per seed, PWM
/// range, median step time).
pub fn markdown_table(rows: &[GeneralisationRow]) -> String {
    let mut out = String::from(
        "| test | row | mean abs theta (deg) | gyro-integrated | per seed | PWM range | step median (ms) |\n|---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        let seeds: Vec<String> = r.per_seed_deg.iter().map(|x| format!("{x:.4}")).collect();
        out.push_str(&format!(
            "| {} | {} | {:.4} | {:.4} | {} | [{:.1}, {:.1}] | {:.2} |\n",
            r.test,
            r.kind.label(),
            r.mean_abs_angle_deg,
            r.mean_abs_angle_gyro_deg,
            seeds.join(" "),
            r.pwm_min,
            r.pwm_max,
            r.step_time_us_median / 1e3
        ));
    }
    out
}
