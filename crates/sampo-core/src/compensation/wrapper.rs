//! [`Compensated`]: any model with a correctable output ([`CorrectableOutput`]) wrapped with the
//! paper's compensation and/or the adaptive one, as sampo-core [`Dynamics`].
//!
//! After each model step (single or batched), the wrapper adds to the model's output:
//! - the paper's part: the residual distribution of the input's cluster at the current
//!   condition (set by [`Compensated::set_condition`]); its mean ([`PaperMode::Mean`]) or a
//!   draw ([`PaperMode::Sampled`]);
//! - the adaptive part: the [`AdaptiveCorrection`] of the residual features of the prediction,
//!   learnt from the errors fed to [`Compensated::observe`].
//!
//! # Sampled compensation and determinism
//! [`Dynamics`] does not tell a model which sample it steps, so the sampled mode draws from a
//! stream keyed by what identifies the sample: the seed, the horizon step, the sample's input
//! and the model's prediction (their bits, hashed). Two samples get the same draw only if they
//! apply the same input to the same predicted output; the draw does not depend on the thread,
//! the batch or the order in which samples are stepped, so results are bit-identical for any
//! thread count.
//!
//! A correction that would make a finite output non-finite is not applied.

use crate::compensation::adaptive::{
    AdaptiveCorrection, AdaptiveSettings, InputAffine, MAX_ADAPTIVE_FEATURES, ObserveStatus,
    ResidualFeatures,
};
use crate::compensation::error::{CompensationError, CompensationResult, check_finite};
use crate::compensation::paper::{ClusterResidual, PaperCompensation};
use crate::dynamics::{Dynamics, Forecast};
use crate::learned::{NarxDynamics, NarxState, Regressor};
use crate::rng::{SampleRng, splitmix64};
use crate::scratch::Scratch;

/// A model whose (scalar) output the compensation can read and correct.
///
/// A model whose state also carries quantities derived from the output (e.g. an integrated
/// angle beside the predicted rate) should correct those too in
/// [`CorrectableOutput::correct_output`], so that the rest of the rollout sees a consistent
/// state.
///
/// [`Compensated`] calls `correct_output` only with a finite, nonzero `delta` that keeps a
/// finite output finite (a non-finite output is left alone, for
/// [`Dynamics::state_is_finite`] to catch); both methods run in rollouts, from several
/// threads at once.
pub trait CorrectableOutput: Dynamics {
    /// The model's output in `state` (after a step: the prediction).
    fn output(&self, state: &Self::State) -> f64;

    /// Adds `delta` to the output in `state`, so that the next step sees the corrected value.
    fn correct_output(&self, state: &mut Self::State, delta: f64);
}

impl<D: CorrectableOutput + ?Sized> CorrectableOutput for &D {
    fn output(&self, state: &Self::State) -> f64 {
        (**self).output(state)
    }

    fn correct_output(&self, state: &mut Self::State, delta: f64) {
        (**self).correct_output(state, delta);
    }
}

impl<R: Regressor> CorrectableOutput for NarxDynamics<R> {
    fn output(&self, state: &NarxState) -> f64 {
        state.output()
    }

    fn correct_output(&self, state: &mut NarxState, delta: f64) {
        state.add_to_output(delta);
    }
}

/// A compensated model's output can be corrected again (e.g. by another wrapper).
impl<D: CorrectableOutput, F: ResidualFeatures<D::State>> CorrectableOutput for Compensated<D, F> {
    fn output(&self, state: &D::State) -> f64 {
        self.inner.output(state)
    }

    fn correct_output(&self, state: &mut D::State, delta: f64) {
        self.inner.correct_output(state, delta);
    }
}

/// How rollouts use the paper's residual distributions.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum PaperMode {
    /// Add the mean of the input's cluster (deterministic); the default.
    #[default]
    Mean,
    /// Add a draw from the cluster's Gaussian, from the sample's own stream (see the module
    /// docs), seeded by `seed`.
    Sampled {
        /// Seed of the draws.
        seed: u64,
    },
}

