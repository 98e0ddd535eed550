//! [`NarxDynamics`]: sampo-core [`Dynamics`] built from any [`Regressor`] over a
//! [`FeatureSpec`]. The state is a set of lag buffers ([`NarxState`]).
//!
//! # Horizon convention
//! At horizon step `k` (`0..N` within a control step) the state holds `y(k)`, `y(k-1)`, ...,
//! the past inputs `u(k-1)`, ... and the past exogenous values `e(k-1)`, .... The control is
//! `u(k)`; exogenous values at offset `o >= 0` come from the [`Forecast`]: `e(k+o)` is
//! `forecast.row(k + o)` (row 0 holds the current, measured value), so a horizon of `N` steps
//! reads `N + max(o)` rows ([`NarxDynamics::forecast_rows_needed`], which the controller checks
//! through [`Dynamics::forecast_rows_needed`]). Stepped directly with fewer rows, the model
//! reads the forecast's last row in place of the missing ones; a forecast with too few columns
//! gives NaN features (the sample's cost becomes non-finite and the optimizer gives it weight
//! 0). Check a forecast once with [`NarxDynamics::check_forecast`].
//!
//! # Batched step
//! [`Dynamics::step_batch_with_scratch`] writes the feature rows of all samples into one buffer
//! and makes a single [`Regressor::predict_batch_with_scratch`] call. The buffers live in the
//! caller's [`Scratch`] (the optimizer keeps one per batch), with a nested scratch for the
//! regressor: no lock, and no allocation per step once they have grown. [`Dynamics::step_batch`]
//! without scratch makes a fresh one per call (it allocates; fine outside hot loops).

use crate::cost::OutputMap;
use crate::dynamics::{Dynamics, Forecast};
use crate::learned::error::{LearnedError, LearnedResult};
use crate::learned::features::{FeatureSpec, Recording, Signal, Target, check_finite_fields};
use crate::learned::regressor::Regressor;
use crate::scratch::Scratch;

/// Where one feature comes from when stepping a [`NarxState`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Source {
    /// `y(k - lag)`: `outputs[lag]`.
    Output(usize),
    /// `u(k)` of channel `ch`: the control being applied.
    InputNow(usize),
    /// `u(k - 1 - index)` of a channel: `inputs[offset]` (channel base included).
    InputPast(usize),
    /// `e(k - 1 - index)` of a channel: `exogenous[offset]` (channel base included).
    ExogenousPast(usize),
    /// `e(k + ahead)` of channel `ch`, from the forecast.
    Forecast { ch: usize, ahead: usize },
}

/// The lag buffers of a NARX model, newest first.
///
/// Made by [`NarxDynamics::constant_state`] or [`NarxDynamics::state_from_recording`] and
/// advanced by [`NarxDynamics::observe`] and the steps; a state belongs to the model that made it
/// (stepped by a model with another spec it yields NaN outputs). `clone_from` reuses the buffers,
/// so resetting a sample's state allocates nothing.
#[derive(Debug, PartialEq)]
pub struct NarxState {
    /// `y(k), y(k-1), ...`.
    outputs: Vec<f64>,
    /// Per input channel, `u(k-1), u(k-2), ...` (`input_len` values each).
    inputs: Vec<f64>,
    /// Per exogenous channel, `e(k-1), e(k-2), ...` (`exogenous_len` values each).
    exogenous: Vec<f64>,
}

impl Clone for NarxState {
    fn clone(&self) -> Self {
        Self {
            outputs: self.outputs.clone(),
            inputs: self.inputs.clone(),
            exogenous: self.exogenous.clone(),
        }
    }

    fn clone_from(&mut self, source: &Self) {
        self.outputs.clone_from(&source.outputs);
        self.inputs.clone_from(&source.inputs);
        self.exogenous.clone_from(&source.exogenous);
    }
}

impl NarxState {
    /// The current output `y(k)`.
    #[inline]
    pub fn output(&self) -> f64 {
        self.outputs.first().copied().unwrap_or(f64::NAN)
    }

    /// Adds `delta` to the current output `y(k)` (a correction of the prediction, e.g. by
    /// [`compensation`](crate::compensation); the next step sees the corrected value).
    #[inline]
    pub fn add_to_output(&mut self, delta: f64) {
        if let Some(y) = self.outputs.first_mut() {
            *y += delta;
        }
    }

    /// The output history `y(k), y(k-1), ...` (at least one value).
    pub fn outputs(&self) -> &[f64] {
        &self.outputs
    }

