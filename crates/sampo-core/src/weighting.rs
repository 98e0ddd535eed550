//! How sorted sample costs become weights: the [`Weighting`] trait and the provided
//! [`SigmoidRankElites`] (the paper), [`UniformElites`] (cross-entropy method) and
//! [`Exponential`] (MPPI / path integral).

use crate::error::Result;
use crate::setting::{InvalidSetting, check};

/// Turns the finite sample costs, sorted ascending, into non-negative weights.
pub trait Weighting: Send + Sync {
    /// Checks the parameters for `samples` samples per iteration. A rule over the sample
    /// count as well names it as involved, under the optimizer's field name:
    /// `InvalidSetting::new("alpha", ..).involving("samples")`
    /// ([`McEmSettings::samples`](crate::McEmSettings::samples)).
    fn validate(&self, samples: usize) -> Result<()>;

    /// Writes one weight per cost. `sorted_costs` holds the finite costs of the valid samples
    /// (never empty), the first [`Weighting::sorted_prefix`] of them in ascending order and the
    /// rest after them (fewer than `total_samples` costs when some samples were invalid);
    /// `weights` has the same length and arrives filled with 0, so a weighting need only write
    /// its positive weights. A weight counts only if finite and `> 0`: the optimizer treats
    /// `NaN`, infinite and negative weights as 0. At least one weight should be positive: with
    /// none the policy keeps its mean and spread (a degenerate fit, counted in
    /// [`Outcome::degenerate_iterations`](crate::Outcome::degenerate_iterations)). A
    /// selection (elite set, temperature) should follow the valid samples, not
    /// `total_samples`: with many invalid rollouts an elite set sized from all samples holds
    /// every valid one and selects nothing.
    ///
    /// Called once per iteration on the thread that runs the optimizer; the weights must be a
    /// function of the arguments (and of `&self`), for results that are reproducible.
    fn weights(&self, sorted_costs: &[f64], total_samples: usize, weights: &mut [f64]);

    /// How many of the best costs [`Weighting::weights`] needs in ascending order; the others
    /// follow them, each no lower than the sorted ones, in an unspecified (but deterministic)
    /// order. The optimizer then only partially sorts. Default: all of them.
    fn sorted_prefix(&self, valid_samples: usize, total_samples: usize) -> usize {
        let _ = total_samples;
        valid_samples
    }
}

impl<W: Weighting + ?Sized> Weighting for &W {
    fn validate(&self, samples: usize) -> Result<()> {
        (**self).validate(samples)
    }
    fn weights(&self, sorted_costs: &[f64], total_samples: usize, weights: &mut [f64]) {
        (**self).weights(sorted_costs, total_samples, weights);
    }
    fn sorted_prefix(&self, valid_samples: usize, total_samples: usize) -> usize {
        (**self).sorted_prefix(valid_samples, total_samples)
    }
}

/// Size of the elite set, `ceil(alpha * samples)` (paper: `i_beta = alpha M_s`). The provided
/// weightings apply it to the valid samples of an iteration.
pub fn elite_count(alpha: f64, samples: usize) -> usize {
    ((alpha * samples as f64).ceil() as usize).min(samples)
}

fn validate_alpha(alpha: f64, samples: usize) -> Result<()> {
    check::rule(
        "alpha",
        alpha,
        alpha > 0.0 && alpha <= 1.0,
        "must lie in (0, 1]",
    )?;
    check::rule(
        "alpha",
        alpha,
        elite_count(alpha, samples) >= 2,
        "ceil(alpha * samples) must be at least 2 (the elite set needs 2 samples)",
    )
    .map_err(|e| e.involving("samples"))?;
    Ok(())
}

/// The largest rank slope `phi` of [`SigmoidRankElites`]: the best weight `1 / (1 + e^phi)`
/// (rank 1) stays a normal positive `f64`, i.e. `e^phi <= 1 / f64::MIN_POSITIVE - 1`, so
/// `phi <= ln(1 / f64::MIN_POSITIVE - 1)` (about 708.4).
pub fn max_phi() -> f64 {
    (1.0 / f64::MIN_POSITIVE - 1.0).ln()
}

