//! Fitting a platform model from recorded runs: [`IdentifySettings`] and [`identify`].

use sampo_core::learned::{FeatureMatrix, LinearParams, NonlinearFeature, Residual, RolloutErrors};
use sampo_trees::compiled::CompileSettings;
use sampo_trees::regressor::CompiledRegressor;
use sampo_trees::train::GbdtParams;
use serde::{Deserialize, Serialize};

use super::data::{DataFile, LoadedDataset, RecordedRun, check_datasets, constant_columns};
use super::error::{IdentifyError, IdentifyResult};
use super::features::{Formulation, PlatformSeries};
use super::regressor::{PlatformModel, PlatformRegressor};
use crate::estimate::GyroIntegratorSettings;
use crate::experiments::Condition;
use crate::plant::PlantParams;
use sampo_core::InvalidSetting;
use sampo_core::setting::check;

/// Most trees a fit may ask for ([`TreeSettings::n_estimators`]).
pub const MAX_TREES: usize = 1_000_000;

/// Settings of one boosted-tree fit (the LightGBM names; the rest at LightGBM's defaults).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TreeSettings {
    /// Number of trees (in `1..=1_000_000`).
    pub n_estimators: usize,
    /// Largest number of leaves per tree (in `2..=131_072`).
    pub num_leaves: usize,
    /// Largest depth; `None` = unlimited.
    pub max_depth: Option<usize>,
    /// Shrinkage (finite, in (0, 1]).
    pub learning_rate: f64,
    /// Least training rows per leaf (`>= 1`).
    pub min_data_in_leaf: usize,
}

impl TreeSettings {
    /// Checks every field (`allow_empty`: zero trees is a valid choice, as for the residual).
    fn validate(&self, allow_empty: bool) -> Result<(), InvalidSetting> {
        if !allow_empty {
            check::at_least("n_estimators", self.n_estimators, 1, "must be >= 1")?;
        }
        // Every tree is walked in every rollout step of the EM-MPC: far fewer than this fit a
        // control step. The bound turns a mistyped count into an error before any training.
        check::at_most(
            "n_estimators",
            self.n_estimators,
            MAX_TREES,
            "must be at most 1000000",
        )?;
        // sampo-trees' own bound, checked here so that it is refused before the data are read.
        check::rule(
            "num_leaves",
            self.num_leaves,
            (2..=sampo_trees::train::MAX_LEAVES).contains(&self.num_leaves),
            "must be in 2..=131072",
        )?;
        let lr = self.learning_rate;
        check::rule(
            "learning_rate",
            lr,
            lr > 0.0 && lr <= 1.0,
            "must be in (0, 1]",
        )?;
        check::at_least("min_data_in_leaf", self.min_data_in_leaf, 1, "must be >= 1")?;
        Ok(())
    }

    /// The paper's: 64 trees, 256 leaves, depth 24, learning rate 0.05 (min 20 rows per leaf).
    pub fn paper() -> Self {
        let p = GbdtParams::paper();
        Self {
            n_estimators: p.n_estimators,
            num_leaves: p.num_leaves,
            max_depth: p.max_depth,
            learning_rate: p.learning_rate,
            min_data_in_leaf: p.min_data_in_leaf,
        }
    }

    /// The hybrid model's residual: 16 trees of 127 leaves, learning rate 0.2.
    ///
    /// The number of trees sets the cost of a rollout step (one walk per tree); within it the
    /// leaves and the learning rate set how much of the least squares' error the residual takes
    /// up. 31 leaves at 0.1 left it underfitted: on the default dataset the held-out 6-step
    /// angle error falls from 0.199 to 0.126 deg with 127 leaves at 0.2, and the EM-MPC's
    /// closed-loop angle with it (docs/inertial-platform.md, "Model capacity").
    pub fn residual() -> Self {
        Self {
            n_estimators: 16,
            num_leaves: 127,
            max_depth: None,
            learning_rate: 0.2,
            min_data_in_leaf: 20,
        }
    }

    /// The sampo-trees parameters with `seed`.
    pub fn params(&self, seed: u64) -> GbdtParams {
        GbdtParams {
            n_estimators: self.n_estimators,
            num_leaves: self.num_leaves,
            max_depth: self.max_depth,
            learning_rate: self.learning_rate,
            min_data_in_leaf: self.min_data_in_leaf,
            seed,
            ..GbdtParams::default()
        }
    }
}