/// The paper's part of a [`Compensated`] model.
#[derive(Clone, Debug)]
struct PaperPart {
    model: PaperCompensation,
    mode: PaperMode,
    enabled: bool,
    /// Every cluster's distribution at the current condition.
    table: Vec<ClusterResidual>,
}

impl PaperPart {
    /// The mean of `u`'s cluster, and its deviation in sampled mode.
    #[inline]
    fn residual(&self, u: f64) -> ClusterResidual {
        self.table[self.model.clusters().assign(u)]
    }
}

/// The adaptive part of a [`Compensated`] model.
#[derive(Clone, Debug)]
struct AdaptivePart<F, S> {
    estimator: AdaptiveCorrection,
    features: F,
    /// The condition at the last reset.
    reference: Option<Vec<f64>>,
    /// A state reused by [`Compensated::observe`] (no allocation after the first call).
    scratch: Option<S>,
}

/// What [`Compensated::set_condition`] did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ConditionUpdate {
    /// The adaptive correction was reset (the condition moved beyond
    /// [`AdaptiveSettings::reset_tolerance`]).
    pub adaptive_reset: bool,
}

/// A model with the paper's and/or the adaptive compensation added to its output.
///
/// Build it with [`Compensated::new`], then [`Compensated::with_paper`] and/or
/// [`Compensated::with_adaptive`]; each part can be switched off and on. Online, each control
/// step: [`Compensated::set_condition`] with the current condition's features, and
/// [`Compensated::observe`] with the last step's measured output (reach the model inside a
/// controller through `RecedingHorizon::problem_mut().dynamics`).
#[derive(Clone, Debug)]
pub struct Compensated<D: Dynamics, F = InputAffine> {
    inner: D,
    channel: usize,
    paper: Option<PaperPart>,
    adaptive: Option<AdaptivePart<F, D::State>>,
}

impl<D: CorrectableOutput> Compensated<D> {
    /// `inner` without any compensation yet; `channel` is the input whose value selects the
    /// paper's cluster (the paper: the PWM).
    ///
    /// # Errors
    /// [`CompensationError::ChannelOutOfRange`].
    pub fn new(inner: D, channel: usize) -> CompensationResult<Self> {
        let control_dim = inner.control_dim();
        if channel >= control_dim {
            return Err(CompensationError::ChannelOutOfRange {
                channel,
                control_dim,
            });
        }
        Ok(Self {
            inner,
            channel,
            paper: None,
            adaptive: None,
        })
    }
}

impl<D: CorrectableOutput, F: ResidualFeatures<D::State>> Compensated<D, F> {
    /// Adds the paper's compensation, evaluated at the condition `condition` (its features).
    ///
    /// # Errors
    /// As [`PaperCompensation::evaluate`].
    pub fn with_paper(
        mut self,
        model: PaperCompensation,
        mode: PaperMode,
        condition: &[f64],
    ) -> CompensationResult<Self> {
        let mut table = vec![ClusterResidual::default(); model.num_clusters()];
        model.evaluate(condition, &mut table)?;
        self.paper = Some(PaperPart {
            model,
            mode,
            enabled: true,
            table,
        });
        Ok(self)
    }

    /// Adds the adaptive compensation over the residual features `features`.
    ///
    /// # Errors
    /// Invalid settings or a feature count outside `1..=MAX_ADAPTIVE_FEATURES`.
    pub fn with_adaptive<G: ResidualFeatures<D::State>>(
        self,
        settings: AdaptiveSettings,
        features: G,
    ) -> CompensationResult<Compensated<D, G>> {
        let estimator = AdaptiveCorrection::new(settings, features.dim())?;
        Ok(Compensated {
            inner: self.inner,
            channel: self.channel,
            paper: self.paper,
            adaptive: Some(AdaptivePart {
                estimator,
                features,
                reference: None,
                scratch: None,
            }),
        })
    }

    /// The wrapped model.
    pub fn inner(&self) -> &D {
        &self.inner
    }

    /// The wrapped model, mutable.
    pub fn inner_mut(&mut self) -> &mut D {
        &mut self.inner
    }

    /// The input channel that selects the paper's cluster.
    pub fn channel(&self) -> usize {
        self.channel
    }

