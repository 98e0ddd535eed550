//! The model directory `identify` writes and `--model` reads:
//!
//! - `model.json`: the format, the formulation, the feature spec and names, the linear part
//!   (coefficients, intercept, nonlinear features), the trees file's name and SHA-256, and the
//!   training record (data files with their SHA-256, settings, seed, plant, crate version,
//!   held-out errors);
//! - `trees.txt` (when the model has trees): a LightGBM text model (LightGBM loads it);
//! - `compensation.json` (when fitted, `identify --compensation-data`): the paper's
//!   compensation ([`super::compensation`]), listed in `model.json` with its SHA-256.
//!
//! The directory is built beside its place and swapped in whole when complete. Reading is strict: a missing
//! or corrupted file, unknown keys, a feature spec that does not match the formulation's, a
//! model for another formulation or another plant are [`IdentifyError`]s naming file and field.

use std::path::{Path, PathBuf};

use sampo_core::learned::{
    IntegratedSpec, LinearModel, NonlinearFeature, Operand, Residual, Signal, Target,
};
use sampo_trees::compiled::CompileSettings;
use sampo_trees::regressor::CompiledRegressor;
use serde::{Deserialize, Serialize};

use super::compensation::{
    COMPENSATION_FILE, FittedCompensation, compensation_text, parse_compensation,
};
use super::data::{plain_file_name, plant_difference, sha256_hex};
use super::error::{IdentifyError, IdentifyResult};
use super::features::Formulation;
use super::fit::{Identified, TrainingRecord};
use super::regressor::{PlatformModel, PlatformRegressor};
use crate::plant::PlantParams;
use crate::report::OutputDir;
use crate::report::atomic::StagedDir;

/// The model description file.
pub const MODEL_FILE: &str = "model.json";
/// The trees file (LightGBM text format).
pub const TREES_FILE: &str = "trees.txt";
/// The `format` value of a model file.
pub const MODEL_FORMAT: &str = "inertial-platform-model";
/// The current model format version.
pub const MODEL_VERSION: u32 = 1;
/// Every file a model directory may hold (what `identify` may replace).
pub const OWNED_FILES: [&str; 3] = [TREES_FILE, COMPENSATION_FILE, MODEL_FILE];

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct SignalJson {
    name: String,
    offsets: Vec<i32>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "snake_case")]
