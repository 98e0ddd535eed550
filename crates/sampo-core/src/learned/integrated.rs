//! [`IntegratedNarx`]: NARX dynamics whose state also carries the running integral of the
//! output, `I(k+1) = I(k) + dt * y(k+1)`, and whose feature row may hold derived features
//! (the integral, differences of features and the integral).
//!
//! The use: the regressor learns a rate (a gyro's angular rate, a flow) while the cost acts on
//! its integral (the angle, a level), and the physics depend on relative quantities (the angle
//! between two bodies, a rate relative to a moving base). The integral is measured (e.g. a
//! gyro-integrated angle) and set with each observation, then predicted along the horizon.
//!
//! The feature row is the [`FeatureSpec`]'s row followed by the [`DerivedFeature`]s, in order.
//! Training rows ([`IntegratedSpec::training_set`]) and model rows
//! ([`IntegratedNarx::write_features`]) compute the derived part with the same function, so a
//! model sees in closed loop exactly what it was trained on.
//!
//! # Example
//! ```
//! use sampo_core::learned::{
//!     DerivedFeature, FeatureSpec, IntegratedNarx, IntegratedRecording, IntegratedSpec,
//!     LinearParams, Operand, Recording, Signal, Target,
//! };
//! use sampo_core::{Dynamics, Forecast};
//!
//! // A rate v(t+1) = 0.9 v(t) + 0.1 u(t) - 0.05 x(t), x its integral (dt = 0.1).
//! let n = 300;
//! let u: Vec<f64> = (0..n).map(|t| ((t * 31 % 11) as f64 - 5.0) / 5.0).collect();
//! let (mut v, mut x) = (vec![0.0; n], vec![0.0; n]);
//! for t in 0..n - 1 {
//!     v[t + 1] = 0.9 * v[t] + 0.1 * u[t] - 0.05 * x[t];
//!     x[t + 1] = x[t] + 0.1 * v[t + 1];
//! }
//! let spec = IntegratedSpec {
//!     narx: FeatureSpec {
//!         output: Signal::lags("v", 1),
//!         inputs: vec![Signal::lags("u", 1)],
//!         exogenous: vec![],
//!         target: Target::Absolute,
//!     },
//!     derived: vec![DerivedFeature::new("x", Operand::Integral, None)],
//!     dt: 0.1,
//! };
//! let recording = IntegratedRecording {
//!     recording: Recording { outputs: &v, inputs: &u, exogenous: &[] },
//!     integral: &x,
//! };
//! let data = spec.training_set(&[recording]).unwrap();
//! let model = LinearParams::default().fit(&data.features, &data.targets).unwrap();
//! let narx = IntegratedNarx::new(spec, model).unwrap();
//!
//! let mut state = narx.state_from_recording(&recording, 100).unwrap();
//! narx.step(&mut state, &[u[100]], 0, &Forecast::none());
//! assert!((state.output() - v[101]).abs() < 1e-9);
//! assert!((state.integral - x[101]).abs() < 1e-9);
//! ```

use crate::dynamics::{Dynamics, Forecast};
use crate::learned::error::{LearnedError, LearnedResult};
use crate::learned::features::{
    FeatureMatrix, FeatureSpec, Recording, TrainingSet, build_training_set,
};
use crate::learned::narx::{LagState, NarxDynamics, NarxState, on_stack_row};
use crate::learned::regressor::Regressor;
use crate::scratch::Scratch;

/// One term of a [`DerivedFeature`].
#[derive(Clone, Debug, PartialEq)]
pub enum Operand {
    /// The integral `I(k)` carried by the state.
    Integral,
    /// A feature of the [`FeatureSpec`] by its name, e.g. `"v(k)"`, `"b(k+1)"`.
    Feature(String),
    /// A constant (finite), e.g. an operating point to subtract.
    Constant(f64),
}

/// A feature computed from the others: `plus - minus` (or `plus` alone).
#[derive(Clone, Debug, PartialEq)]
pub struct DerivedFeature {
    /// The feature name (ASCII letters, digits, `_`, `(`, `)`, `+`, `-`; a valid LightGBM
    /// feature name).
    pub name: String,
    /// The first term.
    pub plus: Operand,
    /// The term subtracted, if any.
    pub minus: Option<Operand>,
}

impl DerivedFeature {
    /// `plus - minus` (or `plus` for `None`) named `name`.
    pub fn new(name: impl Into<String>, plus: Operand, minus: Option<Operand>) -> Self {
        Self {
            name: name.into(),
            plus,
            minus,
        }
    }
}

