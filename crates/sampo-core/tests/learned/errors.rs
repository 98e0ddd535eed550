//! Every typed error of the learned module, each naming the field or signal at fault.

use sampo_core::Forecast;
use sampo_core::learned::{
    FeatureMatrix, FeatureSpec, LearnedError as E, LinearModel, LinearParams, MAX_OFFSET,
    NarxDynamics, NonlinearFeature, Recording, Signal, Target, build_training_set,
};

fn base() -> FeatureSpec {
    FeatureSpec {
        output: Signal::lags("y", 2),
        inputs: vec![Signal::lags("u", 1)],
        exogenous: vec![Signal::new("e0", [0, 1])],
        target: Target::Increment,
    }
}

#[test]
fn spec_errors() {
    let with = |f: &dyn Fn(&mut FeatureSpec)| {
        let mut s = base();
        f(&mut s);
        s.validate().unwrap_err()
    };
    assert_eq!(
        with(&|s| {
            s.output.offsets.clear();
            s.inputs[0].offsets.clear();
            s.exogenous.clear();
        }),
        E::EmptySpec
    );
    assert_eq!(with(&|s| s.inputs.clear()), E::NoInputs);
    for bad in ["", "y[1]", "u k", "e(0)"] {
        assert_eq!(
            with(&|s| s.inputs[0].name = bad.to_string()),
            E::InvalidSignalName {
                name: bad.to_string()
            }
        );
    }
    assert_eq!(
        with(&|s| s.exogenous[0].name = "y".into()),
        E::DuplicateSignalName { name: "y".into() }
    );
    assert_eq!(
        with(&|s| s.output.offsets = vec![0, -1, 0]),
        E::DuplicateOffset {
            signal: "y".into(),
            offset: 0
        }
    );
    assert_eq!(
        with(&|s| s.output.offsets = vec![1]),
        E::FutureOffset {
            signal: "y".into(),
            offset: 1
        }
    );
    assert_eq!(
        with(&|s| s.inputs[0].offsets = vec![0, 2]),
        E::FutureOffset {
            signal: "u".into(),
            offset: 2
        }
    );
    assert_eq!(
        with(&|s| s.exogenous[0].offsets = vec![-MAX_OFFSET - 1]),
        E::OffsetTooLarge {
            signal: "e0".into(),
            offset: -MAX_OFFSET - 1,
            max: MAX_OFFSET
        }
    );
    // Names are checked through feature_names and the consumers too.
    let mut s = base();
    s.inputs[0].name.clear();
    assert!(s.feature_names().is_err());
    let model = LinearModel::new(vec![0.0; 5], 0.0, vec![], vec![]).unwrap();
    assert!(NarxDynamics::new(s, model).is_err());
}

#[test]
fn recording_errors() {
    let spec = base();
    let y = [0.0; 6];
    let u = [0.0; 6];
    let e = [0.0; 6];
    let rec = |outputs: &'static [f64], inputs: &'static [f64], exogenous: &'static [f64]| {
        build_training_set(
            &spec,
            &[Recording {
                outputs,
                inputs,
                exogenous,
            }],
        )
        .unwrap_err()
    };
    assert_eq!(
        rec(&[0.0; 6], &[0.0; 5], &[0.0; 6]),
        E::DimensionMismatch {
            field: "inputs",
            expected: 6,
            found: 5
        }
    );
    assert_eq!(
        rec(&[0.0; 6], &[0.0; 6], &[]),
        E::DimensionMismatch {
            field: "exogenous",
            expected: 6,
            found: 0
        }
    );
    assert_eq!(
        rec(&[0.0, 0.0, f64::NAN, 0.0], &[0.0; 4], &[0.0; 4]),
        E::NonFinite {
            field: "outputs",
            index: 2
        }
    );
    let narx = NarxDynamics::new(
        spec.clone(),
        LinearModel::new(vec![0.0; 5], 0.0, vec![], vec![]).unwrap(),
    )
    .unwrap();
    let ok = Recording {
        outputs: &y,
        inputs: &u,
        exogenous: &e,
    };
    assert_eq!(
        narx.state_from_recording(&ok, 0).unwrap_err(),
        E::TimeOutOfRange {
            t: 0,
            min: 1,
            max: 5
        }
    );
    assert_eq!(
        narx.state_from_recording(&ok, 6).unwrap_err(),
        E::TimeOutOfRange {
            t: 6,
            min: 1,
            max: 5
        }
    );
    let mut state = narx.constant_state(0.0, &[0.0], &[0.0]).unwrap();
    assert_eq!(
        narx.observe(&mut state, &[0.0], &[0.0], f64::INFINITY)
            .unwrap_err(),
        E::NonFinite {
            field: "output",
            index: 0
        }
    );
    assert_eq!(
        narx.observe(&mut state, &[0.0, 1.0], &[0.0], 0.0)
            .unwrap_err(),
        E::DimensionMismatch {
            field: "inputs",
            expected: 1,
            found: 2
        }
    );
    assert_eq!(
        narx.constant_state(0.0, &[0.0], &[]).unwrap_err(),
        E::DimensionMismatch {
            field: "exogenous",
            expected: 1,
            found: 0
        }
    );
}

#[test]
fn forecast_errors() {
    let narx = NarxDynamics::new(
        base(),
        LinearModel::new(vec![0.0; 5], 0.0, vec![], vec![]).unwrap(),
    )
    .unwrap();
    // Horizon 6 with e0 up to k+1 reads 7 rows.
    assert_eq!(narx.forecast_rows_needed(6), 7);
    assert!(narx.check_forecast(&Forecast::zeros(7, 1), 6).is_ok());
    assert_eq!(
        narx.check_forecast(&Forecast::zeros(6, 1), 6).unwrap_err(),
        E::DimensionMismatch {
            field: "forecast rows",
            expected: 7,
            found: 6
        }
    );
    assert_eq!(
        narx.check_forecast(&Forecast::none(), 6).unwrap_err(),
        E::DimensionMismatch {
            field: "forecast columns",
            expected: 1,
            found: 0
        }
    );
}

