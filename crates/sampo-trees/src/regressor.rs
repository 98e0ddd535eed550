//! Tree ensembles as sampo-core [`Regressor`]s, and [`GbdtParams`] as a sampo-core [`Learner`],
//! so that boosted trees plug into learned NARX dynamics ([`sampo_core::learned`]).
//!
//! - [`TreeEnsemble`] implements [`Regressor`] with the reference evaluator
//!   ([`TreeEnsemble::predict_row`], row by row). This is the straightforward path, and the one a
//!   model read from a file or just trained has.
//! - [`CompiledRegressor`] is the seam for the fast path: it keeps the [`CompiledEnsemble`] for
//!   batches ([`Regressor::predict_batch`], one call per horizon step for all samples) and the
//!   source model for single rows. Both give bit-identical predictions, so swapping one for the
//!   other never changes a rollout.
//! - [`GbdtParams`] implements [`Learner`], so [`sampo_core::learned::fit_base_and_residual`] can
//!   fit boosted trees on the residuals of a linear model.
//! - [`CompiledGbdt`] is the [`Learner`] for the fast path: it trains with its [`GbdtParams`] and
//!   hands back a [`CompiledRegressor`], the model a controller's rollouts should evaluate (one
//!   typed [`LearnError`] for both steps).
//!
//! # Example
//! ```
//! use sampo_core::learned::{FeatureMatrix, Learner, Regressor};
//! use sampo_trees::compiled::CompileSettings;
//! use sampo_trees::regressor::CompiledRegressor;
//! use sampo_trees::train::GbdtParams;
//!
//! // y = |x0| on a grid.
//! let xs: Vec<f64> = (0..200).map(|i| i as f64 / 50.0 - 2.0).collect();
//! let y: Vec<f64> = xs.iter().map(|x| x.abs()).collect();
//! let x = FeatureMatrix::new(xs, 1).unwrap();
//! let params = GbdtParams { n_estimators: 20, min_data_in_leaf: 5, ..GbdtParams::default() };
//! let trees = params.learn(&x, &y).unwrap();
//! let compiled = CompiledRegressor::new(trees.clone(), &CompileSettings::default()).unwrap();
//! let mut fast = vec![0.0; 200];
//! compiled.predict_batch(x.as_slice(), &mut fast);
//! for (row, p) in x.rows().zip(&fast) {
//!     assert_eq!(p.to_bits(), trees.predict_row(row).to_bits());
//! }
//! ```

use sampo_core::Scratch;
use sampo_core::learned::{FeatureMatrix, Learner, Regressor};

use crate::compiled::{CompileError, CompileSettings, CompiledEnsemble, Workspace};
use crate::model::TreeEnsemble;
use crate::train::{Dataset, GbdtParams, TrainError};

impl Regressor for TreeEnsemble {
    fn num_features(&self) -> usize {
        TreeEnsemble::num_features(self)
    }

    /// A row shorter than `num_features()` predicts NaN instead of panicking (the optimizer
    /// excludes non-finite samples); use [`TreeEnsemble::predict`] for a typed error.
    fn predict_row(&self, row: &[f64]) -> f64 {
        if row.len() < TreeEnsemble::num_features(self) {
            return f64::NAN;
        }
        TreeEnsemble::predict_row(self, row)
    }
}

impl Learner for GbdtParams {
    type Model = TreeEnsemble;
    type Error = TrainError;

    /// Trains on the rows of `x` (column names become the model's feature names) with targets
    /// `y`.
    fn learn(&self, x: &FeatureMatrix, y: &[f64]) -> Result<TreeEnsemble, TrainError> {
        let data = Dataset::from_row_major(x.as_slice().to_vec(), x.num_features(), y.to_vec())?
            .with_feature_names(x.names().iter().cloned())?;
        self.fit(&data)
    }
}

/// A tree ensemble evaluated by its [`CompiledEnsemble`] for batches and by the reference
/// evaluator for single rows (bit-identical either way).
///
/// The compiled walk needs scratch memory (a [`Workspace`]): it lives in the caller's
/// [`Scratch`] ([`Regressor::predict_batch_with_scratch`]; NARX dynamics inside the optimizer
/// pass one per batch), grows during the first calls and is then reused, so batched predictions
/// take no lock and allocate nothing after warm-up. [`Regressor::predict_batch`] without scratch
/// makes a fresh workspace per call.
#[derive(Clone, Debug)]
pub struct CompiledRegressor {
    reference: TreeEnsemble,
    compiled: CompiledEnsemble,
}

