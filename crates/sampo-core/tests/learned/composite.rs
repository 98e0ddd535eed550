//! Base + residual composition: the residual fit improves on the base alone; batched predictions
//! equal per-row predictions bit for bit.

use std::convert::Infallible;

use sampo_core::learned::{
    FeatureMatrix, FeatureSpec, LearnedError, LinearModel, LinearParams, Recording, Regressor,
    Residual, Signal, Target, build_training_set, fit_base_and_residual, residuals,
};

use super::common::{Bins, fit_bins, mse, predict_all, rng, staircase};

/// `y(t+1) = 0.9 y(t) + 0.3 u(t) - 0.1 sign(y(t))`: Coulomb-like friction a linear model misses.
fn friction_data(stream: u64, len: usize) -> (FeatureMatrix, Vec<f64>) {
    let mut r = rng(stream);
    let u = staircase(&mut r, len, 4, 1.0);
    let mut y = vec![0.0; len];
    for t in 0..len - 1 {
        y[t + 1] = 0.9 * y[t] + 0.3 * u[t] - 0.1 * y[t].signum();
    }
    let spec = FeatureSpec {
        output: Signal::lags("y", 1),
        inputs: vec![Signal::lags("u", 1)],
        exogenous: vec![],
        target: Target::Increment,
    };
    let set = build_training_set(
        &spec,
        &[Recording {
            outputs: &y,
            inputs: &u,
            exogenous: &[],
        }],
    )
    .unwrap();
    (set.features, set.targets)
}

#[test]
fn residual_fit_improves_on_the_base() {
    let (x, y) = friction_data(10, 3000);
    let (x_test, y_test) = friction_data(11, 1000);
    let learner = |x: &FeatureMatrix, r: &[f64]| Ok::<_, Infallible>(fit_bins(x, r, 40));
    let model = fit_base_and_residual(&LinearParams::default(), &learner, &x, &y).unwrap();
    let base_mse = mse(&predict_all(&model.base, &x_test), &y_test);
    let composite_mse = mse(&predict_all(&model, &x_test), &y_test);
    assert!(
        composite_mse < 0.5 * base_mse,
        "held-out mse: composite {composite_mse}, base {base_mse}"
    );

    // Fitting the base by hand and the residual afterwards gives the same model.
    let base = LinearParams::default().fit(&x, &y).unwrap();
    let again = Residual::fit_on_residuals(base, &x, &y, &learner).unwrap();
    assert_eq!(again.base, model.base);
    assert_eq!(again.residual.values, model.residual.values);
}

#[test]
fn residuals_are_targets_minus_predictions() {
    let x = FeatureMatrix::new(vec![1.0, 2.0, 3.0], 1).unwrap();
    let model = LinearModel::new(vec![2.0], 1.0, vec![], vec![]).unwrap();
    assert_eq!(
        residuals(&model, &x, &[3.0, 6.0, 7.0]).unwrap(),
        [0.0, 1.0, 0.0]
    );
    assert_eq!(
        residuals(&model, &x, &[3.0]).unwrap_err(),
        LearnedError::DimensionMismatch {
            field: "targets",
            expected: 3,
            found: 1
        }
    );
}

#[test]
fn batched_predictions_equal_row_predictions_bit_for_bit() {
    let (x, y) = friction_data(12, 400);
    let learner = |x: &FeatureMatrix, r: &[f64]| Ok::<_, Infallible>(fit_bins(x, r, 16));
    let model = fit_base_and_residual(&LinearParams::default(), &learner, &x, &y).unwrap();
    // A nested composite exercises predict_batch_add of a composite.
    let nested = Residual::new(model.clone(), fit_bins(&x, &y, 8)).unwrap();
    // 150 rows cross the 64-row chunks of predict_batch_add.
    let rows = &x.as_slice()[..150 * 2];
    for regressor in [&model as &dyn Regressor, &nested as &dyn Regressor] {
        let mut batch = vec![0.0; 150];
        regressor.predict_batch(rows, &mut batch);
        let mut added = vec![1.0; 150];
        regressor.predict_batch_add(rows, &mut added);
        for (i, row) in rows.chunks_exact(2).enumerate() {
            let single = regressor.predict_row(row);
            assert_eq!(batch[i].to_bits(), single.to_bits(), "row {i}");
            assert_eq!(added[i].to_bits(), (1.0 + single).to_bits(), "row {i}");
        }
    }
}

#[test]
fn parts_must_take_the_same_features() {
    let base = LinearModel::new(vec![1.0, 2.0], 0.0, vec![], vec![]).unwrap();
    let residual = Bins {
        num_features: 3,
        feature: 0,
        lo: 0.0,
        width: 1.0,
        values: vec![0.0],
    };
    assert_eq!(
        Residual::new(base, residual).unwrap_err(),
        LearnedError::FeatureCountMismatch {
            regressor: 3,
            spec: 2
        }
    );
}
