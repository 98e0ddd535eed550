//! The learned part of a platform model: trees, a linear model, or linear plus a boosted
//! residual, behind one [`Regressor`].

use sampo_core::Scratch;
use sampo_core::learned::{IntegratedNarx, LinearModel, Regressor, Residual};
use sampo_trees::regressor::CompiledRegressor;

/// The regressor of a [`PlatformModel`].
#[derive(Debug, Clone)]
pub enum PlatformRegressor {
    /// Boosted trees alone (formulations `paper` and `narx-trees`).
    Trees(CompiledRegressor),
    /// Least squares with fixed nonlinear features (formulation `hybrid` without residual
    /// trees).
    Linear(LinearModel),
    /// Least squares plus boosted trees fitted to its residuals (formulation `hybrid`).
    Hybrid(Residual<LinearModel, CompiledRegressor>),
}

impl PlatformRegressor {
    /// The linear part, if any.
    pub fn linear(&self) -> Option<&LinearModel> {
        match self {
            Self::Trees(_) => None,
            Self::Linear(l) => Some(l),
            Self::Hybrid(h) => Some(&h.base),
        }
    }

    /// The trees, if any.
    pub fn trees(&self) -> Option<&CompiledRegressor> {
        match self {
            Self::Trees(t) => Some(t),
            Self::Linear(_) => None,
            Self::Hybrid(h) => Some(&h.residual),
        }
    }
}

impl Regressor for PlatformRegressor {
    fn num_features(&self) -> usize {
        match self {
            Self::Trees(r) => r.num_features(),
            Self::Linear(r) => r.num_features(),
            Self::Hybrid(r) => r.num_features(),
        }
    }

    #[inline]
    fn predict_row(&self, row: &[f64]) -> f64 {
        match self {
            Self::Trees(r) => r.predict_row(row),
            Self::Linear(r) => r.predict_row(row),
            Self::Hybrid(r) => r.predict_row(row),
        }
    }

    fn predict_batch(&self, rows: &[f64], out: &mut [f64]) {
        match self {
            Self::Trees(r) => r.predict_batch(rows, out),
            Self::Linear(r) => r.predict_batch(rows, out),
            Self::Hybrid(r) => r.predict_batch(rows, out),
        }
    }

    fn predict_batch_add(&self, rows: &[f64], out: &mut [f64]) {
        match self {
            Self::Trees(r) => r.predict_batch_add(rows, out),
            Self::Linear(r) => r.predict_batch_add(rows, out),
            Self::Hybrid(r) => r.predict_batch_add(rows, out),
        }
    }

    // The optimizer's path: without these the trees would get a fresh scratch (and workspace)
    // on every batched call.
    fn predict_batch_with_scratch(&self, rows: &[f64], out: &mut [f64], scratch: &mut Scratch) {
        match self {
            Self::Trees(r) => r.predict_batch_with_scratch(rows, out, scratch),
            Self::Linear(r) => r.predict_batch_with_scratch(rows, out, scratch),
            Self::Hybrid(r) => r.predict_batch_with_scratch(rows, out, scratch),
        }
    }

    fn predict_batch_add_with_scratch(&self, rows: &[f64], out: &mut [f64], scratch: &mut Scratch) {
        match self {
            Self::Trees(r) => r.predict_batch_add_with_scratch(rows, out, scratch),
            Self::Linear(r) => r.predict_batch_add_with_scratch(rows, out, scratch),
            Self::Hybrid(r) => r.predict_batch_add_with_scratch(rows, out, scratch),
        }
    }
}

/// A learned platform model: sampo-core dynamics whose state carries the gyro-integrated angle.
pub type PlatformModel = IntegratedNarx<PlatformRegressor>;