enum OperandJson {
    Integral,
    Feature(String),
    Constant(f64),
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct DerivedJson {
    name: String,
    plus: OperandJson,
    minus: Option<OperandJson>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct SpecJson {
    output: SignalJson,
    inputs: Vec<SignalJson>,
    exogenous: Vec<SignalJson>,
    /// `absolute` or `increment`.
    target: String,
    derived: Vec<DerivedJson>,
    dt: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, tag = "kind", rename_all = "snake_case")]
enum NonlinearJson {
    Tanh { feature: usize, scale: f64 },
    Cube { feature: usize },
    Product { a: usize, b: usize },
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct LinearJson {
    coefficients: Vec<f64>,
    intercept: f64,
    nonlinear: Vec<NonlinearJson>,
    nonlinear_coefficients: Vec<f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct TreesJson {
    file: String,
    sha256: String,
    num_trees: usize,
}

/// The entry of `compensation.json` in `model.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct CompensationEntry {
    file: String,
    sha256: String,
    conditions: usize,
}

/// The content of `model.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ModelJson {
    format: String,
    format_version: u32,
    crate_version: String,
    formulation: Formulation,
    spec: SpecJson,
    feature_names: Vec<String>,
    linear: Option<LinearJson>,
    trees: Option<TreesJson>,
    training: TrainingRecord,
    /// Absent in models without a compensation (and in those written before it existed).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    compensation: Option<CompensationEntry>,
}

fn signal_json(s: &Signal) -> SignalJson {
    SignalJson {
        name: s.name.clone(),
        offsets: s.offsets.clone(),
    }
}

fn operand_json(o: &Operand) -> OperandJson {
    match o {
        Operand::Integral => OperandJson::Integral,
        Operand::Feature(name) => OperandJson::Feature(name.clone()),
        Operand::Constant(c) => OperandJson::Constant(*c),
        // `Operand` is exhaustive today; a new kind would need a new format version.
    }
}

fn spec_json(spec: &IntegratedSpec) -> SpecJson {
    SpecJson {
        output: signal_json(&spec.narx.output),
        inputs: spec.narx.inputs.iter().map(signal_json).collect(),
        exogenous: spec.narx.exogenous.iter().map(signal_json).collect(),
        target: match spec.narx.target {
            Target::Absolute => "absolute",
            Target::Increment => "increment",
        }
        .to_owned(),
        derived: spec
            .derived
            .iter()
            .map(|d| DerivedJson {
                name: d.name.clone(),
                plus: operand_json(&d.plus),
                minus: d.minus.as_ref().map(operand_json),
            })
            .collect(),
        dt: spec.dt,
    }
}

fn linear_json(model: &LinearModel) -> LinearJson {
    let (nonlinear, nonlinear_coefficients) = model
        .nonlinear()
        .map(|(f, c)| {
            let f = match *f {
                NonlinearFeature::Tanh { feature, scale } => NonlinearJson::Tanh { feature, scale },
                NonlinearFeature::Cube { feature } => NonlinearJson::Cube { feature },
                NonlinearFeature::Product { a, b } => NonlinearJson::Product { a, b },
            };
            (f, c)
        })
        .unzip();
    LinearJson {
        coefficients: model.coefficients().to_vec(),
        intercept: model.intercept(),
        nonlinear,
        nonlinear_coefficients,
    }
}

fn linear_model(json: &LinearJson) -> sampo_core::learned::LearnedResult<LinearModel> {
    let nonlinear = json
        .nonlinear
        .iter()
        .map(|f| match *f {
            NonlinearJson::Tanh { feature, scale } => NonlinearFeature::Tanh { feature, scale },
            NonlinearJson::Cube { feature } => NonlinearFeature::Cube { feature },
            NonlinearJson::Product { a, b } => NonlinearFeature::Product { a, b },
        })
        .collect();
    LinearModel::new(
        json.coefficients.clone(),
        json.intercept,
        nonlinear,
        json.nonlinear_coefficients.clone(),
    )
}

/// A model read back from a directory, with its record.
#[derive(Debug, Clone)]
pub struct LoadedModel {
    /// The model.
    pub model: PlatformModel,
    /// The formulation.
    pub formulation: Formulation,
    /// How it was made.
    pub record: TrainingRecord,
    /// The crate version that wrote it.
    pub crate_version: String,
    /// The directory.
    pub dir: PathBuf,
    /// The paper's compensation, if one was fitted for the model.
    pub compensation: Option<FittedCompensation>,
}

/// What [`read_model`] checks the model against.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ModelExpectations<'a> {
    /// The formulation the caller wants; `None` accepts any.
    pub formulation: Option<Formulation>,
    /// The plant the model will control; `None` skips the check.
    pub plant: Option<&'a PlantParams>,
}

/// Writes `identified` into `dir` (created if needed): `model.json` and, for a model with
/// trees, `trees.txt`. The directory is built beside `dir` and swapped in whole
/// ([`StagedDir`]), so a crash leaves the old model or the new one, never a mix; an existing
/// `dir` may hold only these two files.
///
/// # Errors
/// [`IdentifyError::Io`] / [`IdentifyError::Metadata`] if the directory or a file cannot be
/// written or `dir` holds other files, [`IdentifyError::Trees`] if the trees cannot be written
/// as LightGBM text.
pub fn write_model(dir: &Path, identified: &Identified) -> IdentifyResult<Vec<PathBuf>> {
    write_model_with(dir, identified, None)
}

