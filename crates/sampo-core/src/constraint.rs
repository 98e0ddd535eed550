//! Input constraints `C(u) <= 0` over the whole input sequence: the [`Constraint`] trait, hard
//! [`InputBounds`], and the provided box-and-rate constraint [`BoxRate`].
//!
//! The paper's constraint is `B u <= g` with `B = [I, -I]^T`, `g = [u_max, -u_min]`, handled by
//! the Lagrange dual ([`crate::dual`]): samples are weighted with `l + nu . max(C(u), 0)`. The
//! projection ([`Constraint::project`]) is the hard safety net applied to the input that leaves
//! the controller.

use crate::error::{Error, Result};

/// Constraints `C(u) <= 0` on an input sequence `u` (`horizon x n_u`, row-major).
///
/// Each component of `C` gets its own Lagrange multiplier.
pub trait Constraint: Send + Sync {
    /// Number of components of `C(u)` for a horizon of `horizon` steps.
    fn components(&self, horizon: usize) -> usize;

    /// Writes `C(u)` into `out` (`out.len() == components(horizon)`); a component `> 0` is a
    /// violation by that amount. `previous` is the input applied at the last control step (for
    /// rate limits), `None` before the first one.
    fn evaluate(&self, inputs: &[f64], previous: Option<&[f64]>, out: &mut [f64]);

    /// Projects `inputs` onto (a subset of) the feasible set, in place. The default leaves the
    /// inputs unchanged; the controller always clamps to its hard [`InputBounds`] afterwards.
    fn project(&self, inputs: &mut [f64], previous: Option<&[f64]>) {
        let _ = (inputs, previous);
    }

    /// The number of inputs `n_u` the constraint is built for, if fixed (default `None`: any).
    /// The controller checks it against the model's
    /// [`control_dim`](crate::Dynamics::control_dim).
    fn control_dim(&self) -> Option<usize> {
        None
    }
}

impl<K: Constraint + ?Sized> Constraint for &K {
    fn components(&self, horizon: usize) -> usize {
        (**self).components(horizon)
    }
    fn evaluate(&self, inputs: &[f64], previous: Option<&[f64]>, out: &mut [f64]) {
        (**self).evaluate(inputs, previous, out);
    }
    fn project(&self, inputs: &mut [f64], previous: Option<&[f64]>) {
        (**self).project(inputs, previous);
    }
    fn control_dim(&self) -> Option<usize> {
        (**self).control_dim()
    }
}

/// No constraint at all (zero components).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Unconstrained;

impl Constraint for Unconstrained {
    fn components(&self, _horizon: usize) -> usize {
        0
    }
    fn evaluate(&self, _inputs: &[f64], _previous: Option<&[f64]>, _out: &mut [f64]) {}
}

/// Hard per-input bounds `lower <= u <= upper` (finite, `lower <= upper`).
#[derive(Clone, Debug, PartialEq)]
pub struct InputBounds {
    lower: Vec<f64>,
    upper: Vec<f64>,
}

impl InputBounds {
    /// Bounds from per-input lower and upper limits; every value finite and `lower <= upper`.
    pub fn new(lower: Vec<f64>, upper: Vec<f64>) -> Result<Self> {
        if lower.len() != upper.len() {
            return Err(Error::DimensionMismatch {
                field: "upper bounds",
                expected: lower.len(),
                found: upper.len(),
            });
        }
        if lower.is_empty() {
            return Err(Error::ZeroControlDim);
        }
        for (index, (&lo, &hi)) in lower.iter().zip(&upper).enumerate() {
            if !lo.is_finite() || !hi.is_finite() {
                return Err(Error::NonFiniteBound {
                    index,
                    lower: lo,
                    upper: hi,
                });
            }
            if lo > hi {
                return Err(Error::InvertedBound {
                    index,
                    lower: lo,
                    upper: hi,
                });
            }
        }
        Ok(Self { lower, upper })
    }

    /// The same interval `[lower, upper]` for each of `n_u` inputs.
    pub fn uniform(n_u: usize, lower: f64, upper: f64) -> Result<Self> {
        Self::new(vec![lower; n_u], vec![upper; n_u])
    }

    /// Number of inputs.
    pub fn dim(&self) -> usize {
        self.lower.len()
    }

    /// Lower limits.
    pub fn lower(&self) -> &[f64] {
        &self.lower
    }

    /// Upper limits.
    pub fn upper(&self) -> &[f64] {
        &self.upper
    }

    /// The midpoint of the box (a natural neutral input).
    pub fn midpoint(&self) -> Vec<f64> {
        self.lower
            .iter()
            .zip(&self.upper)
            .map(|(l, u)| 0.5 * (l + u))
            .collect()
    }

    /// Clamps every element of `inputs` (`horizon x n_u`, row-major) into the box. Non-finite
    /// values are replaced by `fallback` (which must have `n_u` elements inside the box).
    pub fn clamp(&self, inputs: &mut [f64], fallback: &[f64]) {
        let n_u = self.dim();
        for row in inputs.chunks_exact_mut(n_u) {
            for i in 0..n_u {
                let v = if row[i].is_finite() {
                    row[i]
                } else {
                    fallback[i]
                };
                row[i] = v.clamp(self.lower[i], self.upper[i]);
            }
        }
    }

