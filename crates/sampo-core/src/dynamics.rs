//! The model being controlled: [`Dynamics`] and the exogenous [`Forecast`] over the horizon.
//!
//! # Design
//! - The state is an associated type, so a model can keep whatever it needs: a physical state
//!   vector, or a NARX model's lagged outputs and inputs.
//! - [`Dynamics::step`] updates the state **in place**. A black-box model writes
//!   `*state = f(state, u)`; a model with buffers (lags) reuses them, so rollouts do not allocate.
//! - Exogenous inputs known over the horizon (e.g. a base-vibration forecast) are passed
//!   explicitly as a [`Forecast`] (a `horizon x n_exo` matrix) to every step, never hidden in
//!   mutable model state. The controller owns the forecast and the caller refreshes it before each
//!   control step; the same forecast is seen by every sample, whichever thread evaluates it.
//! - [`Dynamics::step_batch`] advances many samples by one horizon step. The provided version
//!   calls `step` per sample; models with a cheap batched evaluation (tree ensembles) override it
//!   to make one model call per horizon step for a whole batch of samples.

use crate::error::{Error, Result};
use crate::scratch::Scratch;

/// Exogenous inputs known over the prediction horizon: a `horizon x n_exo` matrix (row-major),
/// row `k` holding the values for horizon step `k` (e.g. the forecast base rate).
///
/// # Row convention (the one definition every producer and model follows)
/// Row `k` holds the exogenous values at horizon time `k`, i.e. `k` control steps after the
/// latest measurement: row 0 is the value at the measurement itself (measured or estimated
/// "now"), row 1 one step later, and so on. [`Dynamics::step`] at horizon step `k` (which
/// advances the state from time `k` to `k + 1` under `u(k)`) reads `row(k)`, the value at the
/// start of that step; a model that also wants the value at the end of the step reads
/// `row(k + 1)`, so over a horizon of `N` steps it needs `N + 1` rows. The NARX features of
/// [`learned`](crate::learned) (`e(k + o)` is `row(k + o)`) and the platform's vibration
/// forecast follow this convention.
///
/// A forecast with `n_exo == 0` (see [`Forecast::none`]) means "no exogenous inputs".
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Forecast {
    horizon: usize,
    n_exo: usize,
    values: Vec<f64>,
}

impl Forecast {
    /// A forecast without exogenous inputs (every row is empty).
    pub fn none() -> Self {
        Self::default()
    }

    /// A `horizon x n_exo` forecast filled with zeros.
    ///
    /// # Panics
    /// If `horizon * n_exo` values cannot be allocated (as `vec!` does); [`Forecast::from_rows`]
    /// returns that as an error.
    pub fn zeros(horizon: usize, n_exo: usize) -> Self {
        let len = horizon
            .checked_mul(n_exo)
            .expect("forecast size horizon * n_exo overflows usize");
        Self {
            horizon,
            n_exo,
            values: vec![0.0; len],
        }
    }

    /// A forecast from row-major values; `values.len()` must be `horizon * n_exo` and every value
    /// finite.
    ///
    /// # Errors
    /// [`Error::InvalidSetting`] on `horizon` (involving `n_exo`) when `horizon * n_exo` values
    /// cannot exist (the product overflows), [`Error::DimensionMismatch`] for another number
    /// of values, [`Error::NonFiniteForecast`] for a non-finite one.
    pub fn from_rows(horizon: usize, n_exo: usize, values: Vec<f64>) -> Result<Self> {
        let len = crate::setting::check::value_count(
            "horizon",
            horizon,
            "n_exo",
            n_exo,
            "horizon * n_exo values exceed the address space",
        )?;
        if values.len() != len {
            return Err(Error::DimensionMismatch {
                field: "forecast values",
                expected: len,
                found: values.len(),
            });
        }
        if let Some(index) = values.iter().position(|v| !v.is_finite()) {
            return Err(Error::NonFiniteForecast { index });
        }
        Ok(Self {
            horizon,
            n_exo,
            values,
        })
    }