    /// The past inputs, per channel `u(k-1), u(k-2), ...`, channels one after another.
    pub fn past_inputs(&self) -> &[f64] {
        &self.inputs
    }

    /// The past exogenous values, per channel `e(k-1), e(k-2), ...`, channels one after another.
    pub fn past_exogenous(&self) -> &[f64] {
        &self.exogenous
    }
}

/// The output map `y = y(k)` of a [`NarxState`] (its current output), as a named type: a
/// [`QuadraticTracking<NarxOutput>`](crate::QuadraticTracking) tracks the model's output
/// without an indirect call per sample (see [`OutputMap`]).
///
/// ```
/// use sampo_core::learned::{FeatureSpec, LinearModel, NarxDynamics, NarxOutput, Signal, Target};
/// use sampo_core::{Cost, Forecast, QuadraticTracking};
///
/// let spec = FeatureSpec {
///     output: Signal::lags("y", 1),
///     inputs: vec![Signal::lags("u", 1)],
///     exogenous: vec![],
///     target: Target::Absolute,
/// };
/// let model = LinearModel::new(vec![0.9, 0.1], 0.0, vec![], vec![]).unwrap();
/// let narx = NarxDynamics::new(spec, model).unwrap();
/// let state = narx.constant_state(2.0, &[0.0], &[]).unwrap();
/// // Track y -> 0 with Q = 1, no input weight.
/// let cost = QuadraticTracking::new(NarxOutput, vec![1.0], vec![0.0], vec![0.0], 4).unwrap();
/// assert_eq!(cost.stage(&state, &[0.0], 0, &Forecast::none()), 4.0);
/// ```
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct NarxOutput;

impl OutputMap<NarxState> for NarxOutput {
    #[inline]
    fn output(&self, state: &NarxState, y: &mut [f64]) {
        if let Some(y) = y.first_mut() {
            *y = state.output();
        }
    }
}

/// Shifts each channel's newest-first buffer by one and writes the new value at the front.
///
/// An element loop rather than `copy_within`: the buffers hold a few lags, and a `memmove` call
/// per buffer and sample cost more than the shift (measured with callgrind on the control-step
/// bench).
#[inline]
fn push_channels(buffer: &mut [f64], len: usize, values: impl Iterator<Item = f64>) {
    if len == 0 {
        return;
    }
    for (channel, value) in buffer.chunks_exact_mut(len).zip(values) {
        for i in (1..channel.len()).rev() {
            channel[i] = channel[i - 1];
        }
        channel[0] = value;
    }
}

/// A state holding a [`NarxState`]: the plain one, or a wrapper's (e.g. an
/// [`IntegratedState`](crate::learned::IntegratedState)), so both share the batched step.
pub(crate) trait LagState {
    /// The lag buffers.
    fn lags(&self) -> &NarxState;
    /// The lag buffers, to advance.
    fn lags_mut(&mut self) -> &mut NarxState;
}

impl LagState for NarxState {
    #[inline(always)]
    fn lags(&self) -> &NarxState {
        self
    }
    #[inline(always)]
    fn lags_mut(&mut self) -> &mut NarxState {
        self
    }
}

/// Buffers for one batched step, kept in the caller's [`Scratch`] (they grow to the largest
/// batch seen, then stay): the feature rows, the predictions, the exogenous values pushed into
/// every state, and a NaN-padded copy of the controls when the caller passed too few.
#[derive(Debug, Default)]
struct RowBuffers {
    rows: Vec<f64>,
    predictions: Vec<f64>,
    exogenous: Vec<f64>,
    padded_controls: Vec<f64>,
}

/// A learned model `y(k+1) = f(features(k))` (or `y(k) + f(...)` for an increment target) as
/// sampo-core [`Dynamics`].
///
/// # Example
/// ```
/// use sampo_core::learned::{FeatureSpec, LinearModel, NarxDynamics, Signal, Target};
/// use sampo_core::{Dynamics, Forecast};
///
/// // y(k+1) = 0.9 y(k) + 0.1 u(k)
/// let spec = FeatureSpec {
///     output: Signal::lags("y", 1),
///     inputs: vec![Signal::lags("u", 1)],
///     exogenous: vec![],
///     target: Target::Absolute,
/// };
/// let model = LinearModel::new(vec![0.9, 0.1], 0.0, vec![], vec![]).unwrap();
/// let narx = NarxDynamics::new(spec, model).unwrap();
/// let mut state = narx.constant_state(1.0, &[0.0], &[]).unwrap();
/// narx.step(&mut state, &[1.0], 0, &Forecast::none());
/// assert!((state.output() - 1.0).abs() < 1e-12);
/// ```
#[derive(Clone, Debug)]
pub struct NarxDynamics<R> {
    spec: FeatureSpec,
    names: Vec<String>,
    plan: Vec<Source>,
    output_len: usize,
    input_len: usize,
    exogenous_len: usize,
    /// `spec.num_inputs()` and `spec.num_exogenous()`, read on every step.
    n_u: usize,
    n_e: usize,
    regressor: R,
}

