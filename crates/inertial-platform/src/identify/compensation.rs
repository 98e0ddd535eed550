//! The paper's compensation (Section 3.3, Algorithm 2 steps 3-7) for a platform model, fitted
//! from datasets of other vibration conditions, and its file in the model directory.
//!
//! [`fit_compensation`] replays every run of the given datasets as the controller measures it
//! ([`PlatformSeries`]), predicts each next rate from the measured state under the applied PWM
//! (with the measured base signals), and hands the residuals (measured minus predicted rate),
//! the PWM values and each run's condition `[amplitude deg, frequency Hz]` to sampo-core's
//! [`PaperSettings::fit`]. The result is stored as `compensation.json` beside `model.json`
//! (which lists it with its SHA-256) by `identify --compensation-data DIR[,DIR...]`; the EM-MPC
//! uses it with `--compensation paper` ([`crate::control::compensation`]).
//!
//! Reading is strict: unknown keys, another format or version, numbers that do not make a
//! valid compensation, or a file whose SHA-256 differs from the one `model.json` records are
//! [`IdentifyError::Model`] naming the file and field.

use std::path::Path;

use sampo_core::compensation::{
    ClusterCount, ConditionBasis, ConditionData, PaperCompensation, PaperCompensationParts,
    PaperSettings,
};
use sampo_core::{Dynamics, Forecast};
use serde::{Deserialize, Serialize};

use super::data::{DataFile, LoadedDataset, sha256_hex};
use super::error::{IdentifyError, IdentifyResult};
use super::features::PlatformSeries;
use super::regressor::PlatformModel;
use crate::estimate::GyroIntegratorSettings;
use crate::experiments::Condition;

/// The compensation file of a model directory.
pub const COMPENSATION_FILE: &str = "compensation.json";
/// The `format` value of a compensation file.
pub const COMPENSATION_FORMAT: &str = "inertial-platform-compensation";
/// The current compensation format version.
pub const COMPENSATION_VERSION: u32 = 1;
/// The condition features, in order.
pub const CONDITION_FEATURES: [&str; 2] = ["amplitude_deg", "frequency_hz"];

/// Settings of [`fit_compensation`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CompensationFitSettings {
    /// Number of PWM clusters `N_e` (`>= 1`). Default 20 (the paper).
    pub clusters: usize,
    /// Instead of `clusters`, the paper's smallest-variance rule over these candidates (empty:
    /// use `clusters`). Default empty.
    pub cluster_candidates: Vec<usize>,
    /// Residuals a (cluster, condition) cell needs to enter the regression (`>= 2`). Default 5.
    pub min_points: usize,
    /// Ridge penalty on the non-constant coefficients of the regression over conditions
    /// (`>= 0`); a small one lets a cluster seen at few conditions shrink towards its mean
    /// instead of failing the fit. Default 1e-3.
    pub ridge: f64,
    /// Regress on constant, linear and squared terms (the paper) or also the cross term
    /// `A f`. Default `false` (the paper's basis).
    pub cross_term: bool,
}

impl Default for CompensationFitSettings {
    fn default() -> Self {
        Self {
            clusters: 20,
            cluster_candidates: Vec::new(),
            min_points: 5,
            ridge: 1e-3,
            cross_term: false,
        }
    }
}

impl CompensationFitSettings {
    /// The settings in sampo-core's terms.
    pub fn paper(&self) -> PaperSettings {
        PaperSettings {
            clusters: if self.cluster_candidates.is_empty() {
                ClusterCount::Fixed(self.clusters)
            } else {
                ClusterCount::SmallestVariance(self.cluster_candidates.clone())
            },
            basis: if self.cross_term {
                ConditionBasis::QuadraticWithCross
            } else {
                ConditionBasis::Quadratic
            },
            min_points: self.min_points,
            ridge: self.ridge,
        }
    }
}

/// A fitted compensation with what it was fitted on.
#[derive(Debug, Clone, PartialEq)]
pub struct FittedCompensation {
    /// The compensation.
    pub paper: PaperCompensation,
    /// The settings of the fit.
    pub settings: CompensationFitSettings,
    /// The training conditions, in the order first seen.
    pub conditions: Vec<Condition>,
    /// Residuals used per condition.
    pub residuals_per_condition: Vec<usize>,
    /// The files that fed the fit.
    pub data: Vec<DataFile>,
}