#[test]
fn fit_and_model_errors() {
    let x = FeatureMatrix::new(vec![1.0, 2.0, 3.0, 4.0], 2).unwrap();
    let fit = |p: LinearParams, y: &[f64]| p.fit(&x, y).unwrap_err();
    for ridge in [-1.0, f64::NAN, f64::INFINITY] {
        let err = fit(
            LinearParams {
                ridge,
                ..LinearParams::default()
            },
            &[1.0, 2.0],
        );
        assert!(matches!(err, E::InvalidRidge { .. }), "{err:?}");
    }
    assert_eq!(
        fit(
            LinearParams {
                nonlinear: vec![
                    NonlinearFeature::Cube { feature: 1 },
                    NonlinearFeature::Product { a: 0, b: 2 }
                ],
                ..LinearParams::default()
            },
            &[1.0, 2.0]
        ),
        E::FeatureIndexOutOfRange {
            index: 1,
            feature: 2,
            num_features: 2
        }
    );
    for scale in [0.0, f64::NAN] {
        let err = fit(
            LinearParams {
                nonlinear: NonlinearFeature::tanh_scales(0, &[1.0, scale]),
                ..LinearParams::default()
            },
            &[1.0, 2.0],
        );
        assert!(matches!(err, E::InvalidScale { index: 1, .. }), "{err:?}");
    }
    assert_eq!(
        fit(LinearParams::default(), &[1.0]),
        E::DimensionMismatch {
            field: "targets",
            expected: 2,
            found: 1
        }
    );
    assert_eq!(
        fit(LinearParams::default(), &[1.0, f64::NAN]),
        E::NonFinite {
            field: "targets",
            index: 1
        }
    );
    let nan_x = FeatureMatrix::new(vec![1.0, f64::NAN], 2).unwrap();
    assert_eq!(
        LinearParams::default().fit(&nan_x, &[1.0]).unwrap_err(),
        E::NonFinite {
            field: "features",
            index: 1
        }
    );
    let empty = FeatureMatrix::new(vec![], 2).unwrap();
    assert!(matches!(
        LinearParams::default().fit(&empty, &[]).unwrap_err(),
        E::DimensionMismatch {
            field: "feature rows",
            ..
        }
    ));
    // Tiny features and huge targets: the coefficients overflow.
    let tiny = FeatureMatrix::new(vec![1e-300, 0.0, 0.0, 1e-300], 2).unwrap();
    let no_intercept = LinearParams {
        intercept: false,
        ..LinearParams::default()
    };
    assert_eq!(
        no_intercept.fit(&tiny, &[1e308, -1e308]).unwrap_err(),
        E::NonFiniteFit
    );
    // A cube that overflows.
    let big = FeatureMatrix::new(vec![1.0, 1e200], 2).unwrap();
    let cube = LinearParams {
        nonlinear: vec![
            NonlinearFeature::Cube { feature: 0 },
            NonlinearFeature::Cube { feature: 1 },
        ],
        ..LinearParams::default()
    };
    assert_eq!(
        cube.fit(&big, &[1.0]).unwrap_err(),
        E::NonFinite {
            field: "nonlinear features",
            index: 1
        }
    );

    assert_eq!(
        FeatureMatrix::new(vec![1.0; 3], 2).unwrap_err(),
        E::DimensionMismatch {
            field: "feature values",
            expected: 4,
            found: 3
        }
    );
    assert_eq!(FeatureMatrix::new(vec![], 0).unwrap_err(), E::ZeroFeatures);
    assert_eq!(
        LinearModel::new(
            vec![1.0],
            0.0,
            vec![NonlinearFeature::Cube { feature: 0 }],
            vec![]
        )
        .unwrap_err(),
        E::DimensionMismatch {
            field: "nonlinear_coefficients",
            expected: 1,
            found: 0
        }
    );
    assert_eq!(
        LinearModel::new(vec![1.0, f64::NAN], 0.0, vec![], vec![]).unwrap_err(),
        E::NonFinite {
            field: "coefficients",
            index: 1
        }
    );
    assert_eq!(
        LinearModel::new(vec![1.0], f64::NAN, vec![], vec![]).unwrap_err(),
        E::NonFinite {
            field: "intercept",
            index: 0
        }
    );
    assert_eq!(
        NarxDynamics::new(
            base(),
            LinearModel::new(vec![0.0; 4], 0.0, vec![], vec![]).unwrap()
        )
        .unwrap_err(),
        E::FeatureCountMismatch {
            regressor: 4,
            spec: 5
        }
    );
}

#[test]
fn errors_display_the_field() {
    let msg = E::DuplicateOffset {
        signal: "y".into(),
        offset: -1,
    }
    .to_string();
    assert!(msg.contains("\"y\"") && msg.contains("-1"), "{msg}");
    let msg = E::NonFinite {
        field: "targets",
        index: 3,
    }
    .to_string();
    assert_eq!(msg, "targets[3] must be finite");
}

#[test]
fn learned_errors_convert_into_the_crate_error() {
    use sampo_core::LearnedError;
    fn build() -> sampo_core::Result<()> {
        Err(LearnedError::EmptySpec)?;
        Ok(())
    }
    let err = build().unwrap_err();
    assert_eq!(err, sampo_core::Error::Learned(LearnedError::EmptySpec));
    // Transparent: the message is the learned error's own.
    assert_eq!(err.to_string(), LearnedError::EmptySpec.to_string());
}
