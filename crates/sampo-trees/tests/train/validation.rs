//! Typed errors for bad parameters and bad data.

use sampo_trees::train::{Dataset, GbdtParams, TrainError};

fn field_of(result: Result<(), TrainError>) -> &'static str {
    match result {
        Err(TrainError::InvalidSetting(e)) => {
            // The message names the field and the rule.
            assert!(e.to_string().starts_with(e.path[0]), "{e}");
            e.path[0]
        }
        other => panic!("expected InvalidSetting, got {other:?}"),
    }
}

#[test]
fn defaults_and_paper_preset_are_valid() {
    GbdtParams::default().validate().expect("defaults");
    let paper = GbdtParams::paper();
    paper.validate().expect("paper");
    assert_eq!(
        (
            paper.n_estimators,
            paper.max_depth,
            paper.learning_rate,
            paper.num_leaves
        ),
        (64, Some(24), 0.05, 256)
    );
    let d = GbdtParams::default();
    assert_eq!(
        (d.max_bin, d.num_leaves, d.max_depth, d.n_estimators),
        (255, 31, None, 100)
    );
    assert_eq!(
        (
            d.learning_rate,
            d.min_data_in_leaf,
            d.min_sum_hessian_in_leaf
        ),
        (0.1, 20, 1e-3)
    );
    assert_eq!(
        (d.lambda_l2, d.min_gain_to_split, d.min_data_in_bin),
        (0.0, 0.0, 3)
    );
    assert_eq!(
        (d.bagging_fraction, d.bagging_freq, d.feature_fraction),
        (1.0, 0, 1.0)
    );
    assert_eq!(
        (d.bin_construct_sample_cnt, d.early_stopping_rounds),
        (200_000, None)
    );
}

#[test]
fn every_invalid_field_is_named() {
    let d = GbdtParams::default;
    let cases: Vec<(GbdtParams, &str)> = vec![
        (GbdtParams { max_bin: 1, ..d() }, "max_bin"),
        (
            GbdtParams {
                max_bin: 70_000,
                ..d()
            },
            "max_bin",
        ),
        (
            GbdtParams {
                min_data_in_bin: 0,
                ..d()
            },
            "min_data_in_bin",
        ),
        (
            GbdtParams {
                bin_construct_sample_cnt: 0,
                ..d()
            },
            "bin_construct_sample_cnt",
        ),
        (
            GbdtParams {
                num_leaves: 1,
                ..d()
            },
            "num_leaves",
        ),
        (
            GbdtParams {
                max_depth: Some(0),
                ..d()
            },
            "max_depth",
        ),
        (
            GbdtParams {
                learning_rate: 0.0,
                ..d()
            },
            "learning_rate",
        ),
        (
            GbdtParams {
                learning_rate: f64::NAN,
                ..d()
            },
            "learning_rate",
        ),
        (
            GbdtParams {
                learning_rate: f64::INFINITY,
                ..d()
            },
            "learning_rate",
        ),
        (
            GbdtParams {
                n_estimators: 0,
                ..d()
            },
            "n_estimators",
        ),
        (
            GbdtParams {
                min_sum_hessian_in_leaf: -1.0,
                ..d()
            },
            "min_sum_hessian_in_leaf",
        ),
        (
            GbdtParams {
                lambda_l2: -0.5,
                ..d()
            },
            "lambda_l2",
        ),
        (
            GbdtParams {
                lambda_l2: f64::NAN,
                ..d()
            },
            "lambda_l2",
        ),
        (
            GbdtParams {
                min_gain_to_split: -1e-9,
                ..d()
            },
            "min_gain_to_split",
        ),
        (
            GbdtParams {
                bagging_fraction: 0.0,
                ..d()
            },
            "bagging_fraction",
        ),
        (
            GbdtParams {
                bagging_fraction: 1.5,
                ..d()
            },
            "bagging_fraction",
        ),
        (
            GbdtParams {
                feature_fraction: 0.0,
                ..d()
            },
            "feature_fraction",
        ),
        (
            GbdtParams {
                feature_fraction: f64::NAN,
                ..d()
            },
            "feature_fraction",
        ),
        (
            GbdtParams {
                early_stopping_rounds: Some(0),
                ..d()
            },
            "early_stopping_rounds",
        ),
    ];
    let data = Dataset::from_rows(&[[0.0], [1.0]], vec![0.0, 1.0]).expect("data");
    for (params, expected) in cases {
        assert_eq!(field_of(params.validate()), expected);
        // fit validates first
        assert!(matches!(
            params.fit(&data),
            Err(TrainError::InvalidSetting(e)) if e.field() == expected
        ));
    }
}

