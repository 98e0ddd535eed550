//! Composition of regressors: a base model plus a model of its residuals ([`Residual`]), and the
//! [`Learner`] trait through which any fitting procedure (least squares here, boosted trees in
//! sampo-trees) produces a regressor.

use crate::learned::error::LearnedError;
use crate::learned::features::FeatureMatrix;
use crate::learned::linear::{LinearModel, LinearParams};
use crate::learned::regressor::Regressor;
use crate::scratch::Scratch;

/// Something that fits a [`Regressor`] to rows and targets: parameters in, fitted model out.
///
/// Implemented by [`LinearParams`] and by any closure
/// `Fn(&FeatureMatrix, &[f64]) -> Result<M, E>`, so a crate that does not depend on sampo-core's
/// internals (sampo-trees' `GbdtParams`) plugs in with a one-line closure.
pub trait Learner {
    /// The fitted model.
    type Model: Regressor;
    /// Why fitting can fail.
    type Error;

    /// Fits a model to rows `x` and targets `y`.
    fn learn(&self, x: &FeatureMatrix, y: &[f64]) -> Result<Self::Model, Self::Error>;
}

impl Learner for LinearParams {
    type Model = LinearModel;
    type Error = LearnedError;
    fn learn(&self, x: &FeatureMatrix, y: &[f64]) -> Result<LinearModel, LearnedError> {
        self.fit(x, y)
    }
}

impl<F, M, E> Learner for F
where
    F: Fn(&FeatureMatrix, &[f64]) -> Result<M, E>,
    M: Regressor,
{
    type Model = M;
    type Error = E;
    fn learn(&self, x: &FeatureMatrix, y: &[f64]) -> Result<M, E> {
        self(x, y)
    }
}

/// `f(x) = base(x) + residual(x)`: a residual model corrects a base model, e.g. boosted trees on
/// the residuals of a linear model.
///
/// Both parts see the same feature row. [`Regressor::predict_batch`] evaluates the base for the
/// whole batch, then adds the residual model's batched predictions, so each part keeps its fast
/// batched path; every row gets exactly `base(row) + residual(row)`.
#[derive(Clone, Debug, PartialEq)]
pub struct Residual<B, R> {
    /// The base model.
    pub base: B,
    /// The model of the base's residuals.
    pub residual: R,
}

impl<B: Regressor, R: Regressor> Residual<B, R> {
    /// A composite of two models taking the same number of features.
    pub fn new(base: B, residual: R) -> Result<Self, LearnedError> {
        if base.num_features() != residual.num_features() {
            return Err(LearnedError::FeatureCountMismatch {
                regressor: residual.num_features(),
                spec: base.num_features(),
            });
        }
        Ok(Self { base, residual })
    }

    /// Fits `learner` to the residuals `y - base(x)` of an already fitted `base`.
    pub fn fit_on_residuals<L>(
        base: B,
        x: &FeatureMatrix,
        y: &[f64],
        learner: &L,
    ) -> Result<Self, CompositeFitError<LearnedError, L::Error>>
    where
        L: Learner<Model = R>,
    {
        let residuals = residuals(&base, x, y).map_err(CompositeFitError::Base)?;
        let residual = learner
            .learn(x, &residuals)
            .map_err(CompositeFitError::Residual)?;
        Self::new(base, residual).map_err(CompositeFitError::Base)
    }
}

/// The residuals `y - model(x)` of a model on rows `x` (`y.len() == x.num_rows()`).
pub fn residuals<M: Regressor>(
    model: &M,
    x: &FeatureMatrix,
    y: &[f64],
) -> Result<Vec<f64>, LearnedError> {
    if model.num_features() != x.num_features() {
        return Err(LearnedError::FeatureCountMismatch {
            regressor: model.num_features(),
            spec: x.num_features(),
        });
    }
    if y.len() != x.num_rows() {
        return Err(LearnedError::DimensionMismatch {
            field: "targets",
            expected: x.num_rows(),
            found: y.len(),
        });
    }
    let mut predictions = vec![0.0; y.len()];
    model.predict_batch(x.as_slice(), &mut predictions);
    Ok(y.iter().zip(&predictions).map(|(t, p)| t - p).collect())
}

