//! Compiled prediction allocates nothing once its workspace has grown: a counting global
//! allocator watches batches of every shape (whole groups of rows, a padded last group, short
//! tails, several blocks) on the paper-sized models, through `CompiledEnsemble` and through
//! `CompiledRegressor` (the `Regressor` the MPC calls).
//!
//! A binary of its own without the libtest harness (`harness = false`): the check runs on the
//! main thread of a process with no other thread, so nothing else allocates while it watches.

use std::alloc::System;

use sampo_core::Scratch;
use sampo_core::learned::Regressor;
use sampo_trees::compiled::{CompileSettings, CompiledEnsemble, Workspace};
use sampo_trees::regressor::CompiledRegressor;
use stats_alloc::{INSTRUMENTED_SYSTEM, Region, StatsAlloc};

#[path = "compiled/paper_files.rs"]
mod paper_files;

#[global_allocator]
static GLOBAL: &StatsAlloc<System> = &INSTRUMENTED_SYSTEM;

const BATCHES: [usize; 9] = [1, 3, 7, 10, 13, 50, 64, 256, 300];

fn prediction_does_not_allocate_after_warm_up() {
    for features in [2, 12] {
        let model = paper_files::paper_model(features);
        let (rows, _) = paper_files::paper_rows(features);
        let compiled = CompiledEnsemble::compile(&model, &CompileSettings::default()).unwrap();
        let regressor = CompiledRegressor::new(model, &CompileSettings::default()).unwrap();
        let mut ws = Workspace::new();
        let mut scratch = Scratch::new();
        let mut out = vec![0.0; 300];
        let mut run = |ws: &mut Workspace, out: &mut [f64]| {
            for batch in BATCHES {
                let input = &rows[..batch * features];
                let out = &mut out[..batch];
                compiled.predict_batch(input, out, ws).unwrap();
                compiled.predict_batch_walk(input, out, ws).unwrap();
                regressor.predict_batch_with_scratch(input, out, &mut scratch);
            }
        };
        // Warm-up: the workspace and the scratch grow (which also shows the counter is live).
        let warm_up = Region::new(GLOBAL);
        run(&mut ws, &mut out);
        assert!(warm_up.change().allocations > 0);

        let region = Region::new(GLOBAL);
        for _ in 0..3 {
            run(&mut ws, &mut out);
        }
        let change = region.change();
        assert_eq!(
            (change.allocations, change.reallocations),
            (0, 0),
            "{features} features: {change:?}"
        );
        assert!(out.iter().all(|y| y.is_finite()));
    }
}

fn main() {
    prediction_does_not_allocate_after_warm_up();
    println!("compiled_alloc: 1 passed, 0 failed");
}