/// Settings of [`identify`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IdentifySettings {
    /// The formulation. Default [`Formulation::Hybrid`].
    pub formulation: Formulation,
    /// The trees of `paper` and `narx-trees`. Default [`TreeSettings::paper`].
    pub trees: TreeSettings,
    /// The residual trees of `hybrid` (`n_estimators = 0`: linear only). Default
    /// [`TreeSettings::residual`].
    pub residual: TreeSettings,
    /// Scales `s` (deg/s) of the friction features `tanh(w / s)` of the relative rates, each
    /// finite and `> 0`. Default `[5, 30]`.
    pub friction_scales_dps: Vec<f64>,
    /// Scales `s` (PWM) of the drive features `tanh((u - 50) / s)`, each finite and `> 0`.
    /// Default `[5]`.
    pub drive_scales_pwm: Vec<f64>,
    /// Ridge penalty of the least-squares fit (`>= 0`). Default 0.
    pub ridge: f64,
    /// Runs per (dataset, condition) held out for the errors: the last ones by seed. Default 1;
    /// 0 scores on the training runs.
    pub held_out_per_condition: usize,
    /// Open-loop horizon of the multi-step errors (`>= 1`). Default 6 (the MPC's).
    pub horizon: usize,
    /// Seed of the tree training. Default 7.
    pub seed: u64,
    /// The gyro integration of the measurement (as the controller's). Default
    /// [`GyroIntegratorSettings::default`].
    pub gyro: GyroIntegratorSettings,
}

impl Default for IdentifySettings {
    fn default() -> Self {
        Self {
            formulation: Formulation::Hybrid,
            trees: TreeSettings::paper(),
            residual: TreeSettings::residual(),
            friction_scales_dps: vec![5.0, 30.0],
            drive_scales_pwm: vec![5.0],
            ridge: 0.0,
            held_out_per_condition: 1,
            horizon: 6,
            seed: 7,
            gyro: GyroIntegratorSettings::default(),
        }
    }
}

impl IdentifySettings {
    /// Checks every field.
    ///
    /// # Errors
    /// [`IdentifyError::InvalidSetting`] naming the field (dotted for the nested settings,
    /// e.g. `trees.num_leaves`).
    pub fn validate(&self) -> IdentifyResult<()> {
        self.trees.validate(false).map_err(|e| e.within("trees"))?;
        self.residual
            .validate(true)
            .map_err(|e| e.within("residual"))?;
        check::each_positive("friction_scales_dps", &self.friction_scales_dps)?;
        check::each_positive("drive_scales_pwm", &self.drive_scales_pwm)?;
        check::non_negative("ridge", self.ridge)?;
        check::at_least("horizon", self.horizon, 1, "must be >= 1")?;
        self.gyro.validate().map_err(|e| match e {
            crate::Error::InvalidSetting(e) => IdentifyError::from(e.within("gyro")),
            other => IdentifyError::Platform(Box::new(other)),
        })
    }

    /// The fixed nonlinear features of the hybrid model over the NARX layout: `tanh(w / s)` of
    /// both relative rates for each friction scale, the cubes of `rel(k)` and `a(k)`, and
    /// `tanh(du / s)` for each drive scale.
    pub fn nonlinear_features(&self, names: &[String]) -> IdentifyResult<Vec<NonlinearFeature>> {
        let column = |name: &str| {
            names
                .iter()
                .position(|n| n == name)
                .ok_or_else(|| IdentifyError::Data(format!("feature `{name}` missing")))
        };
        let inverse: Vec<f64> = self.friction_scales_dps.iter().map(|s| 1.0 / s).collect();
        let mut features = NonlinearFeature::tanh_scales(column("w(k)")?, &inverse);
        features.extend(NonlinearFeature::tanh_scales(column("w(k+1)")?, &inverse));
        features.push(NonlinearFeature::Cube {
            feature: column("rel(k)")?,
        });
        features.push(NonlinearFeature::Cube {
            feature: column("a(k)")?,
        });
        let drive: Vec<f64> = self.drive_scales_pwm.iter().map(|s| 1.0 / s).collect();
        features.extend(NonlinearFeature::tanh_scales(column("du(k)")?, &drive));
        Ok(features)
    }
}

/// A run's place in the fit.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunRole {
    /// Index of the dataset in the list given.
    pub dataset: usize,
    /// Condition amplitude, deg.
    pub amplitude_deg: String,
    /// Condition frequency, Hz.
    pub frequency_hz: String,
    /// The run's seed.
    pub seed: u64,
    /// Held out (scored, not trained on).
    pub held_out: bool,
}

