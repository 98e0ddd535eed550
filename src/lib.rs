//! # sampo
//!
//! Sampling-based model predictive control (MPC) of black-box systems.
//!
//! This umbrella crate re-exports the workspace members:
//! - [`core`]: the generic framework (traits, the Monte-Carlo EM optimizer, the Lagrange dual,
//!   the receding-horizon controller);
//! - [`trees`]: gradient-boosted tree ensembles (training, LightGBM model files, fast inference);
//! - [`platform`]: the paper's inertial-platform application.
#![forbid(unsafe_code)]

pub use inertial_platform as platform;
pub use sampo_core as core;
pub use sampo_trees as trees;

/// The README's Rust code blocks, compiled and run as doctests by `cargo test`.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
pub struct ReadmeDoctests;
