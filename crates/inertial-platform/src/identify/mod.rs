//! System identification of the platform from `collect` datasets, and the model directory.
//!
//! - [`data`]: reading a dataset (metadata and CSV, with their SHA-256).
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
    Identified, IdentifySettings, PredictionErrors, RunRole, TrainingRecord, TreeSettings, identify,
};
pub use model_dir::{
    LoadedModel, MODEL_FILE, ModelExpectations, TREES_FILE, parse_model, plant_mismatch,
    read_model, write_model, write_model_with,
};
pub use regressor::{PlatformModel, PlatformRegressor};
