//! Fuzz target `model_dir`: see `harness::model_dir`.
#![no_main]

#[path = "../harness.rs"]
#[allow(dead_code)] // each target uses one of the harness's checks
mod harness;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    harness::model_dir(data);
});