/// Why [`fit_base_and_residual`] failed: which stage, and its error.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CompositeFitError<B, R> {
    /// Fitting the base model (or combining the two) failed.
    #[error("fitting the base model failed: {0}")]
    Base(B),
    /// Fitting the residual model failed.
    #[error("fitting the residual model failed: {0}")]
    Residual(R),
}

/// What [`fit_base_and_residual`] returns for base learner `LB` and residual learner `LR`.
pub type CompositeFitResult<LB, LR> = Result<
    Residual<<LB as Learner>::Model, <LR as Learner>::Model>,
    CompositeFitError<<LB as Learner>::Error, <LR as Learner>::Error>,
>;

/// Fits `base` to `(x, y)`, then `residual` to the base's residuals, and returns their sum.
///
/// # Example
/// ```
/// use sampo_core::learned::{fit_base_and_residual, FeatureMatrix, LinearParams, Regressor};
/// use sampo_core::learned::LinearModel;
///
/// // y = x + 0.5 * sign(x): a linear base misses the jump, a residual model picks it up.
/// let xs: Vec<f64> = (0..40).map(|i| i as f64 / 10.0 - 2.0).collect();
/// let y: Vec<f64> = xs.iter().map(|&x| x + 0.5 * x.signum()).collect();
/// let x = FeatureMatrix::new(xs, 1).unwrap();
/// // A toy residual learner: the mean residual on each side of zero.
/// let sides = |x: &FeatureMatrix, r: &[f64]| -> Result<Step, std::convert::Infallible> {
///     let side = |neg: bool| {
///         let v: Vec<f64> = x.rows().zip(r).filter(|(row, _)| (row[0] < 0.0) == neg)
///             .map(|(_, r)| *r).collect();
///         v.iter().sum::<f64>() / v.len() as f64
///     };
///     Ok(Step { left: side(true), right: side(false) })
/// };
/// struct Step { left: f64, right: f64 }
/// impl Regressor for Step {
///     fn num_features(&self) -> usize { 1 }
///     fn predict_row(&self, row: &[f64]) -> f64 {
///         if row[0] < 0.0 { self.left } else { self.right }
///     }
/// }
/// let model = fit_base_and_residual(&LinearParams::default(), &sides, &x, &y).unwrap();
/// let base_only = model.base.predict_row(&[1.0]);
/// assert!((model.predict_row(&[1.0]) - 1.5).abs() < (base_only - 1.5).abs());
/// ```
pub fn fit_base_and_residual<LB, LR>(
    base: &LB,
    residual: &LR,
    x: &FeatureMatrix,
    y: &[f64],
) -> CompositeFitResult<LB, LR>
where
    LB: Learner,
    LB::Error: From<LearnedError>,
    LR: Learner,
{
    let base_model = base.learn(x, y).map_err(CompositeFitError::Base)?;
    let targets = residuals(&base_model, x, y).map_err(|e| CompositeFitError::Base(e.into()))?;
    let residual_model = residual
        .learn(x, &targets)
        .map_err(CompositeFitError::Residual)?;
    Residual::new(base_model, residual_model).map_err(|e| CompositeFitError::Base(e.into()))
}

impl<B: Regressor, R: Regressor> Regressor for Residual<B, R> {
    fn num_features(&self) -> usize {
        self.base.num_features()
    }

    #[inline]
    fn predict_row(&self, row: &[f64]) -> f64 {
        self.base.predict_row(row) + self.residual.predict_row(row)
    }

    fn predict_batch(&self, rows: &[f64], out: &mut [f64]) {
        self.base.predict_batch(rows, out);
        self.residual.predict_batch_add(rows, out);
    }

    /// One scratch per part, so each keeps its own buffers.
    fn predict_batch_with_scratch(&self, rows: &[f64], out: &mut [f64], scratch: &mut Scratch) {
        let ((), parts) = scratch.parts::<()>(2);
        let (base, residual) = parts.split_at_mut(1);
        self.base
            .predict_batch_with_scratch(rows, out, &mut base[0]);
        self.residual
            .predict_batch_add_with_scratch(rows, out, &mut residual[0]);
    }
}