impl CompiledRegressor {
    /// Compiles `model` with `settings` (see [`CompiledEnsemble::compile`] for the errors).
    pub fn new(model: TreeEnsemble, settings: &CompileSettings) -> Result<Self, CompileError> {
        let compiled = CompiledEnsemble::compile(&model, settings)?;
        Ok(Self {
            reference: model,
            compiled,
        })
    }

    /// The source model.
    pub fn model(&self) -> &TreeEnsemble {
        &self.reference
    }

    /// The compiled form.
    pub fn compiled(&self) -> &CompiledEnsemble {
        &self.compiled
    }
}

impl Regressor for CompiledRegressor {
    fn num_features(&self) -> usize {
        self.reference.num_features()
    }

    fn predict_row(&self, row: &[f64]) -> f64 {
        Regressor::predict_row(&self.reference, row)
    }

    fn predict_batch(&self, rows: &[f64], out: &mut [f64]) {
        self.predict_batch_with_scratch(rows, out, &mut Scratch::new());
    }

    fn predict_batch_with_scratch(&self, rows: &[f64], out: &mut [f64], scratch: &mut Scratch) {
        let n = self.num_features();
        // The compiled path wants exact shapes: evaluate the complete rows that fit both and set
        // the rest to NaN, as the trait's provided method does.
        let count = rows
            .len()
            .checked_div(n)
            .unwrap_or(out.len())
            .min(out.len());
        let (out, unfilled) = out.split_at_mut(count);
        unfilled.iter_mut().for_each(|o| *o = f64::NAN);
        let rows = &rows[..count * n];
        let workspace: &mut Workspace = scratch.get();
        if self.compiled.predict_batch(rows, out, workspace).is_err() {
            // Unreachable with the shapes above; the reference is always a correct answer.
            for (row, o) in rows.chunks_exact(n.max(1)).zip(out.iter_mut()) {
                *o = self.reference.predict_row(row);
            }
        }
    }
}

/// Boosted trees that come out compiled: a [`Learner`] whose model is a [`CompiledRegressor`]
/// (trained with `params`, compiled with `compile`).
///
/// Use it where the fitted model will be evaluated many times, e.g. as the residual learner of
/// [`sampo_core::learned::fit_base_and_residual`] or
/// [`Residual::fit_on_residuals`](sampo_core::learned::Residual::fit_on_residuals) for a model
/// that drives [`sampo_core::learned::NarxDynamics`] inside the optimizer. Its predictions are
/// those of `params.learn(x, y)`, bit for bit.
///
/// ```
/// use sampo_core::learned::{FeatureMatrix, Learner, LinearParams, Regressor, fit_base_and_residual};
/// use sampo_trees::regressor::CompiledGbdt;
/// use sampo_trees::train::GbdtParams;
///
/// // y = x0 + sign(x0): a line misses the jump, trees on its residuals find it.
/// let xs: Vec<f64> = (0..300).map(|i| i as f64 / 75.0 - 2.0).collect();
/// let y: Vec<f64> = xs.iter().map(|&v| v + v.signum()).collect();
/// let x = FeatureMatrix::new(xs, 1).unwrap();
/// let trees = CompiledGbdt::new(GbdtParams { n_estimators: 20, ..GbdtParams::default() });
/// let model = fit_base_and_residual(&LinearParams::default(), &trees, &x, &y).unwrap();
/// assert!((model.predict_row(&[1.0]) - 2.0).abs() < 0.1);
/// ```
#[derive(Clone, Debug, PartialEq)]
pub struct CompiledGbdt {
    /// The training parameters.
    pub params: GbdtParams,
    /// The settings of the compiled form.
    pub compile: CompileSettings,
}

impl CompiledGbdt {
    /// Trains with `params` and compiles with the default [`CompileSettings`].
    pub fn new(params: GbdtParams) -> Self {
        Self {
            params,
            compile: CompileSettings::default(),
        }
    }
}