/// [`write_model`] with the paper's compensation fitted for the model (`compensation.json`,
/// listed in `model.json`); all files are renamed into place only when all are complete.
///
/// # Errors
/// As [`write_model`].
pub fn write_model_with(
    dir: &Path,
    identified: &Identified,
    compensation: Option<&FittedCompensation>,
) -> IdentifyResult<Vec<PathBuf>> {
    let staged = StagedDir::prepare(dir, &OWNED_FILES)?;
    let out = OutputDir::prepare(staged.path())?;
    let compensation_text = compensation.map(compensation_text).transpose()?;
    let regressor = identified.model.regressor();
    let trees_text = regressor
        .trees()
        .map(|t| sampo_trees::lightgbm::write_model(t.model()))
        .transpose()
        .map_err(|e| IdentifyError::Trees(e.to_string()))?;
    let spec = identified.model.spec();
    let json = ModelJson {
        format: MODEL_FORMAT.to_owned(),
        format_version: MODEL_VERSION,
        crate_version: env!("CARGO_PKG_VERSION").to_owned(),
        formulation: identified.record.settings.formulation,
        spec: spec_json(spec),
        feature_names: identified.model.feature_names().to_vec(),
        linear: regressor.linear().map(linear_json),
        trees: trees_text.as_ref().map(|text| TreesJson {
            file: TREES_FILE.to_owned(),
            sha256: sha256_hex(text.as_bytes()),
            num_trees: regressor.trees().map_or(0, |t| t.model().trees.len()),
        }),
        training: identified.record.clone(),
        compensation: compensation
            .zip(compensation_text.as_ref())
            .map(|(c, text)| CompensationEntry {
                file: COMPENSATION_FILE.to_owned(),
                sha256: sha256_hex(text.as_bytes()),
                conditions: c.conditions.len(),
            }),
    };
    let text = serde_json::to_string_pretty(&json).map_err(|e| IdentifyError::Model {
        path: dir.join(MODEL_FILE),
        field: String::new(),
        message: e.to_string(),
    })?;
    // model.json last: it names the others.
    let mut files_staged = crate::report::Staged::default();
    let files = [
        trees_text.as_deref().map(|t| (TREES_FILE, t.to_owned())),
        compensation_text.map(|t| (COMPENSATION_FILE, t)),
        Some((MODEL_FILE, format!("{text}\n"))),
    ];
    for (name, content) in files.into_iter().flatten() {
        let temp = out
            .write_temp(name, |w| w.write_all(content.as_bytes()))
            .inspect_err(|_| files_staged.discard())?;
        files_staged.push(temp, name);
    }
    let written = out.commit_all(files_staged)?;
    staged.commit()?;
    // The paths under `dir` (the staging directory is now `dir`).
    Ok(written
        .iter()
        .filter_map(|p| p.file_name())
        .map(|name| dir.join(name))
        .collect())
}

/// Reads and checks the model in `dir` against `expect`: `model.json`, then the trees file it
/// names (a plain file name in `dir`); see [`parse_model`] for the checks.
///
/// # Errors
/// [`IdentifyError::Io`] for a missing file, and those of [`parse_model`].
pub fn read_model(dir: &Path, expect: ModelExpectations<'_>) -> IdentifyResult<LoadedModel> {
    let path = dir.join(MODEL_FILE);
    let bytes = crate::report::read_regular_file(&path).map_err(|source| IdentifyError::Io {
        action: "cannot read model file",
        path: path.clone(),
        source,
    })?;
    parse_model(
        dir,
        &bytes,
        &mut |name| {
            let path = dir.join(name);
            crate::report::read_regular_file(&path).map_err(|source| IdentifyError::Io {
                action: "cannot read model file",
                path,
                source,
            })
        },
        expect,
    )
}