fn past_len(signals: &[Signal]) -> usize {
    signals
        .iter()
        .flat_map(|s| s.offsets.iter())
        .map(|&o| (-o).max(0) as usize)
        .max()
        .unwrap_or(0)
}

impl<R: Regressor> NarxDynamics<R> {
    /// NARX dynamics over `spec` (validated) with a regressor taking `spec.num_features()`
    /// features.
    pub fn new(spec: FeatureSpec, regressor: R) -> LearnedResult<Self> {
        Self::with_extra_features(spec, regressor, 0)
    }

    /// [`NarxDynamics::new`] for a regressor whose rows hold `extra` features after the spec's
    /// (written by a wrapper such as [`IntegratedNarx`](crate::learned::IntegratedNarx)).
    pub(crate) fn with_extra_features(
        spec: FeatureSpec,
        regressor: R,
        extra: usize,
    ) -> LearnedResult<Self> {
        let names = spec.feature_names()?;
        if regressor.num_features() != names.len() + extra {
            return Err(LearnedError::FeatureCountMismatch {
                regressor: regressor.num_features(),
                spec: names.len() + extra,
            });
        }
        let output_len = past_len(std::slice::from_ref(&spec.output)) + 1;
        let input_len = past_len(&spec.inputs);
        let exogenous_len = past_len(&spec.exogenous);
        let mut plan = Vec::with_capacity(names.len());
        for &o in &spec.output.offsets {
            plan.push(Source::Output((-o) as usize));
        }
        for (ch, input) in spec.inputs.iter().enumerate() {
            for &o in &input.offsets {
                plan.push(if o == 0 {
                    Source::InputNow(ch)
                } else {
                    Source::InputPast(ch * input_len + (-o - 1) as usize)
                });
            }
        }
        for (ch, exo) in spec.exogenous.iter().enumerate() {
            for &o in &exo.offsets {
                plan.push(if o < 0 {
                    Source::ExogenousPast(ch * exogenous_len + (-o - 1) as usize)
                } else {
                    Source::Forecast {
                        ch,
                        ahead: o as usize,
                    }
                });
            }
        }
        Ok(Self {
            n_u: spec.num_inputs(),
            n_e: spec.num_exogenous(),
            spec,
            names,
            plan,
            output_len,
            input_len,
            exogenous_len,
            regressor,
        })
    }

    /// The feature spec.
    pub fn spec(&self) -> &FeatureSpec {
        &self.spec
    }

    /// The regressor.
    pub fn regressor(&self) -> &R {
        &self.regressor
    }

    /// The feature names, in row order.
    pub fn feature_names(&self) -> &[String] {
        &self.names
    }

    /// Number of features per row.
    pub fn num_features(&self) -> usize {
        self.names.len()
    }

    /// Forecast rows a horizon of `horizon` steps reads: `horizon` plus the largest exogenous
    /// forecast offset (0 without exogenous signals).
    pub fn forecast_rows_needed(&self, horizon: usize) -> usize {
        if self.spec.exogenous.is_empty() {
            return 0;
        }
        let ahead = self
            .spec
            .exogenous
            .iter()
            .flat_map(|s| s.offsets.iter())
            .map(|&o| o.max(0) as usize)
            .max()
            .unwrap_or(0);
        // Saturating: a huge horizon asks for more rows than any recording has, not for few.
        horizon.saturating_add(ahead)
    }

    /// Checks that `forecast` has one column per exogenous signal and at least
    /// [`forecast_rows_needed(horizon)`](Self::forecast_rows_needed) rows.
    pub fn check_forecast(&self, forecast: &Forecast, horizon: usize) -> LearnedResult<()> {
        let n_e = self.spec.num_exogenous();
        if n_e == 0 {
            return Ok(());
        }
        if forecast.n_exo() != n_e {
            return Err(LearnedError::DimensionMismatch {
                field: "forecast columns",
                expected: n_e,
                found: forecast.n_exo(),
            });
        }
        let rows = self.forecast_rows_needed(horizon);
        if forecast.horizon() < rows {
            return Err(LearnedError::DimensionMismatch {
                field: "forecast rows",
                expected: rows,
                found: forecast.horizon(),
            });
        }
        Ok(())
    }