    /// Number of horizon steps covered.
    pub fn horizon(&self) -> usize {
        self.horizon
    }

    /// Number of exogenous inputs per step.
    pub fn n_exo(&self) -> usize {
        self.n_exo
    }

    /// The exogenous inputs for horizon step `k`; empty when `n_exo == 0` or `k >= horizon`.
    pub fn row(&self, k: usize) -> &[f64] {
        if k < self.horizon {
            &self.values[k * self.n_exo..(k + 1) * self.n_exo]
        } else {
            &[]
        }
    }

    /// Mutable access to row `k`, for refreshing the forecast in place before a control step.
    ///
    /// # Panics
    /// If `k >= horizon` (a programming error, not user data).
    pub fn row_mut(&mut self, k: usize) -> &mut [f64] {
        assert!(
            k < self.horizon,
            "forecast row {k} out of 0..{}",
            self.horizon
        );
        &mut self.values[k * self.n_exo..(k + 1) * self.n_exo]
    }

    /// All values, row-major.
    pub fn as_slice(&self) -> &[f64] {
        &self.values
    }

    /// All values, row-major, mutable (to refresh in place without allocating).
    pub fn as_mut_slice(&mut self) -> &mut [f64] {
        &mut self.values
    }
}

/// A (black-box, possibly non-differentiable) discrete-time model `x_{k+1} = f(x_k, u_k, k, w)`
/// with exogenous inputs `w` from a [`Forecast`].
///
/// `k` is the horizon step (0-based, `0..N`) within the current control step.
///
/// # Contract
/// Only [`control_dim`](Dynamics::control_dim) and [`step`](Dynamics::step) are required. The
/// optimizer steps every sample through the same model from several threads at once (`&self`,
/// batches of at most [`McEmSettings::batch_size`](crate::McEmSettings::batch_size) samples),
/// so a step must be a function of its arguments (and of `&self`): results are then
/// bit-identical for any thread count and batch size. A state that goes non-finite is fine:
/// the sample is invalid if its cost is non-finite or [`state_is_finite`](Dynamics::state_is_finite)
/// says so, and an invalid sample never reaches the actuator.
///
/// # Example
/// ```
/// use sampo_core::{Dynamics, Forecast};
///
/// /// A double integrator with a sample time of 0.1 s.
/// struct DoubleIntegrator;
///
/// impl Dynamics for DoubleIntegrator {
///     type State = [f64; 2];
///     fn control_dim(&self) -> usize {
///         1
///     }
///     fn step(&self, x: &mut [f64; 2], u: &[f64], _k: usize, _forecast: &Forecast) {
///         let dt = 0.1;
///         *x = [x[0] + dt * x[1], x[1] + dt * u[0]];
///     }
/// }
///
/// let mut x = [0.0, 1.0];
/// DoubleIntegrator.step(&mut x, &[2.0], 0, &Forecast::none());
/// assert!((x[0] - 0.1).abs() < 1e-12 && (x[1] - 1.2).abs() < 1e-12);
/// ```
pub trait Dynamics: Send + Sync {
    /// The model state. For allocation-free rollouts, a state owning heap buffers should
    /// implement [`Clone::clone_from`] so that it reuses them (the optimizer resets every sample's
    /// state with `clone_from` at the start of each rollout).
    type State: Clone + Send + Sync;

    /// Number of control inputs `n_u`.
    fn control_dim(&self) -> usize;

    /// Number of exogenous inputs `n_exo` the model reads from each [`Forecast`] row, if it
    /// declares one (default `None`: not declared, any forecast width is accepted).
    ///
    /// When declared, the controller rejects a forecast of another width. Whether declared or
    /// not, a forecast with exogenous inputs (`n_exo > 0`) must have the rows the model reads
    /// ([`forecast_rows_needed`](Self::forecast_rows_needed)).
    fn exogenous_dim(&self) -> Option<usize> {
        None
    }