/// Open-loop errors in the platform's units.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PredictionErrors {
    /// RMSE of the one-step rate prediction, deg/s.
    pub one_step_rate_dps: f64,
    /// RMSE of the one-step angle prediction, deg.
    pub one_step_angle_deg: f64,
    /// RMSE of the rate after `horizon` open-loop steps, deg/s.
    pub horizon_rate_dps: f64,
    /// RMSE of the angle after `horizon` open-loop steps, deg.
    pub horizon_angle_deg: f64,
    /// The horizon, steps.
    pub horizon: usize,
    /// Start times scored.
    pub count: usize,
}

impl From<RolloutErrors> for PredictionErrors {
    fn from(e: RolloutErrors) -> Self {
        Self {
            one_step_rate_dps: e.one_step_output,
            one_step_angle_deg: e.one_step_integral,
            horizon_rate_dps: e.horizon_output,
            horizon_angle_deg: e.horizon_integral,
            horizon: e.horizon,
            count: e.count,
        }
    }
}

/// What [`identify`] found besides the model (stored in the model directory).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainingRecord {
    /// The settings.
    pub settings: IdentifySettings,
    /// The plant the data came from (all datasets must agree).
    pub plant: PlantParams,
    /// The files that fed the fit.
    pub data: Vec<DataFile>,
    /// Every run and its role.
    pub runs: Vec<RunRole>,
    /// Training rows.
    pub training_rows: usize,
    /// Features constant over the training rows (e.g. the base rate of data without
    /// vibration and noise): the fit cannot learn their effect, the model ignores their
    /// changes. Empty in model files written before the field existed.
    #[serde(default)]
    pub constant_features: Vec<String>,
    /// Errors on the held-out runs (on the training runs when none is held out).
    pub held_out: PredictionErrors,
    /// Errors of persistence (`v(k+1) = v(k)`) on the same runs: the baseline.
    pub persistence: PredictionErrors,
    /// Errors on the training runs.
    pub training: PredictionErrors,
    /// Fit time, s.
    pub fit_time_s: f64,
}

/// An identified model and its record.
#[derive(Debug, Clone)]
pub struct Identified {
    /// The model.
    pub model: PlatformModel,
    /// How it was made and how well it predicts.
    pub record: TrainingRecord,
}

fn trees_error(e: impl std::fmt::Display) -> IdentifyError {
    IdentifyError::Trees(e.to_string())
}

fn fit_trees(
    settings: &TreeSettings,
    seed: u64,
    x: &FeatureMatrix,
    y: &[f64],
) -> IdentifyResult<CompiledRegressor> {
    use sampo_core::learned::Learner;
    let model = settings.params(seed).learn(x, y).map_err(trees_error)?;
    CompiledRegressor::new(model, &CompileSettings::default()).map_err(trees_error)
}

/// Fits the regressor of `formulation` on a training set (shared by [`identify`] and the
/// model reader's checks).
fn fit_regressor(
    settings: &IdentifySettings,
    x: &FeatureMatrix,
    y: &[f64],
) -> IdentifyResult<PlatformRegressor> {
    match settings.formulation {
        Formulation::Paper | Formulation::NarxTrees => Ok(PlatformRegressor::Trees(fit_trees(
            &settings.trees,
            settings.seed,
            x,
            y,
        )?)),
        Formulation::Hybrid => {
            let params = LinearParams {
                ridge: settings.ridge,
                nonlinear: settings.nonlinear_features(x.names())?,
                ..LinearParams::default()
            };
            let linear = params.fit(x, y)?;
            if settings.residual.n_estimators == 0 {
                return Ok(PlatformRegressor::Linear(linear));
            }
            let residuals = sampo_core::learned::residuals(&linear, x, y)?;
            let trees = fit_trees(&settings.residual, settings.seed, x, &residuals)?;
            Ok(PlatformRegressor::Hybrid(Residual::new(linear, trees)?))
        }
    }
}