    /// A steady-state history: every past output equal to `output`, every past input to
    /// `inputs` (`n_u` values) and every past exogenous value to `exogenous` (`n_e` values).
    pub fn constant_state(
        &self,
        output: f64,
        inputs: &[f64],
        exogenous: &[f64],
    ) -> LearnedResult<NarxState> {
        self.check_measurement(inputs, exogenous, output)?;
        Ok(NarxState {
            outputs: vec![output; self.output_len],
            inputs: inputs
                .iter()
                .flat_map(|&u| std::iter::repeat_n(u, self.input_len))
                .collect(),
            exogenous: exogenous
                .iter()
                .flat_map(|&e| std::iter::repeat_n(e, self.exogenous_len))
                .collect(),
        })
    }

    /// The state at time `t` of a recording: `y(t), y(t-1), ...`, `u(t-1), ...`, `e(t-1), ...`.
    /// Needs `spec.history_len() <= t < T`.
    pub fn state_from_recording(
        &self,
        recording: &Recording<'_>,
        t: usize,
    ) -> LearnedResult<NarxState> {
        recording.validate(&self.spec)?;
        let min = self.spec.history_len();
        if t < min || t >= recording.len() {
            return Err(LearnedError::TimeOutOfRange {
                t,
                min,
                max: recording.len().saturating_sub(1),
            });
        }
        let n_u = self.spec.num_inputs();
        let n_e = self.spec.num_exogenous();
        let outputs = (0..self.output_len)
            .map(|lag| recording.outputs[t - lag])
            .collect();
        let inputs = (0..n_u)
            .flat_map(|ch| (0..self.input_len).map(move |i| (ch, i)))
            .map(|(ch, i)| recording.inputs[(t - 1 - i) * n_u + ch])
            .collect();
        let exogenous = (0..n_e)
            .flat_map(|ch| (0..self.exogenous_len).map(move |i| (ch, i)))
            .map(|(ch, i)| recording.exogenous[(t - 1 - i) * n_e + ch])
            .collect();
        Ok(NarxState {
            outputs,
            inputs,
            exogenous,
        })
    }

    /// Advances `state` with measurements instead of predictions: the input `inputs` applied at
    /// time `k`, the exogenous values `exogenous` measured at `k`, and the resulting output
    /// `y(k+1) = output`. Call it once per real control step to keep the model's history in sync
    /// with the plant. A state made by a model with another spec is rejected.
    pub fn observe(
        &self,
        state: &mut NarxState,
        inputs: &[f64],
        exogenous: &[f64],
        output: f64,
    ) -> LearnedResult<()> {
        self.check_measurement(inputs, exogenous, output)?;
        if !self.owns(state) {
            return Err(LearnedError::DimensionMismatch {
                field: "state outputs",
                expected: self.output_len,
                found: state.outputs.len(),
            });
        }
        self.push(state, inputs, exogenous.iter().copied(), output);
        Ok(())
    }

