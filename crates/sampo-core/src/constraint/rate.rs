//! Rate limits `|u_k - u_{k-1}| <= rate`: [`RateLimit`].

use super::Constraint;
use crate::error::{Error, Result};
use crate::setting::check;

/// Rate limits `|u_{k,i} - u_{k-1,i}| <= rate_i` along the horizon, with `u_{-1}` the input
/// applied at the previous control step.
///
/// Components, for `k in 0..horizon`, `i in 0..n_u`: `u_{k,i} - u_{k-1,i} - rate_i` and
/// `u_{k-1,i} - u_{k,i} - rate_i`. At `k = 0` they are `0` when there is no (finite) previous
/// input: tell the controller where the actuator is
/// ([`RecedingHorizon::set_previous_input`](crate::RecedingHorizon::set_previous_input)) to limit
/// the first step too.
#[derive(Clone, Debug, PartialEq)]
pub struct RateLimit {
    rate: Vec<f64>,
}

impl RateLimit {
    /// Rate limits, one per input (finite, `> 0`).
    pub fn new(rate: Vec<f64>) -> Result<Self> {
        if rate.is_empty() {
            return Err(Error::ZeroControlDim);
        }
        check::each_positive("rate", &rate)?;
        Ok(Self { rate })
    }

    /// The limits.
    pub fn rate(&self) -> &[f64] {
        &self.rate
    }

    /// Number of inputs.
    pub fn dim(&self) -> usize {
        self.rate.len()
    }

    /// The feasible window `[lo, hi]` of an input that follows `before` under the limit of
    /// input `i`: the widest one whose ends pass [`Constraint::evaluate`] exactly (`before +
    /// rate` can round up by one unit in the last place, which `evaluate` would call a
    /// violation of 1e-17).
    #[inline]
    pub(crate) fn window(&self, i: usize, before: f64) -> (f64, f64) {
        let r = self.rate[i];
        let mut hi = before + r;
        let mut lo = before - r;
        // One or two steps suffice; the cap only guards termination (`before` itself is
        // always feasible).
        for _ in 0..4 {
            if (hi - before) - r <= 0.0 {
                break;
            }
            hi = hi.next_down();
        }
        for _ in 0..4 {
            if (before - lo) - r <= 0.0 {
                break;
            }
            lo = lo.next_up();
        }
        if (hi - before) - r > 0.0 {
            hi = before;
        }
        if (before - lo) - r > 0.0 {
            lo = before;
        }
        (lo, hi)
    }

    /// The input before step `k` of input `i`: the previous step's (already projected) value,
    /// or the previous control step's input at `k = 0`; `None` when unknown, not finite or
    /// missing (a `previous` shorter than `n_u`).
    #[inline]
    pub(crate) fn before(
        inputs: &[f64],
        previous: Option<&[f64]>,
        n_u: usize,
        idx: usize,
    ) -> Option<f64> {
        let b = if idx < n_u {
            previous.and_then(|p| p.get(idx).copied())
        } else {
            Some(inputs[idx - n_u])
        };
        b.filter(|b| b.is_finite())
    }
}

impl Constraint for RateLimit {
    fn components(&self, horizon: usize) -> usize {
        2 * horizon * self.dim()
    }

    fn evaluate(&self, inputs: &[f64], previous: Option<&[f64]>, out: &mut [f64]) {
        let n_u = self.dim();
        for (idx, c) in out.chunks_exact_mut(2).enumerate().take(inputs.len()) {
            let i = idx % n_u;
            // Written as `window` checks them: `(u - before) - rate` and `(before - u) - rate`.
            match Self::before(inputs, previous, n_u, idx) {
                Some(b) => {
                    c[0] = (inputs[idx] - b) - self.rate[i];
                    c[1] = (b - inputs[idx]) - self.rate[i];
                }
                None => {
                    c[0] = 0.0;
                    c[1] = 0.0;
                }
            }
        }
    }

    /// Clamps each step, in order, into the window around the (projected) step before it.
    fn project(&self, inputs: &mut [f64], previous: Option<&[f64]>) {
        let n_u = self.dim();
        for idx in 0..inputs.len() {
            if let Some(b) = Self::before(inputs, previous, n_u, idx) {
                let (lo, hi) = self.window(idx % n_u, b);
                inputs[idx] = inputs[idx].clamp(lo, hi);
            }
        }
    }

    fn control_dim(&self) -> Option<usize> {
        Some(self.dim())
    }
}
