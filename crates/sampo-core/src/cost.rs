//! What the controller minimises: the [`Cost`] trait and the quadratic [`QuadraticTracking`] cost.
//!
//! # Convention
//! The stage cost of horizon step `k` sees the input `u_k` and the state it leads to,
//! `x_{k+1} = f(x_k, u_k)`. The paper sums `l(x(k+n|k), u(k+n|k))` for `n = 0..N-1`; since the
//! current state `x(k|k)` cannot be influenced, we shift the state index by one so that every
//! input of the horizon has an effect on the cost. The terminal cost (default 0) sees `x_N`.

use crate::dynamics::Forecast;
use crate::error::{Error, Result};

/// A cost over one horizon: `sum_k stage(x_{k+1}, u_k, k) + terminal(x_N)`.
///
/// Costs may be non-convex and non-differentiable. A non-finite cost (`NaN`, `+inf` or `-inf`,
/// stage or terminal) marks the sample as invalid: it gets weight 0 and is never the best.
///
/// The methods run in the rollouts, from several threads at once (`&self`); a cost must be a
/// function of its arguments (and of `&self`), for results that do not depend on the thread
/// count or the batch size.
pub trait Cost<S>: Send + Sync {
    /// Stage cost of horizon step `k`: input `control = u_k` and the state it led to,
    /// `next_state = x_{k+1}`.
    fn stage(&self, next_state: &S, control: &[f64], k: usize, forecast: &Forecast) -> f64;

    /// Terminal cost of the final state `x_N` (default 0).
    fn terminal(&self, final_state: &S, forecast: &Forecast) -> f64 {
        let _ = (final_state, forecast);
        0.0
    }

    /// Adds the stage cost of horizon step `k` of a whole batch to `costs`:
    /// `costs[m] += stage(&next_states[m], control_m, k, forecast)`, where `controls` is
    /// row-major `next_states.len() x n_u`.
    ///
    /// The provided version calls [`Cost::stage`] per sample; an override (hoisting what all
    /// samples share) must add exactly the same values.
    fn add_stage_batch(
        &self,
        next_states: &[S],
        controls: &[f64],
        k: usize,
        forecast: &Forecast,
        costs: &mut [f64],
    ) {
        let n_u = (controls.len() / next_states.len().max(1)).max(1);
        for ((cost, state), control) in costs
            .iter_mut()
            .zip(next_states)
            .zip(controls.chunks_exact(n_u))
        {
            *cost += self.stage(state, control, k, forecast);
        }
    }

    /// The number of inputs `n_u` the cost expects, if fixed (default `None`: any). The
    /// controller checks it against the model's [`control_dim`](crate::Dynamics::control_dim).
    fn control_dim(&self) -> Option<usize> {
        None
    }

    /// The horizon the cost is built for, if fixed (default `None`: any). The controller checks
    /// it against the policy's horizon.
    fn horizon(&self) -> Option<usize> {
        None
    }

    /// The neutral input `u_ref` the cost penalises deviations from, if any (default `None`).
    /// Used by [`WarmStartTail::Reference`](crate::WarmStartTail::Reference).
    fn input_reference(&self) -> Option<&[f64]> {
        None
    }
}

impl<S, C: Cost<S> + ?Sized> Cost<S> for &C {
    fn stage(&self, next_state: &S, control: &[f64], k: usize, forecast: &Forecast) -> f64 {
        (**self).stage(next_state, control, k, forecast)
    }
    fn terminal(&self, final_state: &S, forecast: &Forecast) -> f64 {
        (**self).terminal(final_state, forecast)
    }
    fn add_stage_batch(
        &self,
        next_states: &[S],
        controls: &[f64],
        k: usize,
        forecast: &Forecast,
        costs: &mut [f64],
    ) {
        (**self).add_stage_batch(next_states, controls, k, forecast, costs);
    }

    fn control_dim(&self) -> Option<usize> {
        (**self).control_dim()
    }
    fn horizon(&self) -> Option<usize> {
        (**self).horizon()
    }
    fn input_reference(&self) -> Option<&[f64]> {
        (**self).input_reference()
    }
}

/// The output map `y(x)` of a [`QuadraticTracking`] cost: writes the `n_y` outputs of a state.
///
/// Implemented for every `Fn(&S, &mut [f64]) + Send + Sync`, so a closure is enough. A closure
/// type cannot be named, though, and a cost stored as `QuadraticTracking<fn(&S, &mut [f64])>`
/// makes an indirect call per sample and horizon step; a named type (such as
/// [`learned::NarxOutput`](crate::learned::NarxOutput)) is inlined into the batched stage cost
/// (measured with callgrind on the control-step bench: the cost's share fell from 8 % to 3 %).
pub trait OutputMap<S>: Send + Sync {
    /// Writes `y(state)` into `y` (`n_y` values).
    fn output(&self, state: &S, y: &mut [f64]);
}

impl<S, F: Fn(&S, &mut [f64]) + Send + Sync> OutputMap<S> for F {
    #[inline]
    fn output(&self, state: &S, y: &mut [f64]) {
        self(state, y);
    }
}