    fn check_measurement(
        &self,
        inputs: &[f64],
        exogenous: &[f64],
        output: f64,
    ) -> LearnedResult<()> {
        let checks: [(&'static str, &[f64], usize); 3] = [
            ("inputs", inputs, self.spec.num_inputs()),
            ("exogenous", exogenous, self.spec.num_exogenous()),
            ("output", std::slice::from_ref(&output), 1),
        ];
        check_finite_fields(&checks)
    }

    /// Writes the feature row of `state` under `control` at horizon step `k` into `row`
    /// (`num_features()` values).
    pub fn write_features(
        &self,
        state: &NarxState,
        control: &[f64],
        k: usize,
        forecast: &Forecast,
        row: &mut [f64],
    ) {
        // `get` rather than indexing: a state made by another model gives NaN features (an
        // invalid sample), never a panic.
        let at = |values: &[f64], i: usize| values.get(i).copied().unwrap_or(f64::NAN);
        for (value, source) in row.iter_mut().zip(&self.plan) {
            *value = match *source {
                Source::Output(lag) => at(&state.outputs, lag),
                Source::InputNow(ch) => at(control, ch),
                Source::InputPast(i) => at(&state.inputs, i),
                Source::ExogenousPast(i) => at(&state.exogenous, i),
                Source::Forecast { ch, ahead } => forecast_value(forecast, k + ahead, ch),
            };
        }
    }

    /// Applies a prediction: the next output, and the shift of every lag buffer.
    #[inline]
    pub(crate) fn apply(
        &self,
        state: &mut NarxState,
        control: &[f64],
        k: usize,
        forecast: &Forecast,
        prediction: f64,
    ) {
        let exogenous = (0..self.n_e).map(|ch| forecast_value(forecast, k, ch));
        self.apply_with(state, control, exogenous, prediction);
    }

    /// [`apply`](Self::apply) with the exogenous values `e(k)` given.
    #[inline]
    fn apply_with(
        &self,
        state: &mut NarxState,
        control: &[f64],
        exogenous: impl Iterator<Item = f64>,
        prediction: f64,
    ) {
        if !self.owns(state) {
            // A state of another model: mark it invalid rather than shifting mismatched buffers.
            state.outputs.fill(f64::NAN);
            return;
        }
        let next = match self.spec.target {
            Target::Absolute => prediction,
            Target::Increment => state.outputs.first().copied().unwrap_or(f64::NAN) + prediction,
        };
        self.push(state, control, exogenous, next);
    }

    /// Whether `state` has this model's buffer sizes.
    #[inline]
    fn owns(&self, state: &NarxState) -> bool {
        state.outputs.len() == self.output_len
            && state.inputs.len() == self.n_u * self.input_len
            && state.exogenous.len() == self.n_e * self.exogenous_len
    }

    #[inline]
    fn push(
        &self,
        state: &mut NarxState,
        control: &[f64],
        exogenous: impl Iterator<Item = f64>,
        output: f64,
    ) {
        push_channels(&mut state.outputs, self.output_len, std::iter::once(output));
        push_channels(&mut state.inputs, self.input_len, control.iter().copied());
        push_channels(&mut state.exogenous, self.exogenous_len, exogenous);
    }

    /// Writes the spec's features of every state into `rows` (row-major, `width` values per
    /// row, the spec's features first), one feature at a time: the source of a feature is
    /// matched once per batch, not once per sample. `controls` holds `n_u` values per state.
    fn write_columns<S: LagState>(
        &self,
        states: &[S],
        controls: &[f64],
        k: usize,
        forecast: &Forecast,
        rows: &mut [f64],
        width: usize,
    ) {
        // `get` rather than indexing: a state made by another model gives NaN features (an
        // invalid sample), never a panic.
        let at = |values: &[f64], i: usize| values.get(i).copied().unwrap_or(f64::NAN);
        let n_u = self.n_u.max(1);
        for (j, &source) in self.plan.iter().enumerate() {
            let column = rows.chunks_exact_mut(width).map(|row| &mut row[j]);
            match source {
                Source::Output(lag) => {
                    for (x, state) in column.zip(states) {
                        *x = at(&state.lags().outputs, lag);
                    }
                }
                Source::InputNow(ch) => {
                    for (x, control) in column.zip(controls.chunks_exact(n_u)) {
                        *x = at(control, ch);
                    }
                }
                Source::InputPast(i) => {
                    for (x, state) in column.zip(states) {
                        *x = at(&state.lags().inputs, i);
                    }
                }
                Source::ExogenousPast(i) => {
                    for (x, state) in column.zip(states) {
                        *x = at(&state.lags().exogenous, i);
                    }
                }
                Source::Forecast { ch, ahead } => {
                    let value = forecast_value(forecast, k + ahead, ch);
                    column.for_each(|x| *x = value);
                }
            }
        }
    }

    /// The batched step shared by this model and its wrappers: one
    /// `predict_batch_with_scratch` call for all samples on rows of `width` features (the
    /// spec's, then the ones `extra` writes into each row), then the lag buffers advance and
    /// `finish` updates whatever else a wrapper's state holds.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn step_batch_with<S: LagState>(
        &self,
        states: &mut [S],
        controls: &[f64],
        k: usize,
        forecast: &Forecast,
        scratch: &mut Scratch,
        width: usize,
        mut extra: impl FnMut(&S, &mut [f64]),
        mut finish: impl FnMut(&mut S),
    ) {
        let m = states.len();
        if m == 0 || width < self.plan.len() {
            return;
        }
        let n_u = self.n_u;
        let (buffers, parts) = scratch.parts::<RowBuffers>(1);
        let RowBuffers {
            rows,
            predictions,
            exogenous,
            padded_controls,
        } = buffers;
        // Samples without controls step under NaN inputs (invalid samples, never a panic).
        let controls = if controls.len() >= m * n_u {
            &controls[..m * n_u]
        } else {
            padded_controls.clear();
            padded_controls.extend_from_slice(controls);
            padded_controls.resize(m * n_u, f64::NAN);
            &padded_controls[..]
        };
        if rows.len() < m * width {
            rows.resize(m * width, 0.0);
        }
        if predictions.len() < m {
            predictions.resize(m, 0.0);
        }
        let rows = &mut rows[..m * width];
        let predictions = &mut predictions[..m];
        self.write_columns(states, controls, k, forecast, rows, width);
        if width > self.plan.len() {
            for (state, row) in states.iter().zip(rows.chunks_exact_mut(width)) {
                extra(state, row);
            }
        }
        self.regressor
            .predict_batch_with_scratch(rows, predictions, &mut parts[0]);
        exogenous.clear();
        exogenous.extend((0..self.n_e).map(|ch| forecast_value(forecast, k, ch)));
        for (s, (state, &p)) in states.iter_mut().zip(predictions.iter()).enumerate() {
            let control = &controls[s * n_u..(s + 1) * n_u];
            self.apply_with(state.lags_mut(), control, exogenous.iter().copied(), p);
            finish(state);
        }
    }
}

