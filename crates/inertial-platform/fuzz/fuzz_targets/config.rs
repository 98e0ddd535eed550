//! Fuzz target `config`: see `harness::config`.
#![no_main]

#[path = "../harness.rs"]
#[allow(dead_code)] // each target uses one of the harness's checks
mod harness;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    harness::config(data);
});