/// A resolved [`Operand`]: the integral or a column of the spec's row.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Term {
    Integral,
    Column(usize),
    Constant(f64),
}

impl Term {
    #[inline]
    fn value(self, integral: f64, base: &[f64]) -> f64 {
        match self {
            Self::Integral => integral,
            Self::Column(j) => base.get(j).copied().unwrap_or(f64::NAN),
            Self::Constant(c) => c,
        }
    }
}

/// A derived feature resolved to terms: `plus - minus`.
type Plan = Vec<(Term, Option<Term>)>;

/// The layout of an [`IntegratedNarx`]: the NARX spec, the derived features and the
/// integration step.
#[derive(Clone, Debug, PartialEq)]
pub struct IntegratedSpec {
    /// The NARX part (output, inputs, exogenous signals, target).
    pub narx: FeatureSpec,
    /// Features appended after the NARX features, in order.
    pub derived: Vec<DerivedFeature>,
    /// The integration step `dt` of `I(k+1) = I(k) + dt * y(k+1)` (finite, `> 0`).
    pub dt: f64,
}

impl IntegratedSpec {
    /// Checks the NARX spec, `dt`, and that every derived feature has a valid new name and
    /// refers to features that exist.
    ///
    /// # Errors
    /// [`LearnedError`] naming the spec part at fault.
    pub fn validate(&self) -> LearnedResult<()> {
        self.resolve().map(|_| ())
    }

    /// Number of features a row holds (the NARX features plus the derived ones).
    pub fn num_features(&self) -> usize {
        self.narx.num_features() + self.derived.len()
    }

    /// The feature names in row order.
    ///
    /// # Errors
    /// From [`IntegratedSpec::validate`].
    pub fn feature_names(&self) -> LearnedResult<Vec<String>> {
        let (mut names, _) = self.resolve()?;
        names.extend(self.derived.iter().map(|d| d.name.clone()));
        Ok(names)
    }

    /// The NARX names and the resolved terms of each derived feature.
    fn resolve(&self) -> LearnedResult<(Vec<String>, Plan)> {
        let names = self.narx.feature_names()?;
        if !(self.dt.is_finite() && self.dt > 0.0) {
            return Err(LearnedError::InvalidIntegrationStep { dt: self.dt });
        }
        let resolve = |d: &DerivedFeature, operand: &Operand| match operand {
            Operand::Integral => Ok(Term::Integral),
            Operand::Constant(c) if c.is_finite() => Ok(Term::Constant(*c)),
            Operand::Constant(_) => Err(LearnedError::NonFinite {
                field: "derived constant",
                index: self
                    .derived
                    .iter()
                    .position(|p| p.name == d.name)
                    .unwrap_or(0),
            }),
            Operand::Feature(name) => names
                .iter()
                .position(|n| n == name)
                .map(Term::Column)
                .ok_or_else(|| LearnedError::UnknownFeature {
                    derived: d.name.clone(),
                    feature: name.clone(),
                }),
        };
        let mut plan = Vec::with_capacity(self.derived.len());
        for (i, d) in self.derived.iter().enumerate() {
            let valid = !d.name.is_empty()
                && d.name
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || "_()+-".contains(c));
            if !valid {
                return Err(LearnedError::InvalidSignalName {
                    name: d.name.clone(),
                });
            }
            if names.contains(&d.name) || self.derived[..i].iter().any(|p| p.name == d.name) {
                return Err(LearnedError::DuplicateSignalName {
                    name: d.name.clone(),
                });
            }
            let plus = resolve(d, &d.plus)?;
            let minus = d.minus.as_ref().map(|m| resolve(d, m)).transpose()?;
            plan.push((plus, minus));
        }
        Ok((names, plan))
    }

    /// The training matrix: [`build_training_set`] on the NARX part, each row extended by the
    /// derived features at its time (the integral from [`IntegratedRecording::integral`]).
    ///
    /// # Errors
    /// From [`IntegratedSpec::validate`], [`build_training_set`], or an integral of the wrong
    /// length or with a non-finite value.
    pub fn training_set(
        &self,
        recordings: &[IntegratedRecording<'_>],
    ) -> LearnedResult<TrainingSet> {
        let (_, plan) = self.resolve()?;
        for rec in recordings {
            rec.validate(self)?;
        }
        let plain: Vec<Recording<'_>> = recordings.iter().map(|r| r.recording).collect();
        let base = build_training_set(&self.narx, &plain)?;
        let n_base = base.features.num_features();
        let n = n_base + plan.len();
        let mut values = vec![0.0; base.targets.len() * n];
        for ((row, base_row), &(r, t)) in values
            .chunks_exact_mut(n)
            .zip(base.features.rows())
            .zip(&base.origins)
        {
            row[..n_base].copy_from_slice(base_row);
            write_derived(&plan, recordings[r].integral[t], row, n_base);
        }
        Ok(TrainingSet {
            features: FeatureMatrix::with_names(values, self.feature_names()?)?,
            targets: base.targets,
            origins: base.origins,
        })
    }
}