/// Why [`CompiledGbdt`] could not produce a model: training or compiling failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LearnError {
    /// Training failed (a parameter, the data).
    #[error("training failed: {0}")]
    Train(#[from] TrainError),
    /// Compiling the trained model failed (a compile setting).
    #[error("compiling the trained model failed: {0}")]
    Compile(#[from] CompileError),
}

impl Learner for CompiledGbdt {
    type Model = CompiledRegressor;
    type Error = LearnError;

    /// Trains on the rows of `x` with targets `y` (as [`GbdtParams`]'s [`Learner`]), then
    /// compiles the model.
    fn learn(&self, x: &FeatureMatrix, y: &[f64]) -> Result<CompiledRegressor, LearnError> {
        let model = self.params.learn(x, y)?;
        Ok(CompiledRegressor::new(model, &self.compile)?)
    }
}

#[cfg(test)]
mod tests {
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use sampo_core::learned::{
        FeatureSpec, LinearParams, NarxDynamics, Signal, Target, fit_base_and_residual,
    };
    use sampo_core::{Dynamics, Forecast};

    use super::*;

    const SEED: u64 = 0x7ee5;

    /// Rows of 4 features in [-2, 2] (some NaN), targets a nonlinear function of them.
    fn data(rows: usize, nan: bool) -> (FeatureMatrix, Vec<f64>) {
        let mut r = ChaCha8Rng::seed_from_u64(SEED);
        let mut values = Vec::with_capacity(rows * 4);
        let mut y = Vec::with_capacity(rows);
        for i in 0..rows {
            let row: Vec<f64> = (0..4).map(|_| r.random_range(-2.0..2.0)).collect();
            y.push(row[0].signum() + 0.5 * row[1] * row[2] - 0.2 * row[3]);
            values.extend(&row);
            if nan && i % 13 == 0 {
                let last = values.len() - 1;
                values[last] = f64::NAN;
            }
        }
        (FeatureMatrix::new(values, 4).unwrap(), y)
    }

    fn small_params() -> GbdtParams {
        GbdtParams {
            n_estimators: 16,
            num_leaves: 15,
            min_data_in_leaf: 5,
            ..GbdtParams::default()
        }
    }

    #[test]
    fn ensemble_and_compiled_regressors_agree_bit_for_bit() {
        let (x, y) = data(600, true);
        let trees = small_params().learn(&x, &y).unwrap();
        assert_eq!(Regressor::num_features(&trees), 4);
        assert_eq!(trees.feature_names, x.names());
        let compiled = CompiledRegressor::new(trees.clone(), &CompileSettings::default()).unwrap();
        let mut reference = vec![0.0; x.num_rows()];
        trees.predict_batch(x.as_slice(), &mut reference);
        let mut fast = vec![0.0; x.num_rows()];
        compiled.predict_batch(x.as_slice(), &mut fast);
        let mut added = vec![0.5; x.num_rows()];
        compiled.predict_batch_add(x.as_slice(), &mut added);
        for (i, row) in x.rows().enumerate() {
            let single = trees.predict_row(row);
            assert_eq!(reference[i].to_bits(), single.to_bits());
            assert_eq!(fast[i].to_bits(), single.to_bits());
            assert_eq!(compiled.predict_row(row).to_bits(), single.to_bits());
            assert_eq!(added[i].to_bits(), (0.5 + single).to_bits());
        }
        // Mismatched lengths evaluate the complete rows only and mark the rest NaN, never panic.
        let mut short = vec![7.0; 3];
        compiled.predict_batch(&x.as_slice()[..9], &mut short);
        assert!(short[2].is_nan());
        let mut short_reference = vec![7.0; 3];
        trees.predict_batch(&x.as_slice()[..9], &mut short_reference);
        assert!(short_reference[2].is_nan());
        assert!(Regressor::predict_row(&trees, &x.row(0)[..1]).is_nan());
        assert_eq!(short[1].to_bits(), trees.predict_row(x.row(1)).to_bits());
    }

    #[test]
    fn trees_on_linear_residuals_improve_the_fit() {
        let (x, y) = data(2000, false);
        let (x_test, y_test) = {
            let (x, y) = data(2500, false);
            let values = x.as_slice()[2000 * 4..].to_vec();
            (FeatureMatrix::new(values, 4).unwrap(), y[2000..].to_vec())
        };
        let model =
            fit_base_and_residual(&LinearParams::default(), &small_params(), &x, &y).unwrap();
        let mse = |m: &dyn Regressor| {
            x_test
                .rows()
                .zip(&y_test)
                .map(|(row, t)| (m.predict_row(row) - t).powi(2))
                .sum::<f64>()
                / y_test.len() as f64
        };
        let (base, both) = (mse(&model.base), mse(&model));
        assert!(both < 0.5 * base, "held-out mse {both} vs linear {base}");
    }

    #[test]
    fn the_compiled_learner_predicts_what_the_trained_model_does() {
        let (x, y) = data(600, true);
        let trees = small_params().learn(&x, &y).unwrap();
        let compiled = CompiledGbdt::new(small_params()).learn(&x, &y).unwrap();
        assert_eq!(compiled.model(), &trees);
        let mut fast = vec![0.0; x.num_rows()];
        compiled.predict_batch(x.as_slice(), &mut fast);
        for (row, p) in x.rows().zip(&fast) {
            assert_eq!(p.to_bits(), trees.predict_row(row).to_bits());
        }
        // Both failures are typed and say which step failed.
        let bad_training = CompiledGbdt::new(GbdtParams {
            learning_rate: 0.0,
            ..small_params()
        });
        assert!(matches!(
            bad_training.learn(&x, &y),
            Err(LearnError::Train(TrainError::InvalidSetting(_)))
        ));
        let bad_compile = CompiledGbdt {
            compile: CompileSettings {
                block_rows: 0,
                ..CompileSettings::default()
            },
            ..CompiledGbdt::new(small_params())
        };
        let err = bad_compile.learn(&x, &y).unwrap_err();
        assert!(matches!(err, LearnError::Compile(_)), "{err}");
        assert!(err.to_string().starts_with("compiling"), "{err}");
    }

    #[test]
    fn training_errors_come_back_typed() {
        let (x, mut y) = data(50, false);
        y[3] = f64::NAN;
        assert!(small_params().learn(&x, &y).is_err());
        let bad = GbdtParams {
            learning_rate: -1.0,
            ..small_params()
        };
        assert!(matches!(
            bad.learn(&x, &data(50, false).1),
            Err(TrainError::InvalidSetting(_))
        ));
    }

    #[test]
    fn narx_on_compiled_trees_matches_the_reference() {
        let spec = FeatureSpec {
            output: Signal::lags("y", 2),
            inputs: vec![Signal::lags("u", 2)],
            exogenous: vec![],
            target: Target::Increment,
        };
        let (x, y) = data(800, false);
        let trees = small_params().learn(&x, &y).unwrap();
        let compiled = CompiledRegressor::new(trees.clone(), &CompileSettings::default()).unwrap();
        let reference = NarxDynamics::new(spec.clone(), trees).unwrap();
        let fast = NarxDynamics::new(spec, compiled).unwrap();
        let mut r = ChaCha8Rng::seed_from_u64(SEED + 1);
        let mut states: Vec<_> = (0..50)
            .map(|_| {
                let mut s = reference.constant_state(0.0, &[0.0], &[]).unwrap();
                for _ in 0..2 {
                    let u = r.random_range(-2.0..2.0);
                    let y = r.random_range(-2.0..2.0);
                    reference.observe(&mut s, &[u], &[], y).unwrap();
                }
                s
            })
            .collect();
        let mut single = states.clone();
        for k in 0..6 {
            let controls: Vec<f64> = (0..50).map(|_| r.random_range(-2.0..2.0)).collect();
            fast.step_batch(&mut states, &controls, k, &Forecast::none());
            for (s, u) in single.iter_mut().zip(&controls) {
                reference.step(s, &[*u], k, &Forecast::none());
            }
            assert_eq!(states, single, "horizon step {k}");
        }
    }

    /// NARX feature names survive a LightGBM model file (they avoid the characters LightGBM
    /// rejects), and the re-read model predicts identically.
    #[test]
    fn narx_feature_names_round_trip_through_a_lightgbm_file() {
        use sampo_core::learned::{Recording, build_training_set};

        let spec = FeatureSpec {
            output: Signal::lags("y", 2),
            inputs: vec![Signal::lags("u", 1)],
            exogenous: vec![Signal::new("e0", [-1, 0, 2])],
            target: Target::Increment,
        };
        let mut r = ChaCha8Rng::seed_from_u64(SEED + 2);
        let len = 400;
        let u: Vec<f64> = (0..len).map(|_| r.random_range(-1.0..1.0)).collect();
        let e: Vec<f64> = (0..len).map(|t| (0.1 * t as f64).sin()).collect();
        let mut y = vec![0.0; len];
        for t in 0..len - 1 {
            y[t + 1] = 0.8 * y[t] + (2.0 * u[t]).tanh() + 0.1 * e[t];
        }
        let rec = Recording {
            outputs: &y,
            inputs: &u,
            exogenous: &e,
        };
        let set = build_training_set(&spec, &[rec]).unwrap();
        let trees = small_params().learn(&set.features, &set.targets).unwrap();
        let text = crate::lightgbm::write_model(&trees).unwrap();
        assert!(text.contains("feature_names=y(k) y(k-1) u(k) e0(k-1) e0(k) e0(k+2)"));
        let back = crate::lightgbm::read_model(text.as_bytes()).unwrap();
        assert_eq!(back.feature_names, spec.feature_names().unwrap());
        for row in set.features.rows() {
            assert_eq!(
                back.predict_row(row).to_bits(),
                trees.predict_row(row).to_bits()
            );
        }
    }
}
