//! Feature names, layout and the training matrix, against hand-computed rows.

use sampo_core::Forecast;
use sampo_core::learned::{
    FeatureSpec, LinearModel, NarxDynamics, Recording, Signal, Target, build_training_set,
};

/// y at offsets 0, -2; inputs u0 at 0, -1 and u1 at -1; exogenous e0 at -1, 0, +2.
fn spec(target: Target) -> FeatureSpec {
    FeatureSpec {
        output: Signal::new("y", [0, -2]),
        inputs: vec![Signal::new("u0", [0, -1]), Signal::new("u1", [-1])],
        exogenous: vec![Signal::new("e0", [-1, 0, 2])],
        target,
    }
}

/// y(t) = 10 + t^2, u0(t) = 20 + t, u1(t) = 30 + t, e0(t) = 40 + t.
fn sequences(len: usize) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let y = (0..len).map(|t| 10.0 + (t * t) as f64).collect();
    let u = (0..len)
        .flat_map(|t| [20.0 + t as f64, 30.0 + t as f64])
        .collect();
    let e = (0..len).map(|t| 40.0 + t as f64).collect();
    (y, u, e)
}

#[test]
fn names_and_window() {
    let spec = spec(Target::Increment);
    assert_eq!(
        spec.feature_names().unwrap(),
        [
            "y(k)", "y(k-2)", "u0(k)", "u0(k-1)", "u1(k-1)", "e0(k-1)", "e0(k)", "e0(k+2)"
        ]
    );
    assert_eq!(spec.num_features(), 8);
    assert_eq!(spec.history_len(), 2);
    assert_eq!(spec.lookahead_len(), 2);
    assert_eq!(
        Signal::lags("u", 3).offsets,
        vec![0, -1, -2],
        "lags are the most recent values"
    );
    let default = FeatureSpec::default();
    assert_eq!(default.feature_names().unwrap(), ["y(k)", "y(k-1)", "u(k)"]);
    assert_eq!(default.target, Target::Increment);
    // Without forecasts the window still needs the target y(t+1).
    assert_eq!(default.lookahead_len(), 1);
}

#[test]
fn training_rows_match_hand_computed_values() {
    let (y, u, e) = sequences(7);
    let (y2, u2, e2) = sequences(5);
    let recordings = [
        Recording {
            outputs: &y,
            inputs: &u,
            exogenous: &e,
        },
        Recording {
            outputs: &y2,
            inputs: &u2,
            exogenous: &e2,
        },
    ];
    let set = build_training_set(&spec(Target::Increment), &recordings).unwrap();
    assert_eq!(set.features.num_rows(), 4);
    assert_eq!(set.features.names()[7], "e0(k+2)");
    #[rustfmt::skip]
    let expected = [
        14.0, 10.0, 22.0, 21.0, 31.0, 41.0, 42.0, 44.0, // t = 2
        19.0, 11.0, 23.0, 22.0, 32.0, 42.0, 43.0, 45.0, // t = 3
        26.0, 14.0, 24.0, 23.0, 33.0, 43.0, 44.0, 46.0, // t = 4
        14.0, 10.0, 22.0, 21.0, 31.0, 41.0, 42.0, 44.0, // second recording, t = 2
    ];
    assert_eq!(set.features.as_slice(), expected);
    assert_eq!(set.targets, [5.0, 7.0, 9.0, 5.0]);
    assert_eq!(set.origins, [(0, 2), (0, 3), (0, 4), (1, 2)]);

    let absolute = build_training_set(&spec(Target::Absolute), &recordings).unwrap();
    assert_eq!(absolute.features, set.features);
    assert_eq!(absolute.targets, [19.0, 26.0, 35.0, 19.0]);
}

#[test]
fn short_recordings_give_no_rows() {
    // history 2 + lookahead 2 + 1: a recording of 4 samples has no complete window.
    let (y, u, e) = sequences(4);
    let rec = Recording {
        outputs: &y,
        inputs: &u,
        exogenous: &e,
    };
    let err = build_training_set(&spec(Target::Increment), &[rec]).unwrap_err();
    assert_eq!(
        err,
        sampo_core::learned::LearnedError::NoTrainingRows { needed: 5 }
    );
}

/// The dynamics assemble exactly the training row of the same instant, at every horizon step:
/// the state comes from the recording at `t + k`, the forecast starts at `t`.
#[test]
fn dynamics_features_equal_training_rows() {
    let (y, u, e) = sequences(12);
    let rec = Recording {
        outputs: &y,
        inputs: &u,
        exogenous: &e,
    };
    let spec = spec(Target::Increment);
    let set = build_training_set(&spec, &[rec]).unwrap();
    let model = LinearModel::new(vec![0.0; 8], 0.0, vec![], vec![]).unwrap();
    let narx = NarxDynamics::new(spec, model).unwrap();
    let t = 2;
    let forecast_rows = 12 - t;
    let forecast = Forecast::from_rows(forecast_rows, 1, e[t..].to_vec()).unwrap();
    let mut row = vec![0.0; 8];
    for (i, &(_, time)) in set.origins.iter().enumerate() {
        let k = time - t;
        let state = narx.state_from_recording(&rec, time).unwrap();
        narx.write_features(&state, &u[time * 2..time * 2 + 2], k, &forecast, &mut row);
        assert_eq!(row, set.features.row(i), "time {time}, horizon step {k}");
    }
}