/// The model of `dir` from the bytes of its `model.json`; `read_file` returns the bytes of
/// the trees or compensation file it names (called only with a checked, plain file name).
/// [`read_model`] reads both from disk; the fuzz target and tests call this directly.
///
/// # Errors
/// [`IdentifyError::Model`] naming the file and field for malformed JSON, another format or
/// version, a spec or feature names that differ from the formulation's, a linear or tree part
/// that is missing, extra or inconsistent, a trees file name that is not a plain name, a trees
/// file whose SHA-256 differs (corrupted) or that does not parse;
/// [`IdentifyError::FormulationMismatch`] and [`IdentifyError::PlantMismatch`]; the errors of
/// `read_file`.
pub fn parse_model(
    dir: &Path,
    model_json: &[u8],
    read_file: &mut dyn FnMut(&str) -> IdentifyResult<Vec<u8>>,
    expect: ModelExpectations<'_>,
) -> IdentifyResult<LoadedModel> {
    let path = dir.join(MODEL_FILE);
    let fail = |field: &str, message: String| IdentifyError::Model {
        path: path.clone(),
        field: field.to_owned(),
        message,
    };
    if model_json.starts_with(crate::report::metadata::BYTE_ORDER_MARK_BYTES) {
        return Err(fail(
            "",
            crate::report::metadata::BYTE_ORDER_MARK.to_owned(),
        ));
    }
    if model_json.iter().all(u8::is_ascii_whitespace) {
        return Err(fail("", crate::report::metadata::empty_file(model_json)));
    }
    let json: ModelJson =
        serde_json::from_slice(model_json).map_err(|e| fail("", e.to_string()))?;
    if json.format != MODEL_FORMAT {
        return Err(fail(
            "format",
            format!("is `{}`, expected `{MODEL_FORMAT}`", json.format),
        ));
    }
    if json.format_version != MODEL_VERSION {
        return Err(fail(
            "format_version",
            format!(
                "{} is not supported (expected {MODEL_VERSION})",
                json.format_version
            ),
        ));
    }
    if let Some(expected) = expect.formulation
        && expected != json.formulation
    {
        return Err(IdentifyError::FormulationMismatch {
            path,
            expected: expected.name(),
            found: json.formulation.name(),
        });
    }
    if json.training.settings.formulation != json.formulation {
        return Err(fail(
            "training.settings.formulation",
            format!(
                "is `{}`, but the model is `{}`",
                json.training.settings.formulation.name(),
                json.formulation.name()
            ),
        ));
    }
    let spec = json.formulation.spec();
    if json.spec != spec_json(&spec) {
        return Err(fail(
            "spec",
            format!(
                "differs from the `{}` formulation's feature spec of this crate version",
                json.formulation.name()
            ),
        ));
    }
    let names = spec.feature_names()?;
    if json.feature_names != names {
        return Err(fail(
            "feature_names",
            format!("are {:?}, the spec gives {names:?}", json.feature_names),
        ));
    }
    if let Some(plant) = expect.plant
        && let Some(mismatch) = plant_mismatch(dir, &json.training.plant, plant)
    {
        return Err(mismatch);
    }
    let trees = match &json.trees {
        None => None,
        Some(t) => {
            let name = plain_file_name(&t.file).map_err(|m| fail("trees.file", m))?;
            let bytes = read_file(name)?;
            Some(read_trees(&dir.join(name), &bytes, t, &names, &path)?)
        }
    };
    let linear = json
        .linear
        .as_ref()
        .map(linear_model)
        .transpose()
        .map_err(|e| fail("linear", e.to_string()))?;
    if let Some(l) = &linear
        && sampo_core::learned::Regressor::num_features(l) != names.len()
    {
        return Err(fail(
            "linear.coefficients",
            format!(
                "{} coefficients for {} features",
                l.coefficients().len(),
                names.len()
            ),
        ));
    }
    let regressor = match (json.formulation, linear, trees) {
        (Formulation::Paper | Formulation::NarxTrees, None, Some(t)) => PlatformRegressor::Trees(t),
        (Formulation::Hybrid, Some(l), Some(t)) => PlatformRegressor::Hybrid(
            Residual::new(l, t).map_err(|e| fail("trees", e.to_string()))?,
        ),
        (Formulation::Hybrid, Some(l), None) => PlatformRegressor::Linear(l),
        (f, linear, trees) => {
            return Err(fail(
                if linear.is_some() == (f == Formulation::Hybrid) {
                    "trees"
                } else {
                    "linear"
                },
                format!(
                    "a `{}` model needs {}; found linear: {}, trees: {}",
                    f.name(),
                    if f == Formulation::Hybrid {
                        "a linear part (and optionally trees)"
                    } else {
                        "trees and no linear part"
                    },
                    linear.is_some(),
                    trees.is_some()
                ),
            ));
        }
    };
    let model = PlatformModel::new(spec, regressor)?;
    let compensation = match &json.compensation {
        None => None,
        Some(entry) => {
            if entry.file != COMPENSATION_FILE {
                return Err(fail(
                    "compensation.file",
                    format!("is `{}`, expected `{COMPENSATION_FILE}`", entry.file),
                ));
            }
            let bytes = read_file(&entry.file)?;
            let fitted = parse_compensation(&dir.join(&entry.file), &bytes, &entry.sha256)?;
            if fitted.conditions.len() != entry.conditions {
                return Err(fail(
                    "compensation.conditions",
                    format!(
                        "{} recorded, the file holds {}",
                        entry.conditions,
                        fitted.conditions.len()
                    ),
                ));
            }
            Some(fitted)
        }
    };
    Ok(LoadedModel {
        model,
        formulation: json.formulation,
        record: json.training,
        crate_version: json.crate_version,
        dir: dir.to_owned(),
        compensation,
    })
}