    /// Whether every element of `inputs` is finite and inside the box.
    pub fn contains(&self, inputs: &[f64]) -> bool {
        let n_u = self.dim();
        inputs.chunks_exact(n_u).all(|row| {
            row.iter()
                .enumerate()
                .all(|(i, v)| v.is_finite() && *v >= self.lower[i] && *v <= self.upper[i])
        })
    }
}

/// Box bounds on every input of the horizon plus optional rate limits
/// `|u_k - u_{k-1}| <= rate` (with `u_{-1}` the input applied at the previous control step).
///
/// Components of `C(u)`, in this order, for `k in 0..horizon`, `i in 0..n_u`:
/// `u_{k,i} - upper_i`, `lower_i - u_{k,i}`, then (with rate limits)
/// `u_{k,i} - u_{k-1,i} - rate_i` and `u_{k-1,i} - u_{k,i} - rate_i`. Rate components at `k = 0`
/// are `0` when there is no previous input.
#[derive(Clone, Debug, PartialEq)]
pub struct BoxRate {
    bounds: InputBounds,
    rate: Option<Vec<f64>>,
}

impl BoxRate {
    /// Box bounds only.
    pub fn new(bounds: InputBounds) -> Self {
        Self { bounds, rate: None }
    }

    /// Box bounds and rate limits (`rate.len() == n_u`, finite, `> 0`).
    pub fn with_rate(bounds: InputBounds, rate: Vec<f64>) -> Result<Self> {
        if rate.len() != bounds.dim() {
            return Err(Error::DimensionMismatch {
                field: "rate",
                expected: bounds.dim(),
                found: rate.len(),
            });
        }
        if let Some(index) = rate.iter().position(|r| !(r.is_finite() && *r > 0.0)) {
            return Err(Error::InvalidRateLimit {
                index,
                value: rate[index],
            });
        }
        Ok(Self {
            bounds,
            rate: Some(rate),
        })
    }

    /// The box.
    pub fn bounds(&self) -> &InputBounds {
        &self.bounds
    }

    /// The rate limits, if any.
    pub fn rate(&self) -> Option<&[f64]> {
        self.rate.as_deref()
    }
}

impl Constraint for BoxRate {
    /// The bounds' dimension.
    fn control_dim(&self) -> Option<usize> {
        Some(self.bounds.dim())
    }

    fn components(&self, horizon: usize) -> usize {
        let per_step = if self.rate.is_some() { 4 } else { 2 };
        per_step * horizon * self.bounds.dim()
    }

    #[inline]
    fn evaluate(&self, inputs: &[f64], previous: Option<&[f64]>, out: &mut [f64]) {
        let n_u = self.bounds.dim();
        let horizon = inputs.len() / n_u;
        let (box_part, rate_part) = out.split_at_mut(2 * horizon * n_u);
        // This runs for every sample of every iteration: one pass, the input index cycles
        // without a division.
        let (upper, lower) = (&self.bounds.upper[..n_u], &self.bounds.lower[..n_u]);
        if n_u == 1 {
            let (upper, lower) = (upper[0], lower[0]);
            for (&u, c) in inputs.iter().zip(box_part.chunks_exact_mut(2)) {
                c[0] = u - upper;
                c[1] = lower - u;
            }
        } else {
            let mut i = 0;
            for (&u, c) in inputs.iter().zip(box_part.chunks_exact_mut(2)) {
                c[0] = u - upper[i];
                c[1] = lower[i] - u;
                i += 1;
                if i == n_u {
                    i = 0;
                }
            }
        }
        if let Some(rate) = &self.rate {
            for (idx, c) in rate_part.chunks_exact_mut(2).enumerate() {
                let (k, i) = (idx / n_u, idx % n_u);
                let before = if k == 0 {
                    previous.map(|p| p[i])
                } else {
                    Some(inputs[idx - n_u])
                };
                match before {
                    Some(b) => {
                        let du = inputs[idx] - b;
                        c[0] = du - rate[i];
                        c[1] = -du - rate[i];
                    }
                    None => {
                        c[0] = 0.0;
                        c[1] = 0.0;
                    }
                }
            }
        }
    }

    /// Sequentially clamps each step into the rate window around the (projected) previous step,
    /// then into the box; the box wins when the two do not intersect.
    fn project(&self, inputs: &mut [f64], previous: Option<&[f64]>) {
        let n_u = self.bounds.dim();
        let horizon = inputs.len() / n_u;
        for k in 0..horizon {
            for i in 0..n_u {
                let idx = k * n_u + i;
                let mut v = inputs[idx];
                if let Some(rate) = &self.rate {
                    let before = if k == 0 {
                        previous.map(|p| p[i])
                    } else {
                        Some(inputs[idx - n_u])
                    };
                    if let Some(b) = before.filter(|b| b.is_finite()) {
                        v = v.clamp(b - rate[i], b + rate[i]);
                    }
                }
                inputs[idx] = v.clamp(self.bounds.lower[i], self.bounds.upper[i]);
            }
        }
    }
}
