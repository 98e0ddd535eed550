//! Integration tests of `sampo_trees::train`: accuracy against LightGBM fixtures, parameter and
//! dataset validation, determinism across thread counts, early stopping and callbacks.

#[path = "train/accuracy.rs"]
mod accuracy;
#[path = "train/behaviour.rs"]
mod behaviour;
#[path = "train/fixtures.rs"]
mod fixtures;
#[path = "train/validation.rs"]
mod validation;