/// The paper's weights (eqs. 7-8): `c_m = 1 / (1 + exp(phi * S_m))` for the elite set of size
/// `ceil(alpha * M_s)`, 0 outside it.
///
/// Ranks `S_m` start at **1** for the best sample, as the paper's indices `N[1, M_s]` do.
/// The elite set is `ceil(alpha * M_valid)` of the `M_valid` samples with a finite cost (all
/// `M_s` when every rollout is valid, as in the paper).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SigmoidRankElites {
    /// Elite fraction `alpha` in (0, 1]; paper: 0.4.
    pub alpha: f64,
    /// Rank slope `0 <= phi <= `[`max_phi()`] (about 708.4); paper: 0.02. Beyond that even
    /// the best weight `1 / (1 + e^phi)` (rank 1) is no longer a normal positive number, so
    /// every weight underflows: rejected by `validate`.
    pub phi: f64,
}

impl Default for SigmoidRankElites {
    /// The paper's values: `alpha = 0.4`, `phi = 0.02`.
    fn default() -> Self {
        Self {
            alpha: 0.4,
            phi: 0.02,
        }
    }
}

impl Weighting for SigmoidRankElites {
    fn validate(&self, samples: usize) -> Result<()> {
        validate_alpha(self.alpha, samples)?;
        check::rule(
            "phi",
            self.phi,
            self.phi.is_finite() && self.phi >= 0.0 && self.phi <= max_phi(),
            "must be finite, >= 0 and <= ln(1 / f64::MIN_POSITIVE - 1) (~708.4)",
        )?;
        Ok(())
    }

    fn weights(&self, sorted_costs: &[f64], _total_samples: usize, weights: &mut [f64]) {
        let elites = elite_count(self.alpha, sorted_costs.len());
        // e^(phi S) for S = 1, 2, ... by repeated multiplication: one `exp` per call.
        let growth = self.phi.exp();
        let mut e_phi_rank = growth;
        for (rank0, w) in weights.iter_mut().enumerate() {
            *w = if rank0 < elites {
                let c = 1.0 / (1.0 + e_phi_rank);
                e_phi_rank *= growth;
                c
            } else {
                0.0
            };
        }
    }

    /// Only the elites are ranked.
    fn sorted_prefix(&self, valid_samples: usize, _total_samples: usize) -> usize {
        elite_count(self.alpha, valid_samples)
    }
}

/// Equal weights on the elite set of size `ceil(alpha * M_valid)` of the `M_valid` samples with
/// a finite cost (the cross-entropy method).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct UniformElites {
    /// Elite fraction `alpha` in (0, 1]; default 0.4 (as the paper's sigmoid weighting).
    pub alpha: f64,
}

impl Default for UniformElites {
    /// `alpha = 0.4`.
    fn default() -> Self {
        Self { alpha: 0.4 }
    }
}

impl Weighting for UniformElites {
    fn validate(&self, samples: usize) -> Result<()> {
        validate_alpha(self.alpha, samples)
    }

    fn weights(&self, sorted_costs: &[f64], _total_samples: usize, weights: &mut [f64]) {
        let elites = elite_count(self.alpha, sorted_costs.len());
        for (rank0, w) in weights.iter_mut().enumerate() {
            *w = if rank0 < elites { 1.0 } else { 0.0 };
        }
    }

    /// Only the elites are ranked.
    fn sorted_prefix(&self, valid_samples: usize, _total_samples: usize) -> usize {
        elite_count(self.alpha, valid_samples)
    }
}

/// Exponential (softmin) weights `exp(-(J_m - J_min) / lambda)` over all samples (MPPI / path
/// integral control). Subtracting the best cost keeps the weights in (0, 1] without overflow.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Exponential {
    /// Temperature `lambda > 0`; default 1.
    pub lambda: f64,
}

impl Default for Exponential {
    /// `lambda = 1`.
    fn default() -> Self {
        Self { lambda: 1.0 }
    }
}

impl Weighting for Exponential {
    fn validate(&self, samples: usize) -> Result<()> {
        if samples < 2 {
            return Err(InvalidSetting::new("samples", samples, "must be at least 2").into());
        }
        check::positive("lambda", self.lambda)?;
        Ok(())
    }

    fn weights(&self, sorted_costs: &[f64], _total_samples: usize, weights: &mut [f64]) {
        let Some(&best) = sorted_costs.first() else {
            return;
        };
        for (w, &j) in weights.iter_mut().zip(sorted_costs) {
            *w = (-(j - best) / self.lambda).exp();
        }
    }

    /// Only the best cost must come first.
    fn sorted_prefix(&self, valid_samples: usize, _total_samples: usize) -> usize {
        valid_samples.min(1)
    }
}