#[test]
fn bad_datasets_are_typed_errors() {
    let empty: [[f64; 2]; 0] = [];
    assert_eq!(Dataset::from_rows(&empty, vec![]), Err(TrainError::NoRows));
    assert_eq!(
        Dataset::from_rows(&[vec![1.0, 2.0], vec![3.0]], vec![0.0, 1.0]),
        Err(TrainError::RaggedRow {
            row: 1,
            expected: 2,
            found: 1
        })
    );
    assert_eq!(
        Dataset::from_rows(&[Vec::<f64>::new()], vec![0.0]),
        Err(TrainError::NoFeatures)
    );
    assert_eq!(
        Dataset::from_rows(&[[1.0], [2.0]], vec![0.0]),
        Err(TrainError::TargetCount {
            rows: 2,
            targets: 1
        })
    );
    assert!(matches!(
        Dataset::from_rows(&[[1.0], [2.0]], vec![0.0, f64::NAN]),
        Err(TrainError::TargetOutOfRange { row: 1, .. })
    ));
    assert!(matches!(
        Dataset::from_rows(&[[1.0], [2.0]], vec![f64::INFINITY, 0.0]),
        Err(TrainError::TargetOutOfRange { row: 0, .. })
    ));
    assert!(matches!(
        Dataset::from_rows(&[[1.0], [2.0]], vec![0.0, -2e30]),
        Err(TrainError::TargetOutOfRange { row: 1, .. })
    ));
    assert!(matches!(
        Dataset::from_rows(&[[1.0], [1.5e300]], vec![0.0, 1.0]),
        Err(TrainError::FeatureOutOfRange {
            row: 1,
            feature: 0,
            ..
        })
    ));
    assert!(Dataset::from_rows(&[[1e300], [-1e300]], vec![1e30, -1e30]).is_ok());
    assert!(matches!(
        Dataset::from_rows(&[[1.0, 0.0], [2.0, f64::NEG_INFINITY]], vec![0.0, 1.0]),
        Err(TrainError::FeatureOutOfRange {
            row: 1,
            feature: 1,
            ..
        })
    ));
    assert_eq!(
        Dataset::from_row_major(vec![1.0, 2.0, 3.0], 2, vec![0.0]),
        Err(TrainError::FeatureBufferLength {
            len: 3,
            num_features: 2
        })
    );
    assert_eq!(
        Dataset::from_row_major(vec![], 0, vec![]),
        Err(TrainError::NoFeatures)
    );
    assert_eq!(
        Dataset::from_columns(&[vec![1.0, 2.0], vec![3.0]], vec![0.0, 1.0]),
        Err(TrainError::RaggedColumn {
            feature: 1,
            expected: 2,
            found: 1
        })
    );
    let ok = Dataset::from_rows(&[[1.0, 2.0]], vec![0.0]).expect("ok");
    assert_eq!(
        ok.clone().with_feature_names(["a"]),
        Err(TrainError::FeatureNameCount {
            expected: 2,
            found: 1
        })
    );
    assert!(matches!(
        ok.with_feature_names(["a", "b c"]),
        Err(TrainError::InvalidFeatureName { index: 1, .. })
    ));
}

#[test]
fn layouts_agree_and_nan_features_are_allowed() {
    let rows = [[1.0, f64::NAN], [2.0, 5.0], [3.0, 6.0]];
    let targets = vec![0.5, 1.5, 2.5];
    let by_rows = Dataset::from_rows(&rows, targets.clone()).expect("rows");
    let by_columns = Dataset::from_columns(
        &[vec![1.0, 2.0, 3.0], vec![f64::NAN, 5.0, 6.0]],
        targets.clone(),
    )
    .expect("columns");
    let flat = Dataset::from_row_major(rows.iter().flatten().copied().collect(), 2, targets)
        .expect("flat");
    for d in [&by_columns, &flat] {
        assert_eq!(d.num_rows(), 3);
        for i in 0..3 {
            assert_eq!(
                d.row(i).iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
                by_rows
                    .row(i)
                    .iter()
                    .map(|x| x.to_bits())
                    .collect::<Vec<_>>()
            );
        }
    }
    assert_eq!(by_rows.feature_names(), ["Column_0", "Column_1"]);
}

#[test]
fn early_stopping_needs_a_matching_validation_set() {
    let data = Dataset::from_rows(&[[0.0], [1.0]], vec![0.0, 1.0]).expect("data");
    let params = GbdtParams {
        early_stopping_rounds: Some(5),
        ..GbdtParams::default()
    };
    assert_eq!(
        params.fit(&data),
        Err(TrainError::EarlyStoppingWithoutValidation)
    );
    let wide = Dataset::from_rows(&[[0.0, 1.0]], vec![0.0]).expect("wide");
    assert!(matches!(
        params.fit_with(&data, Some(&wide), &mut ()),
        Err(TrainError::ValidationFeatureCount {
            expected: 1,
            found: 2
        })
    ));
}
