//! # sampo-core
//!
//! Sampling-based model predictive control (MPC) of black-box systems: the framework of Zhao,
//! Yang and Li, *Data-Driven MPC Scheme for Inertial Platform with Uncertain Systems Against
//! External Vibrations* (Electronics 2024, 13, 4945), Sections 3.1-3.2 and Algorithm 1, for any
//! model that can be stepped forward, differentiable or not.
//!
//! ## What it offers
//! - The plugin traits: [`Dynamics`] (the model, with an explicit exogenous [`Forecast`] and a
//!   batched step), [`Cost`], [`Constraint`], [`Policy`] (the sampling distribution) and
//!   [`Weighting`].
//! - Provided implementations: [`QuadraticTracking`] (output tracking plus `||u - u_ref||_P`),
//!   [`BoxRate`] (box and rate limits, composed of [`InputBounds`] and [`RateLimit`]),
//!   [`Intersection`] (any two constraints at once), [`FullGaussian`] (the paper) and [`DiagonalGaussian`],
//!   [`SigmoidRankElites`] (the paper, eqs. 7-8), [`UniformElites`] (CEM) and [`Exponential`]
//!   (MPPI).
//! - [`Problem`] ([`problem`]): dynamics, cost and constraint; [`McEm`] ([`mcem`]): the
//!   Monte-Carlo EM optimizer of Algorithm 1 with a caller-owned [`McEmWorkspace`]; the Lagrange dual ([`dual`]); the receding-horizon controller
//!   [`RecedingHorizon`] ([`receding`]) with warm start, deadline, observer, safety net and a
//!   [`StepReport`].
//! - Learned dynamics from any regressor ([`learned`]) and the compensation of a learned
//!   model's residuals across operating conditions ([`compensation`]: the paper's Section 3.3
//!   and an adaptive correction, as a [`Compensated`] wrapper).
//! - Deterministic, thread-count independent randomness ([`rng`]); rayon behind the default
//!   `parallel` feature, with identical results either way. The rollouts run on rayon's
//!   current thread pool (the global one, sized by `RAYON_NUM_THREADS`, or the pool a step is
//!   called inside with `ThreadPool::install`).
//!
//! ## Example: your own system
//! ```
//! use sampo_core::{
//!     BoxRate, ControllerSettings, Dynamics, Forecast, FullGaussian, GaussianSettings, InputBounds,
//!     Problem, QuadraticTracking, RecedingHorizon, SafetyNet, SigmoidRankElites, Status,
//! };
//!
//! /// A black box: a cart with friction that only moves when pushed hard enough.
//! struct StickyCart;
//!
//! impl Dynamics for StickyCart {
//!     type State = [f64; 2]; // position, velocity
//!     fn control_dim(&self) -> usize {
//!         1
//!     }
//!     fn step(&self, x: &mut [f64; 2], u: &[f64], _k: usize, _forecast: &Forecast) {
//!         let push = if u[0].abs() < 0.2 { 0.0 } else { u[0] }; // not differentiable
//!         x[1] = 0.8 * x[1] + 0.1 * push;
//!         x[0] += 0.1 * x[1];
//!     }
//! }
//!
//! let horizon = 6; // the paper's N
//! // Track position 1.0; penalise the input about the neutral input 0.
//! let mut cost = QuadraticTracking::new(
//!     |x: &[f64; 2], y: &mut [f64]| y[0] = x[0],
//!     vec![1.0],
//!     vec![0.001],
//!     vec![0.0],
//!     horizon,
//! )?;
//! cost.reference_mut().fill(1.0);
//! let bounds = InputBounds::uniform(1, -1.0, 1.0)?;
//! let mut controller = RecedingHorizon::new(
//!     Problem { dynamics: StickyCart, cost, constraint: BoxRate::with_rate(bounds.clone(), vec![0.5])? },
//!     FullGaussian::new(GaussianSettings { horizon, ..GaussianSettings::default() })?,
//!     SigmoidRankElites::default(), // alpha = 0.4, phi = 0.02
//!     SafetyNet::new(bounds, vec![0.0])?,
//!     ControllerSettings::default(), // M_s = 50, M_I = 5
//! )?;
//!
//! let mut x = [0.0, 0.0];
//! for _ in 0..150 {
//!     let report = controller.step(&x, &Forecast::none());
//!     assert_ne!(report.outcome.status, Status::NumericalError);
//!     let u = report.input[0]; // finite and inside [-1, 1], always
//!     StickyCart.step(&mut x, &[u], 0, &Forecast::none());
//! }
//! assert!((x[0] - 1.0).abs() < 0.15, "position {}", x[0]);
//! # Ok::<(), sampo_core::Error>(())
//! ```
#![forbid(unsafe_code)]
// Index loops mirror the matrix formulas of the paper; iterator chains would hide them.
#![allow(clippy::needless_range_loop)]

pub mod clock;
pub mod compensation;
pub mod constraint;
pub mod cost;
pub mod dual;
pub mod dynamics;
pub mod error;
pub mod faults;
pub mod learned;
pub mod mcem;
pub mod policy;
pub mod problem;
pub mod receding;
pub mod rng;
pub mod safety;
pub mod scratch;
pub mod setting;
pub mod weighting;

/// The `rand` version [`SampleRng`] implements `RngCore` for, so a plugin can use `rand`'s
/// distributions with it without matching versions; [`SampleRng`]'s plain methods
/// (`next_u64`, `uniform`, `standard_normal`) need no `rand` at all.
pub use rand;

pub use clock::{Clock, SystemClock, VirtualClock};
pub use compensation::{Compensated, CompensationError, CorrectableOutput};
pub use constraint::{
    BoxRate, Constraint, InputBounds, Intersection, RateLimit, SampleHandling, Unconstrained,
};
pub use cost::{Cost, OutputMap, QuadraticTracking};
pub use dual::{Dual, DualSettings, DualUpdate, StepSchedule};
pub use dynamics::{Dynamics, Forecast};
pub use error::{Error, PluginError, Result};
pub use learned::{LearnedError, NarxDynamics, Regressor};
pub use mcem::{
    IterationInfo, McEm, McEmSettings, McEmWorkspace, NoObserver, Observer, Outcome, Status,
};
pub use policy::{DiagonalGaussian, FitReport, FullGaussian, GaussianSettings, Policy, TailFill};
pub use problem::{Problem, StepInput};
pub use receding::{
    ControllerSettings, CovarianceReset, DeadlineCounts, RecedingHorizon, StepReport, WarmStartTail,
};
pub use rng::{SampleRng, StreamKey};
pub use safety::SafetyNet;
pub use scratch::Scratch;
pub use setting::{InvalidSetting, SettingValue};
pub use weighting::{Exponential, SigmoidRankElites, UniformElites, Weighting};
