//! Fuzz target `compile_predict`: see `harness::compile_predict` (a model that reads compiles
//! or gives a typed error; a compiled model predicts bit for bit what the reference evaluator
//! predicts, for every batch size and on rows made of the model's thresholds and edge values).
#![no_main]

#[path = "../harness.rs"]
#[allow(dead_code)] // each target uses one of the harness's checks
mod harness;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    harness::compile_predict(data);
});