    /// Number of [`Forecast`] rows the model reads over a horizon of `horizon` steps: default
    /// `horizon` (step `k` reads row `k`). A model that also reads ahead (row `k + 1`, the value
    /// at the end of the step, as the NARX features `e(k + o)` with `o >= 1` do) returns more,
    /// e.g. `horizon + 1`: the controller then rejects a forecast with exogenous inputs and
    /// fewer rows ([`Error::ForecastTooShort`]) instead of
    /// letting the last steps read past its end ([`Forecast::row`] is empty there).
    fn forecast_rows_needed(&self, horizon: usize) -> usize {
        horizon
    }

    /// Advances `state` by one step under `control` (`control.len() == control_dim()`), at
    /// horizon step `k`, with the exogenous inputs `forecast.row(k)`.
    fn step(&self, state: &mut Self::State, control: &[f64], k: usize, forecast: &Forecast);

    /// Whether `state` is usable (typically: every component finite). The optimizer checks each
    /// sample's state after every horizon step and gives a sample that fails at any step no
    /// weight (it counts as invalid, like a sample with a non-finite cost).
    ///
    /// The default accepts every state, so only the cost's finiteness is checked. Override it
    /// when a state component can go non-finite without the cost noticing (a component the cost
    /// does not read, or a model that maps non-finite inputs to finite outputs, as tree
    /// ensembles do with missing values).
    fn state_is_finite(&self, state: &Self::State) -> bool {
        let _ = state;
        true
    }

    /// Advances every state of a batch by one horizon step. `controls` is row-major,
    /// `states.len() x control_dim()`: row `m` is the input of `states[m]`.
    ///
    /// The provided version calls [`Dynamics::step`] per sample; override it when one batched
    /// model call is cheaper. An override must give each sample the same result as `step`
    /// would, independently of the batch composition (results must not depend on how the
    /// optimizer splits samples into batches).
    fn step_batch(
        &self,
        states: &mut [Self::State],
        controls: &[f64],
        k: usize,
        forecast: &Forecast,
    ) {
        let n_u = self.control_dim();
        for (state, control) in states.iter_mut().zip(controls.chunks_exact(n_u.max(1))) {
            self.step(state, &control[..n_u], k, forecast);
        }
    }

    /// [`Dynamics::step_batch`] with caller-owned scratch memory: the optimizer passes one
    /// [`Scratch`] per batch (kept in its workspace), so a model that needs buffers for its
    /// batched call (e.g. the feature rows of a learned model) finds them there without a lock
    /// or an allocation. Same results as `step_batch`. The provided version ignores the scratch
    /// and calls `step_batch`: a model without scratch needs no code for it.
    fn step_batch_with_scratch(
        &self,
        states: &mut [Self::State],
        controls: &[f64],
        k: usize,
        forecast: &Forecast,
        scratch: &mut Scratch,
    ) {
        let _ = scratch;
        self.step_batch(states, controls, k, forecast);
    }
}

impl<D: Dynamics + ?Sized> Dynamics for &D {
    type State = D::State;
    fn control_dim(&self) -> usize {
        (**self).control_dim()
    }
    fn exogenous_dim(&self) -> Option<usize> {
        (**self).exogenous_dim()
    }
    fn forecast_rows_needed(&self, horizon: usize) -> usize {
        (**self).forecast_rows_needed(horizon)
    }
    fn step(&self, state: &mut Self::State, control: &[f64], k: usize, forecast: &Forecast) {
        (**self).step(state, control, k, forecast);
    }
    fn state_is_finite(&self, state: &Self::State) -> bool {
        (**self).state_is_finite(state)
    }
    fn step_batch(
        &self,
        states: &mut [Self::State],
        controls: &[f64],
        k: usize,
        forecast: &Forecast,
    ) {
        (**self).step_batch(states, controls, k, forecast);
    }
    fn step_batch_with_scratch(
        &self,
        states: &mut [Self::State],
        controls: &[f64],
        k: usize,
        forecast: &Forecast,
        scratch: &mut Scratch,
    ) {
        (**self).step_batch_with_scratch(states, controls, k, forecast, scratch);
    }
}