/// Writes the derived features into `row[n_base..]` from `row[..n_base]` and the integral: the
/// one function training rows and model rows share.
#[inline]
fn write_derived(plan: &[(Term, Option<Term>)], integral: f64, row: &mut [f64], n_base: usize) {
    let (base, derived) = row.split_at_mut(n_base);
    for (value, &(plus, minus)) in derived.iter_mut().zip(plan) {
        let minus = minus.map_or(0.0, |m| m.value(integral, base));
        *value = plus.value(integral, base) - minus;
    }
}

/// A recording plus the measured integral `I(t)` of its output (same length).
#[derive(Clone, Copy, Debug)]
pub struct IntegratedRecording<'a> {
    /// Outputs, inputs, exogenous signals.
    pub recording: Recording<'a>,
    /// `I(t)`, one value per sample.
    pub integral: &'a [f64],
}

impl IntegratedRecording<'_> {
    /// Checks the recording against `spec.narx` and the integral's length and values.
    ///
    /// # Errors
    /// [`LearnedError::DimensionMismatch`] or [`LearnedError::NonFinite`] naming the field.
    pub fn validate(&self, spec: &IntegratedSpec) -> LearnedResult<()> {
        self.recording.validate(&spec.narx)?;
        crate::learned::features::check_finite_fields(&[(
            "integral",
            self.integral,
            self.recording.len(),
        )])
    }
}

/// The state of an [`IntegratedNarx`]: the NARX lag buffers and the integral `I(k)`.
#[derive(Debug, PartialEq)]
pub struct IntegratedState {
    /// The lag buffers.
    pub narx: NarxState,
    /// The integral of the output `I(k)`.
    pub integral: f64,
}

impl Clone for IntegratedState {
    fn clone(&self) -> Self {
        Self {
            narx: self.narx.clone(),
            integral: self.integral,
        }
    }

    fn clone_from(&mut self, source: &Self) {
        self.narx.clone_from(&source.narx);
        self.integral = source.integral;
    }
}

impl LagState for IntegratedState {
    #[inline(always)]
    fn lags(&self) -> &NarxState {
        &self.narx
    }
    #[inline(always)]
    fn lags_mut(&mut self) -> &mut NarxState {
        &mut self.narx
    }
}

impl IntegratedState {
    /// The current output `y(k)`.
    #[inline]
    pub fn output(&self) -> f64 {
        self.narx.output()
    }
}

/// Open-loop prediction errors of a model on recordings ([`IntegratedNarx::rollout_errors`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RolloutErrors {
    /// RMSE of the one-step output prediction `y(t+1)`.
    pub one_step_output: f64,
    /// RMSE of the one-step integral `I(t+1)`.
    pub one_step_integral: f64,
    /// RMSE of the output after `horizon` open-loop steps.
    pub horizon_output: f64,
    /// RMSE of the integral after `horizon` open-loop steps.
    pub horizon_integral: f64,
    /// The horizon.
    pub horizon: usize,
    /// Start times scored.
    pub count: usize,
}

/// A NARX model with an integrated output as sampo-core [`Dynamics`]; see the module docs.
///
/// The forecast convention is [`NarxDynamics`]'s: exogenous offset `o >= 0` at horizon step
/// `k` reads `forecast.row(k + o)`, row 0 holding the current measured value.
#[derive(Clone, Debug)]
pub struct IntegratedNarx<R> {
    spec: IntegratedSpec,
    names: Vec<String>,
    plan: Plan,
    narx: NarxDynamics<R>,
}

impl<R: Regressor> IntegratedNarx<R> {
    /// The model over `spec` (validated) with a regressor taking `spec.num_features()`
    /// features.
    ///
    /// # Errors
    /// From [`IntegratedSpec::validate`], or [`LearnedError::FeatureCountMismatch`].
    pub fn new(spec: IntegratedSpec, regressor: R) -> LearnedResult<Self> {
        let (_, plan) = spec.resolve()?;
        let names = spec.feature_names()?;
        let narx = NarxDynamics::with_extra_features(spec.narx.clone(), regressor, plan.len())?;
        Ok(Self {
            spec,
            names,
            plan,
            narx,
        })
    }