    /// The paper's fitted compensation, if added.
    pub fn paper(&self) -> Option<&PaperCompensation> {
        self.paper.as_ref().map(|p| &p.model)
    }

    /// The residual distribution of every cluster at the current condition (empty without the
    /// paper's part).
    pub fn paper_table(&self) -> &[ClusterResidual] {
        self.paper.as_ref().map_or(&[], |p| &p.table)
    }

    /// The adaptive estimator, if added.
    pub fn adaptive(&self) -> Option<&AdaptiveCorrection> {
        self.adaptive.as_ref().map(|a| &a.estimator)
    }

    /// The adaptive estimator, mutable (to reset it or feed it features directly).
    pub fn adaptive_mut(&mut self) -> Option<&mut AdaptiveCorrection> {
        self.adaptive.as_mut().map(|a| &mut a.estimator)
    }

    /// Switches the paper's part on or off (no-op without it).
    pub fn set_paper_enabled(&mut self, enabled: bool) {
        if let Some(p) = &mut self.paper {
            p.enabled = enabled;
        }
    }

    /// Switches the adaptive part on or off (no-op without it).
    pub fn set_adaptive_enabled(&mut self, enabled: bool) {
        if let Some(a) = &mut self.adaptive {
            a.estimator.set_enabled(enabled);
        }
    }

    /// Sets the current condition: the paper's residual distributions are re-evaluated at
    /// `features`, and the adaptive correction is reset when any feature moved by more than
    /// its reset tolerance (relative) since the last reset. Allocates nothing after the first
    /// call.
    ///
    /// # Errors
    /// Non-finite features, or (with the paper's part) a feature count other than its
    /// training conditions'.
    pub fn set_condition(&mut self, features: &[f64]) -> CompensationResult<ConditionUpdate> {
        check_finite("condition features", None, features)?;
        if let Some(p) = &mut self.paper {
            p.model.evaluate(features, &mut p.table)?;
        }
        let mut update = ConditionUpdate::default();
        if let Some(a) = &mut self.adaptive {
            let tol = a.estimator.settings().reset_tolerance;
            let moved = match &a.reference {
                None => true,
                Some(r) => {
                    r.len() != features.len()
                        || r.iter()
                            .zip(features)
                            .any(|(&old, &new)| (new - old).abs() > tol * old.abs().max(1e-9))
                }
            };
            if moved {
                if a.reference.is_some() {
                    a.estimator.reset();
                    update.adaptive_reset = true;
                }
                let r = a.reference.get_or_insert_with(Vec::new);
                r.clear();
                r.extend_from_slice(features);
            }
        }
        Ok(update)
    }

    /// Feeds the adaptive correction one observed step: the model stepped from `before` under
    /// `control` (horizon step 0 of `forecast`) predicted an output, the plant produced
    /// `measured`; the error it learns is `measured` minus the prediction with the paper's
    /// mean compensation (so the adaptive part learns what the rest leaves).
    ///
    /// Returns `Disabled` without the adaptive part.
    ///
    /// # Errors
    /// A control of the wrong length.
    pub fn observe(
        &mut self,
        before: &D::State,
        control: &[f64],
        forecast: &Forecast,
        measured: f64,
    ) -> CompensationResult<ObserveStatus> {
        let n_u = self.inner.control_dim();
        if control.len() != n_u {
            return Err(CompensationError::DimensionMismatch {
                field: "control",
                expected: n_u,
                found: control.len(),
            });
        }
        let Some(a) = &mut self.adaptive else {
            return Ok(ObserveStatus::Disabled);
        };
        if !a.estimator.enabled() {
            return Ok(ObserveStatus::Disabled);
        }
        let scratch = match &mut a.scratch {
            Some(s) => {
                s.clone_from(before);
                s
            }
            None => a.scratch.insert(before.clone()),
        };
        self.inner.step(scratch, control, 0, forecast);
        let mut predicted = self.inner.output(scratch);
        if let Some(p) = self.paper.as_ref().filter(|p| p.enabled) {
            predicted += p.residual(control[self.channel]).mean;
        }
        let mut phi = [0.0; MAX_ADAPTIVE_FEATURES];
        let phi = &mut phi[..a.estimator.dim()];
        a.features.write(scratch, control, phi);
        a.estimator.observe(phi, measured - predicted)
    }