/// Runs `f` on a zeroed feature row of length `n` on the stack, for a single step of a common
/// small spec; `false` (and `f` not run) when `n` is too long, where the caller takes the batched
/// path with its heap buffers instead.
#[inline]
pub(crate) fn on_stack_row(n: usize, f: impl FnOnce(&mut [f64])) -> bool {
    const STACK_FEATURES: usize = 64;
    if n > STACK_FEATURES {
        return false;
    }
    let mut row = [0.0; STACK_FEATURES];
    f(&mut row[..n]);
    true
}

/// `e_ch` at forecast row `row`, clamped to the last row; NaN if the forecast lacks the column.
#[inline]
fn forecast_value(forecast: &Forecast, row: usize, ch: usize) -> f64 {
    if forecast.horizon() == 0 || ch >= forecast.n_exo() {
        return f64::NAN;
    }
    forecast.row(row.min(forecast.horizon() - 1))[ch]
}

impl<R: Regressor> Dynamics for NarxDynamics<R> {
    type State = NarxState;

    fn control_dim(&self) -> usize {
        self.spec.num_inputs()
    }

    /// The spec's exogenous signals: the controller rejects a forecast of another width.
    fn exogenous_dim(&self) -> Option<usize> {
        Some(self.spec.num_exogenous())
    }

    /// [`NarxDynamics::forecast_rows_needed`]: the horizon plus the largest forecast offset, so
    /// the controller rejects a forecast without the rows `e(k + o)` reads.
    fn forecast_rows_needed(&self, horizon: usize) -> usize {
        NarxDynamics::forecast_rows_needed(self, horizon)
    }

    /// Every lag in the state is finite (a tree ensemble maps a NaN lag to a finite
    /// prediction, so a NaN output would otherwise vanish from the next state).
    fn state_is_finite(&self, state: &NarxState) -> bool {
        state
            .outputs
            .iter()
            .chain(&state.inputs)
            .chain(&state.exogenous)
            .all(|v| v.is_finite())
    }

    fn step(&self, state: &mut NarxState, control: &[f64], k: usize, forecast: &Forecast) {
        let stepped = on_stack_row(self.num_features(), |row| {
            self.write_features(state, control, k, forecast, row);
            let p = self.regressor.predict_row(row);
            self.apply(state, control, k, forecast, p);
        });
        if !stepped {
            self.step_batch(std::slice::from_mut(state), control, k, forecast);
        }
    }

    /// One batched call with a fresh scratch (it allocates; the optimizer calls
    /// [`step_batch_with_scratch`](Dynamics::step_batch_with_scratch) instead).
    fn step_batch(
        &self,
        states: &mut [NarxState],
        controls: &[f64],
        k: usize,
        forecast: &Forecast,
    ) {
        self.step_batch_with_scratch(states, controls, k, forecast, &mut Scratch::new());
    }

    fn step_batch_with_scratch(
        &self,
        states: &mut [NarxState],
        controls: &[f64],
        k: usize,
        forecast: &Forecast,
        scratch: &mut Scratch,
    ) {
        let width = self.num_features();
        self.step_batch_with(
            states,
            controls,
            k,
            forecast,
            scratch,
            width,
            |_, _| {},
            |_| {},
        );
    }
}
