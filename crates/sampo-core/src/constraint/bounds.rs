//! The box `lower <= u <= upper`: [`InputBounds`].

use super::Constraint;
use crate::error::{Error, Result};
use crate::setting::InvalidSetting;

/// Per-input bounds `lower <= u <= upper` (finite, `lower <= upper`): the hard bounds of the
/// [`SafetyNet`](crate::SafetyNet), and as a [`Constraint`] the box on every step of the
/// horizon.
///
/// As a constraint its components are, for `k in 0..horizon`, `i in 0..n_u`:
/// `u_{k,i} - upper_i`, `lower_i - u_{k,i}`; its projection is the clamp (which keeps NaN, so
/// that the controller sees and reports it).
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
            if !lo.is_finite() {
                return Err(InvalidSetting::element("lower", index, lo, "must be finite").into());
            }
            if !hi.is_finite() {
                return Err(InvalidSetting::element("upper", index, hi, "must be finite").into());
            }
            if lo > hi {
                return Err(InvalidSetting::element(
                    "lower",
                    index,
                    lo,
                    "must not exceed the upper bound",
                )
                .involving("upper")
                .into());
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

    /// The midpoint of the box (a natural neutral input), inside the box for any finite bounds.
    pub fn midpoint(&self) -> Vec<f64> {
        self.lower
            .iter()
            .zip(&self.upper)
            .map(|(&l, &u)| midpoint(l, u))
            .collect()
    }

    /// Clamps every element of `inputs` (`horizon x n_u`, row-major: element `j` is input
    /// `j % n_u`, a trailing partial step included) into the box. A non-finite value of input
    /// `i` is replaced by `fallback[i]` (clamped too), or by the box's midpoint when `fallback`
    /// has no element `i`.
    pub fn clamp(&self, inputs: &mut [f64], fallback: &[f64]) {
        let n_u = self.dim();
        let clamp_row = |row: &mut [f64]| {
            for (i, v) in row.iter_mut().enumerate() {
                let (lo, hi) = (self.lower[i], self.upper[i]);
                let value = if v.is_finite() {
                    *v
                } else {
                    match fallback.get(i) {
                        Some(&f) if f.is_finite() => f,
                        _ => midpoint(lo, hi),
                    }
                };
                *v = value.clamp(lo, hi);
            }
        };
        let mut rows = inputs.chunks_exact_mut(n_u);
        rows.by_ref().for_each(clamp_row);
        clamp_row(rows.into_remainder());
    }

    /// Whether every element of `inputs` (element `j` is input `j % n_u`, a trailing partial
    /// step included) is finite and inside the box.
    pub fn contains(&self, inputs: &[f64]) -> bool {
        let n_u = self.dim();
        let row_inside = |row: &[f64]| {
            row.iter()
                .enumerate()
                .all(|(i, v)| v.is_finite() && *v >= self.lower[i] && *v <= self.upper[i])
        };
        let mut rows = inputs.chunks_exact(n_u);
        rows.by_ref().all(row_inside) && row_inside(rows.remainder())
    }

    /// The first input whose limits differ (bitwise) from `other`'s, `None` when the boxes are
    /// the same; a different dimension differs at the first missing input.
    pub(crate) fn first_difference(&self, other: &InputBounds) -> Option<usize> {
        let same = |a: f64, b: f64| a.to_bits() == b.to_bits();
        (0..self.dim().max(other.dim())).find(|&i| match (self.lower.get(i), other.lower.get(i)) {
            (Some(&a), Some(&b)) => !(same(a, b) && same(self.upper[i], other.upper[i])),
            _ => true,
        })
    }

    /// Clamps element `j` of `inputs` into the limits of input `j % n_u` (`f64::clamp`: NaN
    /// stays NaN). One input, the hot case of the optimizer, is a single loop over the slice.
    #[inline]
    fn clamp_elements(&self, inputs: &mut [f64]) {
        let n_u = self.dim();
        if n_u == 1 {
            let (lo, hi) = (self.lower[0], self.upper[0]);
            for v in inputs.iter_mut() {
                *v = v.clamp(lo, hi);
            }
            return;
        }
        let mut rows = inputs.chunks_exact_mut(n_u);
        for row in rows.by_ref() {
            for (v, (&lo, &hi)) in row.iter_mut().zip(self.lower.iter().zip(&self.upper)) {
                *v = v.clamp(lo, hi);
            }
        }
        for (v, (&lo, &hi)) in rows
            .into_remainder()
            .iter_mut()
            .zip(self.lower.iter().zip(&self.upper))
        {
            *v = v.clamp(lo, hi);
        }
    }
}

/// The midpoint of `[l, u]` (finite `l <= u`), inside the interval: `l + u` overflows near
/// `f64::MAX`, halving first does not (the clamp covers the rounding of two halved
/// subnormals).
fn midpoint(l: f64, u: f64) -> f64 {
    let sum = l + u;
    let mid = if sum.is_finite() {
        0.5 * sum
    } else {
        0.5 * l + 0.5 * u
    };
    mid.clamp(l, u)
}

impl Constraint for InputBounds {
    fn components(&self, horizon: usize) -> usize {
        2 * horizon * self.dim()
    }

    #[inline]
    fn evaluate(&self, inputs: &[f64], _previous: Option<&[f64]>, out: &mut [f64]) {
        // This runs for every sample of every iteration: one pass, the input index cycles
        // without a division. `u <= upper` gives `u - upper <= 0` exactly (rounding is
        // monotone), so the clamp of `project` is accepted here.
        let n_u = self.dim();
        let (upper, lower) = (&self.upper[..n_u], &self.lower[..n_u]);
        if n_u == 1 {
            let (upper, lower) = (upper[0], lower[0]);
            for (&u, c) in inputs.iter().zip(out.chunks_exact_mut(2)) {
                c[0] = u - upper;
                c[1] = lower - u;
            }
        } else {
            let mut i = 0;
            for (&u, c) in inputs.iter().zip(out.chunks_exact_mut(2)) {
                c[0] = u - upper[i];
                c[1] = lower[i] - u;
                i += 1;
                if i == n_u {
                    i = 0;
                }
            }
        }
    }

    /// Clamps every element into the box (a trailing partial step too, as `evaluate` checks
    /// it); NaN stays NaN.
    #[inline]
    fn project(&self, inputs: &mut [f64], _previous: Option<&[f64]>) {
        self.clamp_elements(inputs);
    }

    /// The clamp of [`project`](Constraint::project) on every sample, in one pass over the
    /// batch when `dim` is a multiple of `n_u` (every sample then starts at input 0, so the
    /// input index cycles through the batch as through each sample).
    #[inline]
    fn project_batch(&self, samples: &mut [f64], dim: usize, _previous: Option<&[f64]>) {
        if dim == 0 {
            return;
        }
        if dim.is_multiple_of(self.dim()) {
            self.clamp_elements(samples);
        } else {
            for sample in samples.chunks_mut(dim) {
                self.clamp_elements(sample);
            }
        }
    }

    fn control_dim(&self) -> Option<usize> {
        Some(self.dim())
    }

    fn bounds(&self) -> Option<&InputBounds> {
        Some(self)
    }
}