    /// The spec.
    pub fn spec(&self) -> &IntegratedSpec {
        &self.spec
    }

    /// The regressor.
    pub fn regressor(&self) -> &R {
        self.narx.regressor()
    }

    /// The feature names, in row order.
    pub fn feature_names(&self) -> &[String] {
        &self.names
    }

    /// Number of features per row.
    pub fn num_features(&self) -> usize {
        self.names.len()
    }

    /// Forecast rows a horizon of `horizon` steps reads ([`NarxDynamics::forecast_rows_needed`]).
    pub fn forecast_rows_needed(&self, horizon: usize) -> usize {
        self.narx.forecast_rows_needed(horizon)
    }

    /// Checks a forecast's width and length for `horizon` ([`NarxDynamics::check_forecast`]).
    ///
    /// # Errors
    /// [`LearnedError::DimensionMismatch`].
    pub fn check_forecast(&self, forecast: &Forecast, horizon: usize) -> LearnedResult<()> {
        self.narx.check_forecast(forecast, horizon)
    }

    /// A steady-state history ([`NarxDynamics::constant_state`]) with integral `integral`.
    ///
    /// # Errors
    /// A value of the wrong length or not finite.
    pub fn constant_state(
        &self,
        output: f64,
        inputs: &[f64],
        exogenous: &[f64],
        integral: f64,
    ) -> LearnedResult<IntegratedState> {
        check_integral(integral)?;
        Ok(IntegratedState {
            narx: self.narx.constant_state(output, inputs, exogenous)?,
            integral,
        })
    }

    /// The state at time `t` of a recording ([`NarxDynamics::state_from_recording`]) with the
    /// recorded integral `I(t)`.
    ///
    /// # Errors
    /// An invalid recording or `t` out of range.
    pub fn state_from_recording(
        &self,
        recording: &IntegratedRecording<'_>,
        t: usize,
    ) -> LearnedResult<IntegratedState> {
        recording.validate(&self.spec)?;
        Ok(IntegratedState {
            narx: self.narx.state_from_recording(&recording.recording, t)?,
            integral: recording.integral[t],
        })
    }

    /// Advances `state` with measurements ([`NarxDynamics::observe`]) and sets the measured
    /// integral `I(k+1) = integral`.
    ///
    /// # Errors
    /// A value of the wrong length or not finite, or a state of another model.
    pub fn observe(
        &self,
        state: &mut IntegratedState,
        inputs: &[f64],
        exogenous: &[f64],
        output: f64,
        integral: f64,
    ) -> LearnedResult<()> {
        check_integral(integral)?;
        self.narx
            .observe(&mut state.narx, inputs, exogenous, output)?;
        state.integral = integral;
        Ok(())
    }

    /// Writes the feature row of `state` under `control` at horizon step `k` into `row`
    /// (`num_features()` values): the NARX features, then the derived ones.
    pub fn write_features(
        &self,
        state: &IntegratedState,
        control: &[f64],
        k: usize,
        forecast: &Forecast,
        row: &mut [f64],
    ) {
        let n_base = self.names.len() - self.plan.len();
        if row.len() < self.names.len() {
            row.fill(f64::NAN);
            return;
        }
        self.narx
            .write_features(&state.narx, control, k, forecast, &mut row[..n_base]);
        write_derived(&self.plan, state.integral, row, n_base);
    }

    #[inline]
    fn apply(
        &self,
        state: &mut IntegratedState,
        control: &[f64],
        k: usize,
        forecast: &Forecast,
        prediction: f64,
    ) {
        self.narx
            .apply(&mut state.narx, control, k, forecast, prediction);
        state.integral += self.spec.dt * state.narx.output();
    }

    /// [`Dynamics::step_batch`] with caller-owned buffers: one batched regressor call for all
    /// samples; the rows live in `scratch` and the regressor gets a nested scratch of its own,
    /// so the hot path neither allocates (after the first call) nor locks.
    pub fn step_batch_in(
        &self,
        states: &mut [IntegratedState],
        controls: &[f64],
        k: usize,
        forecast: &Forecast,
        scratch: &mut Scratch,
    ) {
        let n_base = self.names.len() - self.plan.len();
        let dt = self.spec.dt;
        self.narx.step_batch_with(
            states,
            controls,
            k,
            forecast,
            scratch,
            self.num_features(),
            |state, row| write_derived(&self.plan, state.integral, row, n_base),
            |state| state.integral += dt * state.narx.output(),
        );
    }

