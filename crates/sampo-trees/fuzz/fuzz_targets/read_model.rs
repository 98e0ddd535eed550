//! Fuzz the LightGBM model reader: any bytes must give a model or a typed error, never a panic,
//! a hang or a huge allocation. A model that reads must predict, and writing it must be stable.
#![no_main]

use libfuzzer_sys::fuzz_target;
use sampo_trees::lightgbm::{read_model, write_model};

fuzz_target!(|data: &[u8]| {
    let Ok(model) = read_model(data) else {
        return;
    };
    let n = model.num_features();
    for value in [0.0, -0.5, 1.0, 3.0, 1e300, f64::NAN, -1e-36] {
        let row = vec![value; n];
        let prediction = model.predict(&row).expect("row has num_features values");
        assert!(
            prediction.is_finite(),
            "a valid model predicted {prediction}"
        );
    }
    if let Ok(text) = write_model(&model) {
        let again = read_model(text.as_bytes()).expect("a written model reads back");
        let text_again = write_model(&again).expect("a model that was written writes again");
        assert_eq!(
            text, text_again,
            "write -> read -> write is not byte-stable"
        );
    }
});
