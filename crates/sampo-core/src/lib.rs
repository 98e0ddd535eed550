//! # sampo-core
//!
//! Sampling-based model predictive control of black-box systems: the framework of Zhao, Yang
//! and Li (Electronics 2024, 13, 4945), Sections 3.1-3.2 and Algorithm 1.
#![forbid(unsafe_code)]
// Index loops mirror the matrix formulas of the paper; iterator chains would hide them.
#![allow(clippy::needless_range_loop)]

pub mod constraint;
pub mod cost;
pub mod dual;
pub mod dynamics;
pub mod error;
pub mod learned;
pub mod mcem;
pub mod policy;
pub mod receding;
pub mod rng;
pub mod weighting;

pub use constraint::{BoxRate, Constraint, InputBounds, Unconstrained};
pub use cost::{Cost, QuadraticTracking};
pub use dual::{Dual, DualSettings, StepSchedule};
pub use dynamics::{Dynamics, Forecast};
pub use error::{Error, Result};
pub use learned::{LearnedError, NarxDynamics, Regressor};
pub use mcem::{
    IterationInfo, McEm, McEmSettings, McEmWorkspace, NoObserver, Observer, Outcome, Problem,
    Status, StepInput,
};
pub use policy::{DiagonalGaussian, FitReport, FullGaussian, GaussianSettings, Policy, TailFill};
pub use receding::{
    ControllerSettings, CovarianceReset, RecedingHorizon, SafetyNet, StepReport, WarmStartTail,
};
pub use rng::{SampleRng, StreamKey};
pub use weighting::{Exponential, SigmoidRankElites, UniformElites, Weighting};