    /// One-step and `horizon`-step open-loop errors of the output and the integral on
    /// `recordings`: from every time `t` with enough history and `horizon` recorded steps after
    /// it, the model runs on the recorded inputs with the recorded exogenous signals as the
    /// forecast (a perfect forecast, so the errors are the model's alone).
    ///
    /// # Errors
    /// An invalid recording, `horizon == 0`, or no start time in any recording
    /// ([`LearnedError::NoTrainingRows`]).
    pub fn rollout_errors(
        &self,
        recordings: &[IntegratedRecording<'_>],
        horizon: usize,
    ) -> LearnedResult<RolloutErrors> {
        if horizon == 0 {
            return Err(LearnedError::DimensionMismatch {
                field: "horizon",
                expected: 1,
                found: 0,
            });
        }
        let history = self.spec.narx.history_len();
        let rows = self.forecast_rows_needed(horizon);
        let n_e = self.spec.narx.num_exogenous();
        let n_u = self.spec.narx.num_inputs();
        let span = horizon.max(rows.saturating_sub(1));
        let mut sums = [0.0; 4];
        let mut count = 0usize;
        for rec in recordings {
            rec.validate(&self.spec)?;
            let r = &rec.recording;
            for t in history..r.len().saturating_sub(span) {
                let forecast = if n_e == 0 {
                    Forecast::none()
                } else {
                    let values = r.exogenous[t * n_e..(t + rows) * n_e].to_vec();
                    Forecast::from_rows(rows, n_e, values).map_err(|_| LearnedError::NonFinite {
                        field: "exogenous",
                        index: t * n_e,
                    })?
                };
                let mut state = self.state_from_recording(rec, t)?;
                for k in 0..horizon {
                    let u = &r.inputs[(t + k) * n_u..(t + k + 1) * n_u];
                    self.step(&mut state, u, k, &forecast);
                    if k == 0 {
                        sums[0] += (state.output() - r.outputs[t + 1]).powi(2);
                        sums[1] += (state.integral - rec.integral[t + 1]).powi(2);
                    }
                }
                sums[2] += (state.output() - r.outputs[t + horizon]).powi(2);
                sums[3] += (state.integral - rec.integral[t + horizon]).powi(2);
                count += 1;
            }
        }
        if count == 0 {
            return Err(LearnedError::NoTrainingRows {
                needed: history.saturating_add(span).saturating_add(1),
            });
        }
        let rmse = |s: f64| (s / count as f64).sqrt();
        Ok(RolloutErrors {
            one_step_output: rmse(sums[0]),
            one_step_integral: rmse(sums[1]),
            horizon_output: rmse(sums[2]),
            horizon_integral: rmse(sums[3]),
            horizon,
            count,
        })
    }
}

fn check_integral(integral: f64) -> LearnedResult<()> {
    if integral.is_finite() {
        Ok(())
    } else {
        Err(LearnedError::NonFinite {
            field: "integral",
            index: 0,
        })
    }
}

impl<R: Regressor> Dynamics for IntegratedNarx<R> {
    type State = IntegratedState;

    fn control_dim(&self) -> usize {
        self.spec.narx.num_inputs()
    }

    fn exogenous_dim(&self) -> Option<usize> {
        Some(self.spec.narx.num_exogenous())
    }

    /// [`NarxDynamics::forecast_rows_needed`]: the horizon plus the largest forecast offset.
    fn forecast_rows_needed(&self, horizon: usize) -> usize {
        IntegratedNarx::forecast_rows_needed(self, horizon)
    }

    fn state_is_finite(&self, state: &IntegratedState) -> bool {
        state.integral.is_finite() && self.narx.state_is_finite(&state.narx)
    }

    fn step(&self, state: &mut IntegratedState, control: &[f64], k: usize, forecast: &Forecast) {
        let stepped = on_stack_row(self.num_features(), |row| {
            self.write_features(state, control, k, forecast, row);
            let p = self.narx.regressor().predict_row(row);
            self.apply(state, control, k, forecast, p);
        });
        if !stepped {
            self.step_batch(std::slice::from_mut(state), control, k, forecast);
        }
    }

    fn step_batch(
        &self,
        states: &mut [IntegratedState],
        controls: &[f64],
        k: usize,
        forecast: &Forecast,
    ) {
        // Without a caller's scratch the buffers are made anew: the optimizer always passes one.
        self.step_batch_in(states, controls, k, forecast, &mut Scratch::new());
    }

    fn step_batch_with_scratch(
        &self,
        states: &mut [IntegratedState],
        controls: &[f64],
        k: usize,
        forecast: &Forecast,
        scratch: &mut Scratch,
    ) {
        self.step_batch_in(states, controls, k, forecast, scratch);
    }
}
