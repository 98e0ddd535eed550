//! Compensation of a learned model's residuals across operating conditions: the paper's
//! (Section 3.3, Algorithm 2) and an adaptive one of our own, as a [`Dynamics`](crate::Dynamics) wrapper for any
//! model whose output can be corrected ([`CorrectableOutput`], implemented by
//! [`NarxDynamics`](crate::learned::NarxDynamics) and, correcting the integral too, by
//! [`IntegratedNarx`](crate::learned::IntegratedNarx) in [`integrated`]).
//!
//! - [`KMeans1d`] ([`kmeans`]): optimal (exact) 1-D k-means, our dynamic programme (the module
//!   docs say why not the `ckmeans` crate).
//! - [`PaperSettings`] / [`PaperCompensation`] ([`paper`]): the main model's residuals at several
//!   training conditions ([`ConditionData`]), clustered by input into `N_e` groups (default 20,
//!   or the paper's smallest-variance rule), a Gaussian per cluster and condition, and a
//!   polynomial regression of their means and variances on the condition's features.
//! - [`AdaptiveCorrection`] ([`adaptive`]): recursive least squares with forgetting over a few
//!   [`ResidualFeatures`] of the prediction, learnt from the one-step errors the controller
//!   observes; bounded, reset on a change of condition, switchable, and it does not drift on
//!   noise.
//! - [`Compensated`] ([`wrapper`]): the model with either or both parts added to its output in
//!   every rollout step; the paper's part as its mean or sampled from the sample's own
//!   deterministic stream ([`PaperMode`]).
//!
//! The condition is whatever features describe the operating point (for the inertial platform:
//! the vibration amplitude and frequency); nothing here depends on a plant.
//!
//! # Online use, each control step
//! 1. `model.set_condition(&features)?` with the current condition (e.g. the vibration
//!    estimate);
//! 2. `model.observe(&state_before, &applied_input, &forecast, measured_output)?` with the
//!    last step (the adaptive part learns from it);
//! 3. the controller's rollouts step the wrapped model as any [`Dynamics`](crate::Dynamics)
//!    (`RecedingHorizon::problem_mut().dynamics` reaches it inside a controller).
//!
//! # Example: a model identified at one condition, compensated at another
//! ```
//! use sampo_core::compensation::{
//!     AdaptiveSettings, ClusterCount, Compensated, ConditionData, CorrectableOutput,
//!     InputAffine, PaperMode, PaperSettings,
//! };
//! use sampo_core::{Dynamics, Forecast};
//!
//! /// The main model, identified at one condition: y' = 0.9 y + 0.1 u.
//! struct Model;
//! impl Dynamics for Model {
//!     type State = f64;
//!     fn control_dim(&self) -> usize {
//!         1
//!     }
//!     fn step(&self, y: &mut f64, u: &[f64], _k: usize, _forecast: &Forecast) {
//!         *y = 0.9 * *y + 0.1 * u[0];
//!     }
//! }
//! impl CorrectableOutput for Model {
//!     fn output(&self, y: &f64) -> f64 {
//!         *y
//!     }
//!     fn correct_output(&self, y: &mut f64, delta: f64) {
//!         *y += delta;
//!     }
//! }
//!
//! // The plant's input gain grows with the condition a: y' = 0.9 y + (0.1 + 0.02 a^2) u.
//! let plant = |a: f64, y: f64, u: f64| 0.9 * y + (0.1 + 0.02 * a * a) * u;
//! let inputs: Vec<f64> = (0..400).map(|t| f64::from(t % 10)).collect();
//! let runs: Vec<([f64; 1], Vec<f64>)> = [1.0, 2.0, 3.0, 4.0]
//!     .into_iter()
//!     .map(|a| {
//!         // Residuals: the plant's next output minus the model's, from y = 0.
//!         let r = inputs.iter().map(|&u| plant(a, 0.0, u) - 0.1 * u).collect();
//!         ([a], r)
//!     })
//!     .collect();
//! let conditions: Vec<ConditionData> = runs
//!     .iter()
//!     .map(|(a, r)| ConditionData { features: a, inputs: &inputs, residuals: r })
//!     .collect();
//! let paper = PaperSettings { clusters: ClusterCount::Fixed(10), ..PaperSettings::default() }
//!     .fit(&conditions)?;
//!
//! // At the unseen condition a = 2.5 the compensated model predicts the plant.
//! let mut model = Compensated::new(Model, 0)?
//!     .with_paper(paper, PaperMode::Mean, &[2.5])?
//!     .with_adaptive(AdaptiveSettings::default(), InputAffine::default())?;
//! let mut y = 0.0;
//! model.step(&mut y, &[4.0], 0, &Forecast::none());
//! assert!((y - plant(2.5, 0.0, 4.0)).abs() < 1e-9, "{y}");
//!
//! // Online, each control step: the condition, then the observed one-step error.
//! model.set_condition(&[2.5])?;
//! model.observe(&0.0, &[4.0], &Forecast::none(), plant(2.5, 0.0, 4.0))?;
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod adaptive;
mod error;
pub mod integrated;
pub mod kmeans;
pub mod paper;
pub mod trial;
pub mod wrapper;

pub use adaptive::{
    AdaptiveCorrection, AdaptiveSettings, Bias, InputAffine, MAX_ADAPTIVE_FEATURES, ObserveStatus,
    ResidualFeatures,
};
pub use error::{CompensationError, CompensationResult};
pub use kmeans::KMeans1d;
pub use paper::{
    CandidateScore, ClusterCount, ClusterResidual, ConditionBasis, ConditionData,
    MAX_CONDITION_FEATURES, PaperCompensation, PaperCompensationParts, PaperSettings,
};
pub use trial::{Trial, TrialPhase, TrialSettings};
pub use wrapper::{Compensated, ConditionUpdate, CorrectableOutput, PaperMode};