    /// Feeds the adaptive part's closed-loop trial the controller's cost of one step on which
    /// the correction could act (see [`crate::compensation::trial`]); no-op without it.
    pub fn score(&mut self, cost: f64) {
        if let Some(a) = &mut self.adaptive {
            a.estimator.score(cost);
        }
    }

    /// The correction the wrapper adds to the prediction in `predicted` (the state after the
    /// model's step) made under `control` at horizon step `k`.
    #[inline]
    pub fn correction(&self, predicted: &D::State, control: &[f64], k: usize) -> f64 {
        let Some(&u) = control.get(self.channel) else {
            return 0.0;
        };
        if !u.is_finite() {
            return 0.0;
        }
        let mut delta = 0.0;
        if let Some(p) = self.paper.as_ref().filter(|p| p.enabled) {
            let r = p.residual(u);
            delta += r.mean;
            if let PaperMode::Sampled { seed } = p.mode
                && r.std_dev > 0.0
            {
                let y = self.inner.output(predicted);
                delta += r.std_dev * draw(seed, k, u, y);
            }
        }
        if let Some(a) = self.adaptive.as_ref().filter(|a| a.estimator.applies()) {
            let mut phi = [0.0; MAX_ADAPTIVE_FEATURES];
            let phi = &mut phi[..a.estimator.dim()];
            a.features.write(predicted, control, phi);
            delta += a.estimator.correction(phi);
        }
        delta
    }

    /// Adds the corrections to a stepped batch (`controls` row-major, one row per state).
    fn apply_batch(&self, states: &mut [D::State], controls: &[f64], k: usize) {
        let n_u = self.inner.control_dim();
        for (state, control) in states.iter_mut().zip(controls.chunks_exact(n_u.max(1))) {
            self.apply(state, &control[..n_u], k);
        }
    }

    /// Adds the correction to one stepped state.
    #[inline]
    fn apply(&self, state: &mut D::State, control: &[f64], k: usize) {
        let delta = self.correction(state, control, k);
        if delta != 0.0 && delta.is_finite() && (self.inner.output(state) + delta).is_finite() {
            self.inner.correct_output(state, delta);
        }
    }
}

/// A standard normal from the stream keyed by (seed, horizon step, input, prediction).
#[inline]
fn draw(seed: u64, k: usize, u: f64, y: f64) -> f64 {
    let h =
        splitmix64(seed ^ splitmix64(k as u64 ^ splitmix64(u.to_bits() ^ splitmix64(y.to_bits()))));
    SampleRng::from_seed_u64(h).standard_normal()
}

impl<D: CorrectableOutput, F: ResidualFeatures<D::State>> Dynamics for Compensated<D, F> {
    type State = D::State;

    fn control_dim(&self) -> usize {
        self.inner.control_dim()
    }

    fn exogenous_dim(&self) -> Option<usize> {
        self.inner.exogenous_dim()
    }

    fn forecast_rows_needed(&self, horizon: usize) -> usize {
        self.inner.forecast_rows_needed(horizon)
    }

    fn state_is_finite(&self, state: &D::State) -> bool {
        self.inner.state_is_finite(state)
    }

    fn step(&self, state: &mut D::State, control: &[f64], k: usize, forecast: &Forecast) {
        self.inner.step(state, control, k, forecast);
        self.apply(state, control, k);
    }

    fn step_batch(&self, states: &mut [D::State], controls: &[f64], k: usize, forecast: &Forecast) {
        self.inner.step_batch(states, controls, k, forecast);
        self.apply_batch(states, controls, k);
    }

    /// The inner model's batched step with the caller's scratch (the wrapper itself needs
    /// none), then the corrections.
    fn step_batch_with_scratch(
        &self,
        states: &mut [D::State],
        controls: &[f64],
        k: usize,
        forecast: &Forecast,
        scratch: &mut Scratch,
    ) {
        self.inner
            .step_batch_with_scratch(states, controls, k, forecast, scratch);
        self.apply_batch(states, controls, k);
    }
}
