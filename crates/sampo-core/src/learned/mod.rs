//! Learned dynamics from any regressor: NARX models whose next output is predicted from lags of
//! the output, the inputs and exogenous signals (or their forecasts).
//!
//! - [`Regressor`]: a fitted single-output model with a batched evaluation (implemented by
//!   [`LinearModel`], [`Residual`] and, in sampo-trees, `TreeEnsemble`).
//! - [`FeatureSpec`] / [`Signal`]: the NARX layout and the feature names (valid LightGBM
//!   `feature_names`), [`build_training_set`] turns [`Recording`]s into a [`TrainingSet`].
//! - [`LinearParams`] fits a [`LinearModel`] by least squares (optionally ridge) with fixed
//!   [`NonlinearFeature`]s (tanh at given scales, cubes, products).
//! - [`Residual`] / [`fit_base_and_residual`]: a base model plus a model of its residuals, fitted
//!   through any [`Learner`] (a closure is enough).
//! - [`IntegratedNarx`] / [`IntegratedSpec`]: NARX dynamics whose state also carries the
//!   integral of the output (cost on the integral, regressor on the output), with derived
//!   features (the integral, differences of features) computed once for training and rollouts.
//! - [`NarxDynamics`]: any regressor as sampo-core [`Dynamics`](crate::Dynamics); the batched
//!   step makes one `predict_batch` call per horizon step for all samples.
//!
//! # Example: identify a system from data and roll the model forward
//! ```
//! use sampo_core::learned::{
//!     build_training_set, FeatureSpec, LinearParams, NarxDynamics, NonlinearFeature, Recording,
//!     Signal, Target,
//! };
//! use sampo_core::{Dynamics, Forecast};
//!
//! // The "black box": y(t+1) = 0.8 y(t) + 0.5 tanh(2 u(t)).
//! let u: Vec<f64> = (0..200).map(|t| ((t * 37 % 17) as f64 - 8.0) / 4.0).collect();
//! let mut y = vec![0.0; 200];
//! for t in 0..199 {
//!     y[t + 1] = 0.8 * y[t] + 0.5 * (2.0 * u[t]).tanh();
//! }
//! let spec = FeatureSpec {
//!     output: Signal::lags("y", 1),
//!     inputs: vec![Signal::lags("u", 1)],
//!     exogenous: vec![],
//!     target: Target::Absolute,
//! };
//! let data = build_training_set(&spec, &[Recording { outputs: &y, inputs: &u, exogenous: &[] }])
//!     .unwrap();
//! let params = LinearParams {
//!     nonlinear: NonlinearFeature::tanh_scales(1, &[2.0]),
//!     ..LinearParams::default()
//! };
//! let model = params.fit(&data.features, &data.targets).unwrap();
//! let narx = NarxDynamics::new(spec, model).unwrap();
//!
//! let mut state = narx.constant_state(0.0, &[0.0], &[]).unwrap();
//! narx.step(&mut state, &[1.0], 0, &Forecast::none());
//! assert!((state.output() - 0.5 * 2.0f64.tanh()).abs() < 1e-9);
//! ```

mod composite;
mod error;
mod features;
mod integrated;
mod linear;
mod narx;
mod regressor;

pub use composite::{
    CompositeFitError, CompositeFitResult, Learner, Residual, fit_base_and_residual, residuals,
};
pub use error::{LearnedError, LearnedResult};
pub use features::{
    FeatureMatrix, FeatureSpec, MAX_OFFSET, Recording, Signal, Target, TrainingSet,
    build_training_set,
};
pub use integrated::{
    DerivedFeature, IntegratedNarx, IntegratedRecording, IntegratedSpec, IntegratedState, Operand,
    RolloutErrors,
};
pub use linear::{LinearModel, LinearParams, NonlinearFeature};
pub use narx::{NarxDynamics, NarxOutput, NarxState};
pub use regressor::Regressor;