fn read_trees(
    path: &Path,
    bytes: &[u8],
    entry: &TreesJson,
    names: &[String],
    model_path: &Path,
) -> IdentifyResult<CompiledRegressor> {
    let fail = |field: &str, message: String| IdentifyError::Model {
        path: path.to_owned(),
        field: field.to_owned(),
        message,
    };
    let sha = sha256_hex(bytes);
    if sha != entry.sha256 {
        return Err(IdentifyError::Model {
            path: model_path.to_owned(),
            field: "trees.sha256".to_owned(),
            message: format!(
                "`{}` has SHA-256 {sha}, the model file records {} (corrupted or replaced)",
                path.display(),
                entry.sha256
            ),
        });
    }
    let ensemble = sampo_trees::lightgbm::read_model(bytes).map_err(|e| fail("", e.to_string()))?;
    if ensemble.feature_names != names {
        return Err(fail(
            "feature_names",
            format!("are {:?}, the spec gives {names:?}", ensemble.feature_names),
        ));
    }
    if ensemble.trees.len() != entry.num_trees {
        return Err(IdentifyError::Model {
            path: model_path.to_owned(),
            field: "trees.num_trees".to_owned(),
            message: format!(
                "{} recorded, the file holds {}",
                entry.num_trees,
                ensemble.trees.len()
            ),
        });
    }
    CompiledRegressor::new(ensemble, &CompileSettings::default())
        .map_err(|e| fail("", e.to_string()))
}

/// The error of using the model in `dir`, identified on the plant `stored`, on the plant
/// `expected`: [`IdentifyError::PlantMismatch`] naming the model's metadata file and the first
/// parameter that differs (by its key, with both values); `None` when the plants are equal.
/// What [`read_model`] refuses a model with, and the note a caller that runs the model anyway
/// prints.
pub fn plant_mismatch(
    dir: &Path,
    stored: &PlantParams,
    expected: &PlantParams,
) -> Option<IdentifyError> {
    plant_difference(stored, expected).map(|(field, stored, expected)| {
        IdentifyError::PlantMismatch {
            path: dir.join(MODEL_FILE),
            field,
            stored,
            expected,
        }
    })
}

/// Rebuilds a spec from its JSON (for tests of the format).
#[cfg(test)]
fn spec_from_json(json: &SpecJson) -> IntegratedSpec {
    use sampo_core::learned::{DerivedFeature, FeatureSpec};
    let signal = |s: &SignalJson| Signal::new(s.name.clone(), s.offsets.clone());
    let operand = |o: &OperandJson| match o {
        OperandJson::Integral => Operand::Integral,
        OperandJson::Feature(n) => Operand::Feature(n.clone()),
        OperandJson::Constant(c) => Operand::Constant(*c),
    };
    IntegratedSpec {
        narx: FeatureSpec {
            output: signal(&json.output),
            inputs: json.inputs.iter().map(signal).collect(),
            exogenous: json.exogenous.iter().map(signal).collect(),
            target: if json.target == "absolute" {
                Target::Absolute
            } else {
                Target::Increment
            },
        },
        derived: json
            .derived
            .iter()
            .map(|d| {
                DerivedFeature::new(
                    d.name.clone(),
                    operand(&d.plus),
                    d.minus.as_ref().map(operand),
                )
            })
            .collect(),
        dt: json.dt,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spec_json_round_trips_for_every_formulation() {
        for f in [
            Formulation::Paper,
            Formulation::NarxTrees,
            Formulation::Hybrid,
        ] {
            let spec = f.spec();
            assert_eq!(spec_from_json(&spec_json(&spec)), spec);
        }
    }

    /// The plant check of `read_model` and the note of a run on another plant share one
    /// error: the metadata file, the first differing key and both values.
    #[test]
    fn plant_mismatch_names_the_file_and_the_first_differing_parameter() {
        let dir = Path::new("models/a");
        let plant = PlantParams::default();
        assert!(plant_mismatch(dir, &plant, &plant).is_none());
        let other = PlantParams {
            cable_stiffness: plant.cable_stiffness * 2.0,
            ..plant
        };
        let Some(IdentifyError::PlantMismatch {
            path,
            field,
            stored,
            expected,
        }) = plant_mismatch(dir, &plant, &other)
        else {
            panic!("no mismatch");
        };
        assert_eq!(path, dir.join(MODEL_FILE));
        assert_eq!(field, "cable_stiffness");
        assert_eq!(stored, plant.cable_stiffness.to_string());
        assert_eq!(expected, other.cable_stiffness.to_string());
    }
}