/// One run's PWM values and the model's one-step rate residuals at them.
fn run_residuals(
    model: &PlatformModel,
    series: &PlatformSeries,
    inputs: &mut Vec<f64>,
    residuals: &mut Vec<f64>,
) -> IdentifyResult<()> {
    let spec = &model.spec().narx;
    let n_e = spec.num_exogenous();
    let exo = |t: usize| -> &[f64] {
        if n_e == 0 {
            &[]
        } else {
            &series.exogenous[2 * t..2 * t + n_e]
        }
    };
    let mut forecast = if n_e == 0 {
        Forecast::none()
    } else {
        Forecast::zeros(model.forecast_rows_needed(1), n_e)
    };
    let n = series.len();
    if n < 2 {
        return Ok(());
    }
    let mut state =
        model.constant_state(series.rate[0], &[series.pwm[0]], exo(0), series.angle[0])?;
    let mut scratch = state.clone();
    // The controller's measured state is complete once the lags are filled.
    let warmup = spec.history_len();
    for t in 1..n - 1 {
        model.observe(
            &mut state,
            &[series.pwm[t - 1]],
            exo(t - 1),
            series.rate[t],
            series.angle[t],
        )?;
        if t < warmup {
            continue;
        }
        for j in 0..forecast.horizon() {
            forecast.row_mut(j).copy_from_slice(exo((t + j).min(n - 1)));
        }
        scratch.clone_from(&state);
        model.step(&mut scratch, &[series.pwm[t]], 0, &forecast);
        let residual = series.rate[t + 1] - scratch.output();
        if residual.is_finite() {
            inputs.push(series.pwm[t]);
            residuals.push(residual);
        }
    }
    Ok(())
}

/// Fits the paper's compensation of `model` on every run of `datasets`, the runs measured
/// with `gyro` (the model's own: `TrainingRecord::settings.gyro`).
///
/// # Errors
/// [`IdentifyError::Data`] without any run, [`IdentifyError::Learned`] if a run does not fit
/// the model's layout, and the fit's errors (e.g. too few conditions for the basis without a
/// ridge) as [`IdentifyError::Data`] naming the compensation.
pub fn fit_compensation(
    model: &PlatformModel,
    datasets: &[LoadedDataset],
    gyro: GyroIntegratorSettings,
    settings: &CompensationFitSettings,
) -> IdentifyResult<FittedCompensation> {
    let mut conditions: Vec<Condition> = Vec::new();
    let mut per_condition: Vec<(Vec<f64>, Vec<f64>)> = Vec::new();
    for run in datasets.iter().flat_map(|d| &d.runs) {
        let series = PlatformSeries::from_steps(&run.steps, gyro)?;
        let c = match conditions.iter().position(|c| *c == run.condition) {
            Some(c) => c,
            None => {
                conditions.push(run.condition);
                per_condition.push((Vec::new(), Vec::new()));
                conditions.len() - 1
            }
        };
        let (inputs, residuals) = &mut per_condition[c];
        run_residuals(model, &series, inputs, residuals)?;
    }
    if conditions.is_empty() {
        return Err(IdentifyError::Data(
            "compensation: the compensation datasets hold no run".to_owned(),
        ));
    }
    let features: Vec<[f64; 2]> = conditions
        .iter()
        .map(|c| [c.amplitude_deg, c.frequency_hz])
        .collect();
    let data: Vec<ConditionData<'_>> = features
        .iter()
        .zip(&per_condition)
        .map(|(f, (inputs, residuals))| ConditionData {
            features: f,
            inputs,
            residuals,
        })
        .collect();
    let paper = settings
        .paper()
        .fit(&data)
        .map_err(|e| IdentifyError::Data(format!("compensation: {e}")))?;
    Ok(FittedCompensation {
        paper,
        settings: settings.clone(),
        conditions,
        residuals_per_condition: per_condition.iter().map(|(i, _)| i.len()).collect(),
        data: datasets.iter().flat_map(|d| d.files.clone()).collect(),
    })
}

/// The regression basis as stored.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
enum BasisJson {
    Linear,
    Quadratic,
    QuadraticWithCross,
}

/// `compensation.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct CompensationJson {
    format: String,
    format_version: u32,
    /// The condition features, in order (`amplitude_deg`, `frequency_hz`).
    features: Vec<String>,
    settings: CompensationFitSettings,
    conditions: Vec<Condition>,
    residuals_per_condition: Vec<usize>,
    data: Vec<DataFile>,
    centers: Vec<f64>,
    basis: BasisJson,
    feature_center: Vec<f64>,
    feature_scale: Vec<f64>,
    mean_coefficients: Vec<f64>,
    variance_coefficients: Vec<f64>,
}

