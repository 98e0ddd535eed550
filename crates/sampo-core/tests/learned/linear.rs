//! Least squares: exact recovery of known linear and tanh systems, nonlinear terms, ridge against
//! the normal equations, rank deficiency.

use nalgebra::{DMatrix, DVector};
use rand::Rng;
use sampo_core::learned::{
    FeatureMatrix, FeatureSpec, LinearParams, NonlinearFeature, Recording, Signal, Target,
    build_training_set,
};

use super::common::{mse, predict_all, rng, staircase};

/// Simulates `y(t+1) = f(y(t), y(t-1), u(t), u(t-1), e(t+1))` from `y(0) = 0`, with zero values
/// before `t = 0`.
fn simulate(
    len: usize,
    u: &[f64],
    e: &[f64],
    f: impl Fn(f64, f64, f64, f64, f64) -> f64,
) -> Vec<f64> {
    let mut y = vec![0.0; len];
    for t in 0..len - 1 {
        let (y1, u1) = if t > 0 {
            (y[t - 1], u[t - 1])
        } else {
            (0.0, 0.0)
        };
        y[t + 1] = f(y[t], y1, u[t], u1, e[t + 1]);
    }
    y
}

#[test]
fn recovers_a_linear_system_exactly() {
    let len = 400;
    let mut r = rng(1);
    let u = staircase(&mut r, len, 3, 1.0);
    let e: Vec<f64> = (0..len).map(|t| (0.1 * t as f64).sin()).collect();
    let y = simulate(len, &u, &e, |y0, y1, u0, u1, e1| {
        0.6 * y0 - 0.2 * y1 + 0.5 * u0 + 0.1 * u1 + 0.3 * e1 + 0.05
    });
    let spec = FeatureSpec {
        output: Signal::lags("y", 2),
        inputs: vec![Signal::lags("u", 2)],
        exogenous: vec![Signal::new("e0", [1])],
        target: Target::Absolute,
    };
    let data = build_training_set(
        &spec,
        &[Recording {
            outputs: &y,
            inputs: &u,
            exogenous: &e,
        }],
    )
    .unwrap();
    let model = LinearParams::default()
        .fit(&data.features, &data.targets)
        .unwrap();
    let truth = [0.6, -0.2, 0.5, 0.1, 0.3];
    for (c, t) in model.coefficients().iter().zip(truth) {
        assert!((c - t).abs() < 1e-10, "coefficient {c} vs {t}");
    }
    assert!((model.intercept() - 0.05).abs() < 1e-10);

    // The same system as an increment model: y(k) gets coefficient 0.6 - 1.
    let increment = FeatureSpec {
        target: Target::Increment,
        ..spec
    };
    let data = build_training_set(
        &increment,
        &[Recording {
            outputs: &y,
            inputs: &u,
            exogenous: &e,
        }],
    )
    .unwrap();
    let model = LinearParams::default()
        .fit(&data.features, &data.targets)
        .unwrap();
    assert!((model.coefficients()[0] + 0.4).abs() < 1e-10);
}

#[test]
fn tanh_features_recover_a_saturating_system() {
    let len = 600;
    let mut r = rng(2);
    let u = staircase(&mut r, len, 2, 1.5);
    let system =
        |y0: f64, u0: f64| 0.8 * y0 + 0.4 * u0 - 0.3 * (5.0 * u0).tanh() + 0.2 * (0.5 * y0).tanh();
    let y = simulate(len, &u, &vec![0.0; len], |y0, _, u0, _, _| system(y0, u0));
    let spec = FeatureSpec {
        output: Signal::lags("y", 1),
        inputs: vec![Signal::lags("u", 1)],
        exogenous: vec![],
        target: Target::Absolute,
    };
    let data = build_training_set(
        &spec,
        &[Recording {
            outputs: &y,
            inputs: &u,
            exogenous: &[],
        }],
    )
    .unwrap();
    let mut nonlinear = NonlinearFeature::tanh_scales(0, &[0.5, 2.0]);
    nonlinear.extend(NonlinearFeature::tanh_scales(1, &[1.0, 5.0]));
    let params = LinearParams {
        nonlinear,
        ..LinearParams::default()
    };
    let model = params.fit(&data.features, &data.targets).unwrap();
    let expected = [0.2, 0.0, 0.0, -0.3];
    for ((f, c), t) in model.nonlinear().zip(expected) {
        assert!((c - t).abs() < 1e-8, "{f:?}: {c} vs {t}");
    }
    assert!((model.coefficients()[0] - 0.8).abs() < 1e-8);
    assert!((model.coefficients()[1] - 0.4).abs() < 1e-8);
    let fitted = mse(&predict_all(&model, &data.features), &data.targets);
    assert!(fitted < 1e-18, "nonlinear fit mse {fitted}");

    // Without the tanh terms the same data cannot be fitted exactly.
    let linear = LinearParams::default()
        .fit(&data.features, &data.targets)
        .unwrap();
    let linear_mse = mse(&predict_all(&linear, &data.features), &data.targets);
    assert!(linear_mse > 1e-4, "linear-only mse {linear_mse}");
    assert_eq!(
        params.nonlinear[3].name(data.features.names()),
        "tanh(5*u(k))"
    );
}

