//! Integration tests of sampo-trees (one test binary; each area is a module).

#[path = "sampo_trees/lightgbm/mod.rs"]
mod lightgbm;
