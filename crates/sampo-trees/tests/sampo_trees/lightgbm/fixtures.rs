//! Predictions bit-identical to LightGBM 4.7's on the committed fixtures.

use sampo_trees::lightgbm::{G17, read_model, read_model_file};
use sampo_trees::{Error, OutputTransform};

use super::common::{FIXTURES, data_file, read_features, read_predictions};

#[test]
fn predictions_are_bit_identical_to_lightgbm() {
    for name in FIXTURES {
        let model = read_model_file(data_file(&format!("{name}.txt"))).unwrap();
        let (header, rows) = read_features(&format!("{name}.input.csv"));
        let expected = read_predictions(&format!("{name}.pred.csv"));
        assert_eq!(header, model.feature_names, "{name}");
        assert_eq!(rows.len(), expected.len(), "{name}");
        for (i, (row, &(raw, pred))) in rows.iter().zip(&expected).enumerate() {
            // LightGBM's raw score is the plain sum even with average_output (it averages only
            // on the way to the transformed prediction).
            let our_raw = if model.average_output {
                model
                    .trees
                    .iter()
                    .fold(0.0, |sum, t| sum + t.predict_row(row))
            } else {
                model.predict_raw_row(row)
            };
            let our_pred = model.predict(row).unwrap();
            assert_eq!(
                our_raw.to_bits(),
                raw.to_bits(),
                "{name} row {i}: raw {our_raw} vs {raw}"
            );
            assert_eq!(
                our_pred.to_bits(),
                pred.to_bits(),
                "{name} row {i}: {our_pred} vs {pred}"
            );
        }
    }
}

#[test]
fn fixtures_cover_the_promised_features() {
    let model = |name: &str| read_model_file(data_file(&format!("{name}.txt"))).unwrap();
    let decision_types = |name: &str| -> Vec<u8> {
        model(name)
            .trees
            .iter()
            .flat_map(|t| t.decision_type.clone())
            .collect()
    };
    assert!(decision_types("categorical").iter().any(|d| d & 1 == 1));
    assert!(decision_types("regression_nan").iter().any(|d| d >> 2 == 2));
    assert!(decision_types("zero_missing").iter().any(|d| d >> 2 == 1));
    assert!(decision_types("regression_nan").iter().any(|d| d & 2 == 2));
    assert_eq!(
        model("binary").transform,
        OutputTransform::Sigmoid { sigma: 1.0 }
    );
    assert_eq!(
        model("regression_sqrt").transform,
        OutputTransform::SignedSquare
    );
    assert_eq!(model("poisson").transform, OutputTransform::Exp);
    assert!(model("rf_average").average_output);
    for (name, features) in [("large_2f", 2), ("large_12f", 12)] {
        let paper = model(name);
        assert_eq!(paper.trees.len(), 64);
        assert_eq!(paper.num_features(), features);
        assert!(paper.trees.iter().all(|t| t.num_leaves() == 256), "{name}");
    }
    // NaN inputs are part of every fixture's input.
    let (_, rows) = read_features("regression_nan.input.csv");
    assert!(rows.iter().filter(|r| r.iter().any(|x| x.is_nan())).count() > 100);
}

#[test]
fn version_3_files_read_the_same() {
    let text = std::fs::read_to_string(data_file("categorical.txt")).unwrap();
    let v3 = text.replacen("version=v4", "version=v3", 1);
    assert_eq!(
        read_model(v3.as_bytes()).unwrap(),
        read_model(text.as_bytes()).unwrap()
    );
    let v9 = text.replacen("version=v4", "version=v9", 1);
    assert!(matches!(
        read_model(v9.as_bytes()),
        Err(Error::Unsupported { line: 2, .. })
    ));
}

#[test]
fn linear_trees_and_multiclass_are_unsupported() {
    for (file, what) in [
        ("unsupported_linear_tree.txt", "linear trees"),
        ("unsupported_multiclass.txt", "multiclass"),
    ] {
        match read_model_file(data_file(file)) {
            Err(Error::Unsupported { feature, .. }) => assert!(feature.contains(what), "{feature}"),
            other => panic!("{file}: {other:?}"),
        }
    }
}

#[test]
fn checked_predict_refuses_a_wrong_row_length() {
    let model = read_model_file(data_file("large_2f.txt")).unwrap();
    assert!(matches!(
        model.predict(&[1.0]),
        Err(Error::RowLength {
            expected: 2,
            found: 1
        })
    ));
    assert!(model.predict(&[1.0, 0.0, 3.0]).is_err());
}

/// LightGBM writes thresholds and leaf values with `%.17g`, which identifies each double: if
/// parsing a token and printing it again gives the token back, we hold LightGBM's exact value
/// (and our `%.17g` matches its formatter byte for byte).
#[test]
fn floats_parse_to_the_values_lightgbm_wrote() {
    let mut checked = 0;
    for name in FIXTURES {
        let text = std::fs::read_to_string(data_file(&format!("{name}.txt"))).unwrap();
        for line in text.lines() {
            let Some(values) = line
                .strip_prefix("threshold=")
                .or_else(|| line.strip_prefix("leaf_value="))
            else {
                continue;
            };
            for token in values.split(' ').filter(|t| !t.is_empty()) {
                let value: f64 = token.parse().unwrap();
                assert_eq!(G17(value).to_string(), token, "{name}");
                checked += 1;
            }
        }
    }
    assert!(checked > 50_000, "{checked} values");
}
