//! Fuzz target `read_model`: see `harness::read_model` (the LightGBM model reader: any bytes
//! give a model or a typed error; a model that reads predicts finite values and writes back
//! byte-stably).
#![no_main]

#[path = "../harness.rs"]
#[allow(dead_code)] // each target uses one of the harness's checks
mod harness;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    harness::read_model(data);
});
