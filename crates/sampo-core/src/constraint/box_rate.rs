//! The box and rate limits composed: [`BoxRate`].

use super::{Constraint, InputBounds, RateLimit};
use crate::error::{Error, Result};

/// Box bounds on every input of the horizon plus optional rate limits: the composition of an
/// [`InputBounds`] and a [`RateLimit`], with the exact projection onto their intersection.
///
/// Components of `C(u)`: the box's ([`InputBounds`]), then the rate limits' ([`RateLimit`]).
/// The projection clamps each step, in order, into the intersection of the box and the rate
/// window around the projected step before it; the result passes [`Constraint::evaluate`]
/// exactly. When the two do not intersect (a previous input outside the box by more than the
/// rate), the box wins: the step goes to the box's point nearest the window.
#[derive(Clone, Debug, PartialEq)]
pub struct BoxRate {
    bounds: InputBounds,
    rate: Option<RateLimit>,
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
        Ok(Self {
            bounds,
            rate: Some(RateLimit::new(rate)?),
        })
    }

    /// The box.
    pub fn bounds(&self) -> &InputBounds {
        &self.bounds
    }

    /// The rate limits, if any.
    pub fn rate(&self) -> Option<&[f64]> {
        self.rate.as_ref().map(RateLimit::rate)
    }

    /// The rate-limit part, if any.
    pub fn rate_limit(&self) -> Option<&RateLimit> {
        self.rate.as_ref()
    }
}

impl Constraint for BoxRate {
    /// The bounds' dimension.
    fn control_dim(&self) -> Option<usize> {
        Some(self.bounds.dim())
    }

    fn components(&self, horizon: usize) -> usize {
        self.bounds.components(horizon) + self.rate.as_ref().map_or(0, |r| r.components(horizon))
    }

    #[inline]
    fn evaluate(&self, inputs: &[f64], previous: Option<&[f64]>, out: &mut [f64]) {
        let horizon = inputs.len() / self.bounds.dim();
        let (box_part, rate_part) = out.split_at_mut(self.bounds.components(horizon));
        self.bounds.evaluate(inputs, previous, box_part);
        if let Some(rate) = &self.rate {
            rate.evaluate(inputs, previous, rate_part);
        }
    }

    fn project(&self, inputs: &mut [f64], previous: Option<&[f64]>) {
        let Some(rate) = &self.rate else {
            self.bounds.project(inputs, previous);
            return;
        };
        let n_u = self.bounds.dim();
        let (lower, upper) = (self.bounds.lower(), self.bounds.upper());
        // Input `i = idx % n_u`, cycled without a division.
        let mut i = 0;
        for idx in 0..inputs.len() {
            let (mut lo, mut hi) = (lower[i], upper[i]);
            if let Some(b) = RateLimit::before(inputs, previous, n_u, idx) {
                let (w_lo, w_hi) = rate.window(i, b);
                if w_hi < lo {
                    hi = lo;
                } else if w_lo > hi {
                    lo = hi;
                } else {
                    // Both ends pass `evaluate` exactly, so every point between them does.
                    lo = lo.max(w_lo);
                    hi = hi.min(w_hi);
                }
            }
            inputs[idx] = inputs[idx].clamp(lo, hi);
            i += 1;
            if i == n_u {
                i = 0;
            }
        }
    }

    /// Without rate limits, the box's one pass over the batch
    /// ([`InputBounds::project_batch`](Constraint::project_batch)); with them, each sample as
    /// [`project`](Constraint::project) does (a step's window depends on the step before it).
    fn project_batch(&self, samples: &mut [f64], dim: usize, previous: Option<&[f64]>) {
        if self.rate.is_none() {
            self.bounds.project_batch(samples, dim, previous);
        } else if dim > 0 {
            for sample in samples.chunks_mut(dim) {
                self.project(sample, previous);
            }
        }
    }

    fn bounds(&self) -> Option<&InputBounds> {
        Some(&self.bounds)
    }
}
