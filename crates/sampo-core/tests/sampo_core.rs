//! The integration tests of sampo-core, one binary with a module per topic.

// Index loops mirror the matrix formulas of the test systems.
#![allow(clippy::needless_range_loop)]

#[path = "sampo_core/common.rs"]
mod common;

#[path = "sampo_core/constraint_modes.rs"]
mod constraint_modes;
#[path = "sampo_core/constraint_sets.rs"]
mod constraint_sets;
#[path = "sampo_core/constraints.rs"]
mod constraints;
#[path = "sampo_core/controller.rs"]
mod controller;
#[path = "sampo_core/deadline.rs"]
mod deadline;
#[path = "sampo_core/determinism.rs"]
mod determinism;
#[path = "sampo_core/extension_points.rs"]
mod extension_points;
#[path = "sampo_core/lq_optimum.rs"]
mod lq_optimum;
#[path = "sampo_core/nan_samples.rs"]
mod nan_samples;
#[path = "sampo_core/outside_user.rs"]
mod outside_user;
#[path = "sampo_core/plugins.rs"]
mod plugins;
#[path = "sampo_core/projection_batch.rs"]
mod projection_batch;
#[path = "sampo_core/properties.rs"]
mod properties;
#[path = "sampo_core/safety_net.rs"]
mod safety_net;
#[path = "sampo_core/settings_errors.rs"]
mod settings_errors;
#[path = "sampo_core/two_inputs.rs"]
mod two_inputs;
#[path = "sampo_core/validation.rs"]
mod validation;
#[path = "sampo_core/weights.rs"]
mod weights;