/// The largest output dimension [`QuadraticTracking`] supports (outputs are written to a stack
/// buffer so that cost evaluation never allocates).
pub const MAX_OUTPUTS: usize = 32;

/// Quadratic tracking of an output map `y(x)` and of a neutral input:
/// `l(x_{k+1}, u_k, k) = ||y(x_{k+1}) - r_k||^2_Q + ||u_k - u_ref||^2_P`,
/// optionally with a terminal term `||y(x_N) - r_{N-1}||^2_{Q_N}`.
///
/// The reference `r` has one row per horizon step (`horizon x n_y`, row-major); refresh it with
/// [`QuadraticTracking::reference_mut`] before each control step.
///
/// # The input reference `u_ref`
/// The paper writes `||u||^2_P`. With PWM inputs (valid range 40..60, 50 = zero drive) that would
/// pull every input towards PWM 0, outside the valid range; the penalty only makes sense about the
/// neutral input, so `u_ref = 50` there. For a torque input `u_ref = 0`.
///
/// The output map ([`OutputMap`]: a closure, or a named type for the fastest batched cost)
/// writes `y(x)` into a slice of length `n_y` (at most [`MAX_OUTPUTS`]).
///
/// # Example
/// ```
/// use sampo_core::{Cost, Forecast, QuadraticTracking};
///
/// // Track angle x[0] -> 0 with Q = 2, penalise u - 50 with P = 0.5.
/// let cost = QuadraticTracking::new(
///     |x: &[f64; 2], y: &mut [f64]| y[0] = x[0],
///     vec![2.0],
///     vec![0.5],
///     vec![50.0],
///     3,
/// )
/// .unwrap();
/// let l = cost.stage(&[1.0, 0.0], &[52.0], 0, &Forecast::none());
/// assert!((l - (2.0 * 1.0 + 0.5 * 4.0)).abs() < 1e-12);
/// ```
#[derive(Clone, Debug)]
pub struct QuadraticTracking<F> {
    output: F,
    n_y: usize,
    q: Vec<f64>,
    p: Vec<f64>,
    u_ref: Vec<f64>,
    q_terminal: Option<Vec<f64>>,
    reference: Vec<f64>,
    horizon: usize,
}

impl<F> QuadraticTracking<F> {
    /// A tracking cost with output weight `q` (`n_y x n_y`, row-major), input weight `p`
    /// (`n_u x n_u`), neutral input `u_ref` (`n_u`) and a zero reference over `horizon` steps.
    ///
    /// `n_y` is deduced from `q` (`q.len() == n_y^2`), `n_u` from `u_ref`. Both weights must be
    /// finite and symmetric positive semi-definite (checked: symmetry and finiteness; a
    /// non-negative diagonal).
    pub fn new(
        output: F,
        q: Vec<f64>,
        p: Vec<f64>,
        u_ref: Vec<f64>,
        horizon: usize,
    ) -> Result<Self> {
        let n_y = square_dim(&q, "q")?;
        if n_y > MAX_OUTPUTS {
            return Err(Error::TooManyOutputs {
                n_y,
                max: MAX_OUTPUTS,
            });
        }
        let n_u = u_ref.len();
        if p.len() != n_u * n_u {
            return Err(Error::DimensionMismatch {
                field: "p",
                expected: n_u * n_u,
                found: p.len(),
            });
        }
        check_weight(&q, n_y, "q")?;
        check_weight(&p, n_u, "p")?;
        if let Some(index) = u_ref.iter().position(|v| !v.is_finite()) {
            return Err(Error::NonFinite {
                field: "u_ref",
                index,
            });
        }
        if horizon == 0 {
            return Err(Error::ZeroHorizon);
        }
        let reference_len = crate::setting::check::value_count(
            "horizon",
            horizon,
            "q",
            n_y,
            "horizon * n_y reference values exceed the address space",
        )?;
        Ok(Self {
            output,
            n_y,
            q,
            p,
            u_ref,
            q_terminal: None,
            reference: vec![0.0; reference_len],
            horizon,
        })
    }

    /// Adds a terminal weight `q_terminal` (`n_y x n_y`) on `y(x_N) - r_{N-1}`.
    pub fn with_terminal(mut self, q_terminal: Vec<f64>) -> Result<Self> {
        if q_terminal.len() != self.n_y * self.n_y {
            return Err(Error::DimensionMismatch {
                field: "q_terminal",
                expected: self.n_y * self.n_y,
                found: q_terminal.len(),
            });
        }
        check_weight(&q_terminal, self.n_y, "q_terminal")?;
        self.q_terminal = Some(q_terminal);
        Ok(self)
    }

    /// Output dimension `n_y`.
    pub fn output_dim(&self) -> usize {
        self.n_y
    }

    /// The reference, `horizon x n_y` row-major.
    pub fn reference(&self) -> &[f64] {
        &self.reference
    }

    /// The reference, mutable: row `k` is the target of `y(x_{k+1})`.
    pub fn reference_mut(&mut self) -> &mut [f64] {
        &mut self.reference
    }

    /// The neutral input `u_ref`.
    pub fn input_reference(&self) -> &[f64] {
        &self.u_ref
    }