/// The text of `compensation.json` for `fitted`.
///
/// # Errors
/// A basis this format does not know (a newer sampo-core), as [`IdentifyError::Data`].
pub fn compensation_text(fitted: &FittedCompensation) -> IdentifyResult<String> {
    let parts = fitted.paper.to_parts();
    let basis = match parts.basis {
        ConditionBasis::Linear => BasisJson::Linear,
        ConditionBasis::Quadratic => BasisJson::Quadratic,
        ConditionBasis::QuadraticWithCross => BasisJson::QuadraticWithCross,
        other => {
            return Err(IdentifyError::Data(format!(
                "compensation: basis {other:?} has no stored form"
            )));
        }
    };
    let json = CompensationJson {
        format: COMPENSATION_FORMAT.to_owned(),
        format_version: COMPENSATION_VERSION,
        features: CONDITION_FEATURES.iter().map(|s| (*s).to_owned()).collect(),
        settings: fitted.settings.clone(),
        conditions: fitted.conditions.clone(),
        residuals_per_condition: fitted.residuals_per_condition.clone(),
        data: fitted.data.clone(),
        centers: parts.centers,
        basis,
        feature_center: parts.feature_center,
        feature_scale: parts.feature_scale,
        mean_coefficients: parts.mean_coefficients,
        variance_coefficients: parts.variance_coefficients,
    };
    serde_json::to_string_pretty(&json).map_err(|e| IdentifyError::Data(e.to_string()))
}

/// Reads `compensation.json` from `dir`, checking its SHA-256 against `sha256` (the one
/// `model.json` records).
///
/// # Errors
/// [`IdentifyError::Io`] for a missing file, [`IdentifyError::Model`] naming the file and
/// field for anything else.
pub fn read_compensation(
    dir: &Path,
    file: &str,
    sha256: &str,
) -> IdentifyResult<FittedCompensation> {
    let path = dir.join(file);
    let bytes = crate::report::read_regular_file(&path).map_err(|source| IdentifyError::Io {
        action: "cannot read compensation file",
        path: path.clone(),
        source,
    })?;
    parse_compensation(&path, &bytes, sha256)
}

/// The compensation from the bytes of its file read from `path` (named in errors), checked
/// against `sha256`; [`read_compensation`] after reading, the model reader's in-memory path.
///
/// # Errors
/// [`IdentifyError::Model`] naming the file and field.
pub fn parse_compensation(
    path: &Path,
    bytes: &[u8],
    sha256: &str,
) -> IdentifyResult<FittedCompensation> {
    let fail = |field: &str, message: String| IdentifyError::Model {
        path: path.to_owned(),
        field: field.to_owned(),
        message,
    };
    let sha = sha256_hex(bytes);
    if sha != sha256 {
        return Err(fail(
            "",
            format!("has SHA-256 {sha}, the model file records {sha256} (corrupted or replaced)"),
        ));
    }
    let text = std::str::from_utf8(bytes).map_err(|e| fail("", e.to_string()))?;
    let json: CompensationJson = serde_json::from_str(text).map_err(|e| fail("", e.to_string()))?;
    if json.format != COMPENSATION_FORMAT {
        return Err(fail(
            "format",
            format!("is `{}`, expected `{COMPENSATION_FORMAT}`", json.format),
        ));
    }
    if json.format_version != COMPENSATION_VERSION {
        return Err(fail(
            "format_version",
            format!(
                "{} is not supported (expected {COMPENSATION_VERSION})",
                json.format_version
            ),
        ));
    }
    if json.features != CONDITION_FEATURES {
        return Err(fail(
            "features",
            format!("are {:?}, expected {CONDITION_FEATURES:?}", json.features),
        ));
    }
    if json.conditions.len() != json.residuals_per_condition.len() {
        return Err(fail(
            "residuals_per_condition",
            format!(
                "{} entries for {} conditions",
                json.residuals_per_condition.len(),
                json.conditions.len()
            ),
        ));
    }
    let paper = PaperCompensation::from_parts(PaperCompensationParts {
        centers: json.centers,
        basis: match json.basis {
            BasisJson::Linear => ConditionBasis::Linear,
            BasisJson::Quadratic => ConditionBasis::Quadratic,
            BasisJson::QuadraticWithCross => ConditionBasis::QuadraticWithCross,
        },
        feature_center: json.feature_center,
        feature_scale: json.feature_scale,
        mean_coefficients: json.mean_coefficients,
        variance_coefficients: json.variance_coefficients,
    })
    .map_err(|e| fail("", e.to_string()))?;
    if paper.num_features() != CONDITION_FEATURES.len() {
        return Err(fail(
            "feature_center",
            format!(
                "{} features, expected {}",
                paper.num_features(),
                CONDITION_FEATURES.len()
            ),
        ));
    }
    Ok(FittedCompensation {
        paper,
        settings: json.settings,
        conditions: json.conditions,
        residuals_per_condition: json.residuals_per_condition,
        data: json.data,
    })
}