#[test]
fn cubes_and_products() {
    let mut r = rng(3);
    let values: Vec<f64> = (0..300).map(|_| r.random_range(-2.0..2.0)).collect();
    let x = FeatureMatrix::new(values, 2).unwrap();
    let y: Vec<f64> = x
        .rows()
        .map(|r| 1.0 + r[0] - 2.0 * r[0].powi(3) + 0.5 * r[0] * r[1] - 0.25 * r[1] * r[1])
        .collect();
    let params = LinearParams {
        nonlinear: vec![
            NonlinearFeature::Cube { feature: 0 },
            NonlinearFeature::Product { a: 0, b: 1 },
            NonlinearFeature::Product { a: 1, b: 1 },
        ],
        ..LinearParams::default()
    };
    let model = params.fit(&x, &y).unwrap();
    let coefficients: Vec<f64> = model.nonlinear().map(|(_, c)| c).collect();
    for (c, t) in coefficients.iter().zip([-2.0, 0.5, -0.25]) {
        assert!((c - t).abs() < 1e-10, "{c} vs {t}");
    }
    assert!((model.coefficients()[0] - 1.0).abs() < 1e-10);
    assert!(model.coefficients()[1].abs() < 1e-10);
    assert!((model.intercept() - 1.0).abs() < 1e-10);
    assert_eq!(params.nonlinear[1].name(x.names()), "f0*f1");
}

#[test]
fn ridge_matches_the_normal_equations() {
    let mut r = rng(4);
    let rows = 80;
    let values: Vec<f64> = (0..rows * 3).map(|_| r.random_range(-1.0..1.0)).collect();
    let x = FeatureMatrix::new(values, 3).unwrap();
    let y: Vec<f64> = x
        .rows()
        .map(|row| 2.0 * row[0] - row[1] + 0.5 + r.random_range(-0.1..0.1))
        .collect();
    let ridge = 3.0;
    let params = LinearParams {
        ridge,
        ..LinearParams::default()
    };
    let model = params.fit(&x, &y).unwrap();

    // (A^T A + ridge * diag(1, 1, 1, 0)) w = A^T y, intercept column last and unpenalised.
    let a = DMatrix::from_fn(rows, 4, |i, j| if j < 3 { x.row(i)[j] } else { 1.0 });
    let mut normal = a.transpose() * &a;
    for j in 0..3 {
        normal[(j, j)] += ridge;
    }
    let rhs = a.transpose() * DVector::from_column_slice(&y);
    let w = normal.cholesky().unwrap().solve(&rhs);
    for j in 0..3 {
        assert!((model.coefficients()[j] - w[j]).abs() < 1e-10);
    }
    assert!((model.intercept() - w[3]).abs() < 1e-10);

    // Shrinkage: the ridge solution has a smaller norm than plain least squares.
    let plain = LinearParams::default().fit(&x, &y).unwrap();
    let norm = |c: &[f64]| c.iter().map(|v| v * v).sum::<f64>();
    assert!(norm(model.coefficients()) < norm(plain.coefficients()));
}

#[test]
fn duplicate_and_constant_columns_give_the_minimum_norm_solution() {
    let mut r = rng(5);
    let mut values = Vec::new();
    for _ in 0..50 {
        let v: f64 = r.random_range(-1.0..1.0);
        values.extend([v, v, 4.0]);
    }
    let x = FeatureMatrix::new(values, 3).unwrap();
    let y: Vec<f64> = x.rows().map(|row| 3.0 * row[0] + 1.0).collect();
    let params = LinearParams {
        intercept: false,
        ..LinearParams::default()
    };
    let model = params.fit(&x, &y).unwrap();
    // Two equal columns share the weight; the constant column carries the offset.
    assert!((model.coefficients()[0] - 1.5).abs() < 1e-10);
    assert!((model.coefficients()[1] - 1.5).abs() < 1e-10);
    assert!((model.coefficients()[2] - 0.25).abs() < 1e-10);
    assert!(mse(&predict_all(&model, &x), &y) < 1e-20);
}