/// Fits a model of `settings.formulation` on the runs of `datasets` and scores it on the
/// held-out runs (the last `held_out_per_condition` seeds of each dataset's conditions).
///
/// # Errors
/// Invalid settings, datasets of different plants, too little data, or a failed fit.
pub fn identify(
    datasets: &[LoadedDataset],
    settings: &IdentifySettings,
) -> IdentifyResult<Identified> {
    settings.validate()?;
    check_datasets(datasets)?;
    let plant = datasets[0].metadata.settings.plant;
    let started = std::time::Instant::now();
    let mut roles = Vec::new();
    let mut train = Vec::new();
    let mut held = Vec::new();
    for (d, dataset) in datasets.iter().enumerate() {
        for (run, is_held) in split(&dataset.runs, settings.held_out_per_condition) {
            let series = PlatformSeries::from_steps(&run.steps, settings.gyro).map_err(|e| {
                // A data error's own text, without a second "cannot identify:" prefix.
                let e = match e {
                    IdentifyError::Data(message) => message,
                    other => other.to_string(),
                };
                IdentifyError::Data(format!(
                    "`{}`, run at {} deg {} Hz seed {}: {e}",
                    dataset.dir.display(),
                    run.condition.amplitude_deg,
                    run.condition.frequency_hz,
                    run.seed
                ))
            })?;
            roles.push(RunRole {
                dataset: d,
                amplitude_deg: run.condition.amplitude_deg.to_string(),
                frequency_hz: run.condition.frequency_hz.to_string(),
                seed: run.seed,
                held_out: is_held,
            });
            if is_held { &mut held } else { &mut train }.push(series);
        }
    }
    if train.is_empty() {
        return Err(IdentifyError::Data(
            "every run is held out: give more seeds per condition or lower held_out_per_condition"
                .to_owned(),
        ));
    }
    let formulation = settings.formulation;
    let spec = formulation.spec();
    let recordings: Vec<_> = train.iter().map(|s| s.recording(formulation)).collect();
    let set = spec.training_set(&recordings)?;
    let constant_features = check_excitation(&set.features)?;
    let regressor = fit_regressor(settings, &set.features, &set.targets)?;
    let model = PlatformModel::new(spec.clone(), regressor)?;
    let fit_time_s = started.elapsed().as_secs_f64();
    let scored: Vec<_> = if held.is_empty() {
        recordings.clone()
    } else {
        held.iter().map(|s| s.recording(formulation)).collect()
    };
    let held_out = model.rollout_errors(&scored, settings.horizon)?.into();
    let training = model.rollout_errors(&recordings, settings.horizon)?.into();
    let persistence = persistence_model(formulation)?
        .rollout_errors(&scored, settings.horizon)?
        .into();
    let data = datasets.iter().flat_map(|d| d.files.clone()).collect();
    Ok(Identified {
        model,
        record: TrainingRecord {
            settings: settings.clone(),
            plant,
            data,
            runs: roles,
            training_rows: set.targets.len(),
            constant_features,
            held_out,
            persistence,
            training,
            fit_time_s,
        },
    })
}

/// The names of the constant training columns; an error if the PWM columns are among them (a
/// model that cannot see its input is useless to the MPC: collect with excitation).
fn check_excitation(x: &FeatureMatrix) -> IdentifyResult<Vec<String>> {
    let names: Vec<String> = constant_columns(x)
        .into_iter()
        .map(|j| x.names()[j].clone())
        .collect();
    if let Some(input) = names.iter().find(|n| n.starts_with("u(")) {
        return Err(IdentifyError::Data(format!(
            "feature `{input}` (the PWM) is constant over the {} training rows: the data do not \
             excite the input, so no model of its effect can be fitted (collect with the \
             excitation on or another controller)",
            x.num_rows()
        )));
    }
    Ok(names)
}

/// Persistence, `v(k+1) = v(k)`, in `formulation`'s layout (a zero increment, or the identity
/// on `v(k)` for the paper's absolute target).
fn persistence_model(formulation: Formulation) -> IdentifyResult<PlatformModel> {
    let spec = formulation.spec();
    let n = spec.num_features();
    let mut coefficients = vec![0.0; n];
    if formulation == Formulation::Paper {
        coefficients[0] = 1.0;
    }
    let linear = sampo_core::learned::LinearModel::new(coefficients, 0.0, vec![], vec![])?;
    Ok(PlatformModel::new(spec, PlatformRegressor::Linear(linear))?)
}

/// Each run with whether it is held out: per condition, the last `held_out` runs by seed.
fn split(runs: &[RecordedRun], held_out: usize) -> Vec<(&RecordedRun, bool)> {
    let mut conditions: Vec<Condition> = Vec::new();
    for run in runs {
        if !conditions.contains(&run.condition) {
            conditions.push(run.condition);
        }
    }
    let mut out = Vec::with_capacity(runs.len());
    for condition in conditions {
        let mut group: Vec<&RecordedRun> =
            runs.iter().filter(|r| r.condition == condition).collect();
        group.sort_by_key(|r| r.seed);
        let keep = group.len().saturating_sub(held_out);
        for (i, run) in group.into_iter().enumerate() {
            out.push((run, i >= keep));
        }
    }
    out
}