    /// `||y(x) - r_row||^2_W`, with `y` written to a stack buffer of `N >= n_y` elements (a
    /// small `N` keeps the buffer's initialisation cheap in the common low-dimensional case).
    fn tracking_term<S, const N: usize>(&self, w: &[f64], state: &S, k: usize) -> f64
    where
        F: OutputMap<S>,
    {
        let n_y = self.n_y;
        let mut buf = [0.0; N];
        let e = &mut buf[..n_y];
        self.output.output(state, e);
        let row = k.min(self.horizon - 1);
        for (e, r) in e
            .iter_mut()
            .zip(&self.reference[row * n_y..(row + 1) * n_y])
        {
            *e -= r;
        }
        quadratic_form(w, e)
    }

    #[inline]
    fn tracking<S>(&self, w: &[f64], state: &S, k: usize) -> f64
    where
        F: OutputMap<S>,
    {
        match self.n_y {
            1 => {
                let mut y = [0.0];
                self.output.output(state, &mut y);
                let e = y[0] - self.reference[k.min(self.horizon - 1)];
                w[0] * e * e
            }
            2..=4 => self.tracking_term::<S, 4>(w, state, k),
            _ => self.tracking_term::<S, MAX_OUTPUTS>(w, state, k),
        }
    }
}

impl<S, F> Cost<S> for QuadraticTracking<F>
where
    F: OutputMap<S>,
{
    #[inline]
    fn stage(&self, next_state: &S, control: &[f64], k: usize, _forecast: &Forecast) -> f64 {
        let tracking = self.tracking(&self.q, next_state, k);
        let n_u = self.u_ref.len();
        let input = if n_u == 1 {
            let du = control[0] - self.u_ref[0];
            self.p[0] * du * du
        } else {
            let mut acc = 0.0;
            for i in 0..n_u {
                let di = control[i] - self.u_ref[i];
                for j in 0..n_u {
                    acc += di * self.p[i * n_u + j] * (control[j] - self.u_ref[j]);
                }
            }
            acc
        };
        tracking + input
    }

    /// The scalar case (`n_y = n_u = 1`) reads the weights and the reference row once per batch;
    /// the values are those of [`Cost::stage`], bit for bit.
    fn add_stage_batch(
        &self,
        next_states: &[S],
        controls: &[f64],
        k: usize,
        forecast: &Forecast,
        costs: &mut [f64],
    ) {
        if self.n_y == 1 && self.u_ref.len() == 1 {
            let (q, p, u_ref) = (self.q[0], self.p[0], self.u_ref[0]);
            let r = self.reference[k.min(self.horizon - 1)];
            for ((cost, state), &u) in costs.iter_mut().zip(next_states).zip(controls) {
                let mut y = [0.0];
                self.output.output(state, &mut y);
                let e = y[0] - r;
                let du = u - u_ref;
                *cost += q * e * e + p * du * du;
            }
            return;
        }
        let n_u = self.u_ref.len();
        for ((cost, state), control) in costs
            .iter_mut()
            .zip(next_states)
            .zip(controls.chunks_exact(n_u))
        {
            *cost += self.stage(state, control, k, forecast);
        }
    }

    fn terminal(&self, final_state: &S, _forecast: &Forecast) -> f64 {
        match &self.q_terminal {
            None => 0.0,
            Some(qt) => self.tracking(qt, final_state, self.horizon - 1),
        }
    }
    /// The length of `u_ref`.
    fn control_dim(&self) -> Option<usize> {
        Some(self.u_ref.len())
    }

    /// The number of reference rows.
    fn horizon(&self) -> Option<usize> {
        Some(self.horizon)
    }

    fn input_reference(&self) -> Option<&[f64]> {
        Some(&self.u_ref)
    }
}

/// `e^T W e` for a row-major square `W`.
fn quadratic_form(w: &[f64], e: &[f64]) -> f64 {
    let n = e.len();
    if n == 1 {
        // The common scalar case, without loop overhead.
        return w[0] * e[0] * e[0];
    }
    let mut acc = 0.0;
    for i in 0..n {
        let mut row = 0.0;
        for j in 0..n {
            row += w[i * n + j] * e[j];
        }
        acc += e[i] * row;
    }
    acc
}

fn square_dim(w: &[f64], field: &'static str) -> Result<usize> {
    let n = (w.len() as f64).sqrt().round() as usize;
    if n * n != w.len() || n == 0 {
        return Err(Error::NotSquare {
            field,
            len: w.len(),
        });
    }
    Ok(n)
}

fn check_weight(w: &[f64], n: usize, field: &'static str) -> Result<()> {
    if let Some(index) = w.iter().position(|v| !v.is_finite()) {
        return Err(Error::NonFinite { field, index });
    }
    for i in 0..n {
        if w[i * n + i] < 0.0 {
            return Err(Error::NegativeWeight { field, index: i });
        }
        for j in 0..i {
            if w[i * n + j] != w[j * n + i] {
                return Err(Error::NotSymmetric {
                    field,
                    row: i,
                    col: j,
                });
            }
        }
    }
    Ok(())
}
