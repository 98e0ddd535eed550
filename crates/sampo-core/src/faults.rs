//! Controller-side fault injection: [`Dynamics`] wrappers that break the model on a schedule,
//! to test what a controller does when its model or its time budget fails.
//!
//! - [`NanModel`]: model evaluations return a non-finite state, in a window of control steps,
//!   with a seeded probability per evaluation or per control step.
//! - [`Slowed`]: every batch rollout takes longer (a sleep or a busy wait), or, with a
//!   [`VirtualClock`], advances that clock by a fixed amount, so deadline tests are exact and
//!   independent of the machine and the thread count.
//!
//! The wrappers do not know the control step by themselves: the owner tells them with
//! `set_control_step` before each step (the controller's own step counter restarts on a reset,
//! a fault schedule follows the plant's).
//!
//! Every decision is a pure function of the settings, the control step, the horizon step and
//! the sample's input values, so it does not depend on how samples are split into batches or
//! threads.

use std::sync::Arc;
use std::time::{Duration, Instant};

use crate::clock::VirtualClock;
use crate::dynamics::{Dynamics, Forecast};
use crate::error::Result;
use crate::learned::IntegratedState;
use crate::scratch::Scratch;
use crate::setting::check;

/// A state that can be made non-finite: what a [`NanModel`] writes for a failed evaluation.
pub trait Poison {
    /// Makes the state non-finite (at least the components a cost or
    /// [`Dynamics::state_is_finite`] reads).
    fn poison(&mut self);
}

impl Poison for f64 {
    fn poison(&mut self) {
        *self = f64::NAN;
    }
}

impl<const N: usize> Poison for [f64; N] {
    fn poison(&mut self) {
        self.fill(f64::NAN);
    }
}

impl Poison for Vec<f64> {
    fn poison(&mut self) {
        self.fill(f64::NAN);
    }
}

impl Poison for IntegratedState {
    /// The integral (the integrated output the cost usually reads) becomes NaN, which
    /// [`IntegratedNarx`](crate::learned::IntegratedNarx)'s `state_is_finite` rejects.
    fn poison(&mut self) {
        self.integral = f64::NAN;
    }
}

/// The control steps a fault is active in: `start_step <= step < end_step`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct FaultWindow {
    /// First faulty control step; default 0.
    pub start_step: u64,
    /// First control step after the fault (`> start_step`), `None` = never ends; default
    /// `None`.
    pub end_step: Option<u64>,
}

impl FaultWindow {
    /// Whether `step` lies in the window.
    pub fn contains(&self, step: u64) -> bool {
        step >= self.start_step && self.end_step.is_none_or(|end| step < end)
    }

    /// Checks `end_step > start_step`.
    pub fn validate(&self) -> Result<()> {
        if let Some(end) = self.end_step {
            check::rule(
                "end_step",
                end,
                end > self.start_step,
                "must be > start_step",
            )
            .map_err(|e| e.involving("start_step"))?;
        }
        Ok(())
    }
}

/// What one random draw of a [`NanModel`] decides.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum NanScope {
    /// Each evaluation (one sample at one horizon step) fails on its own (default): a few
    /// invalid samples per iteration at small probabilities. The draw is keyed by the horizon
    /// step and the sample's input values, so samples with the same inputs (e.g. projected
    /// onto the same bound) fail together.
    #[default]
    Evaluation,
    /// One draw per control step: every evaluation of the step fails, or none does (a model
    /// that is broken for the whole optimization).
    ControlStep,
}

/// Settings of a [`NanModel`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NanSettings {
    /// When; default always.
    pub window: FaultWindow,
    /// Probability of a failure per draw, in `[0, 1]`; default 1.
    pub probability: f64,
    /// What one draw decides; default [`NanScope::Evaluation`].
    pub scope: NanScope,
    /// Seed of the draws; default 0.
    pub seed: u64,
}

impl Default for NanSettings {
    fn default() -> Self {
        Self {
            window: FaultWindow::default(),
            probability: 1.0,
            scope: NanScope::Evaluation,
            seed: 0,
        }
    }
}

impl NanSettings {
    /// Checks every field.
    pub fn validate(&self) -> Result<()> {
        self.window.validate().map_err(|e| e.within("window"))?;
        check::in_range(
            "probability",
            self.probability,
            0.0,
            1.0,
            "must be in [0, 1]",
        )?;
        Ok(())
    }
}

/// A model whose evaluations return a non-finite state ([`Poison`]) as [`NanSettings`] say;
/// outside the window it is the inner model exactly.
#[derive(Clone, Debug)]
pub struct NanModel<D> {
    inner: D,
    settings: NanSettings,
    control_step: u64,
}

impl<D> NanModel<D> {
    /// Wraps `inner`; validates the settings.
    pub fn new(inner: D, settings: NanSettings) -> Result<Self> {
        settings.validate()?;
        Ok(Self {
            inner,
            settings,
            control_step: 0,
        })
    }

    /// The control step the next evaluations belong to (selects the window and the draws).
    pub fn set_control_step(&mut self, step: u64) {
        self.control_step = step;
    }

    /// New settings (validated; on an error nothing changes).
    pub fn set_settings(&mut self, settings: NanSettings) -> Result<()> {
        settings.validate()?;
        self.settings = settings;
        Ok(())
    }

    /// The settings.
    pub fn settings(&self) -> &NanSettings {
        &self.settings
    }

    /// The wrapped model.
    pub fn inner(&self) -> &D {
        &self.inner
    }

    /// The wrapped model, mutable.
    pub fn inner_mut(&mut self) -> &mut D {
        &mut self.inner
    }

    /// Whether the evaluation of `control` at horizon step `k` fails.
    fn fails(&self, k: usize, control: &[f64]) -> bool {
        let s = &self.settings;
        if !self.active() {
            return false;
        }
        if s.probability >= 1.0 {
            return true;
        }
        let mut key = mix(s.seed ^ mix(self.control_step));
        if s.scope == NanScope::Evaluation {
            key = mix(key ^ k as u64);
            for u in control {
                key = mix(key ^ u.to_bits());
            }
        }
        // The top 53 bits as a uniform draw in [0, 1).
        ((key >> 11) as f64) * (1.0 / (1u64 << 53) as f64) < s.probability
    }
}

impl<D> NanModel<D> {
    /// Whether evaluations may fail at the current control step.
    fn active(&self) -> bool {
        self.settings.probability > 0.0 && self.settings.window.contains(self.control_step)
    }
}

/// The splitmix64 finaliser: a bijective mix of 64 bits.
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

impl<D> Dynamics for NanModel<D>
where
    D: Dynamics,
    D::State: Poison,
{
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
    fn step(&self, state: &mut Self::State, control: &[f64], k: usize, forecast: &Forecast) {
        self.inner.step(state, control, k, forecast);
        if self.fails(k, control) {
            state.poison();
        }
    }
    fn state_is_finite(&self, state: &Self::State) -> bool {
        self.inner.state_is_finite(state)
    }
    fn step_batch(
        &self,
        states: &mut [Self::State],
        controls: &[f64],
        k: usize,
        forecast: &Forecast,
    ) {
        self.inner.step_batch(states, controls, k, forecast);
        self.poison_batch(states, controls, k);
    }
    fn step_batch_with_scratch(
        &self,
        states: &mut [Self::State],
        controls: &[f64],
        k: usize,
        forecast: &Forecast,
        scratch: &mut Scratch,
    ) {
        self.inner
            .step_batch_with_scratch(states, controls, k, forecast, scratch);
        self.poison_batch(states, controls, k);
    }
}

impl<D> NanModel<D>
where
    D: Dynamics,
    D::State: Poison,
{
    /// Poisons the states of the batch whose evaluation fails.
    fn poison_batch(&self, states: &mut [D::State], controls: &[f64], k: usize) {
        if !self.active() {
            return;
        }
        let n_u = self.inner.control_dim().max(1);
        for (state, control) in states.iter_mut().zip(controls.chunks_exact(n_u)) {
            if self.fails(k, control) {
                state.poison();
            }
        }
    }
}

/// How a [`Slowed`] model spends its delay on the real clock.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Wait {
    /// `std::thread::sleep` (default): the thread yields its core; the delay is at least the
    /// one asked for, often longer by the scheduler's slack.
    #[default]
    Sleep,
    /// A busy wait on [`Instant`]: the core stays busy, as with a model that computes longer.
    Spin,
}

/// Settings of a [`Slowed`] model.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SlowSettings {
    /// When; default always.
    pub window: FaultWindow,
    /// Extra time per batch rollout (spent at its first horizon step); default 1 ms.
    pub delay_per_batch: Duration,
    /// How the delay is spent on the real clock; default [`Wait::Sleep`].
    pub wait: Wait,
}

impl Default for SlowSettings {
    fn default() -> Self {
        Self {
            window: FaultWindow::default(),
            delay_per_batch: Duration::from_millis(1),
            wait: Wait::Sleep,
        }
    }
}

impl SlowSettings {
    /// Checks every field.
    pub fn validate(&self) -> Result<()> {
        self.window.validate().map_err(|e| e.within("window"))?;
        check::rule(
            "delay_per_batch",
            self.delay_per_batch.as_secs_f64(),
            self.delay_per_batch <= Duration::from_secs(10),
            "must be at most 10 s",
        )?;
        Ok(())
    }
}

/// A model whose batch rollouts take [`SlowSettings::delay_per_batch`] longer inside the
/// window: on the real clock, or on a [`VirtualClock`] it advances instead of waiting
/// ([`Slowed::with_virtual_clock`]). Its results are the inner model's exactly.
#[derive(Clone, Debug)]
pub struct Slowed<D> {
    inner: D,
    settings: SlowSettings,
    control_step: u64,
    clock: Option<Arc<VirtualClock>>,
}

impl<D> Slowed<D> {
    /// Wraps `inner`, spending the delay on the real clock; validates the settings.
    pub fn new(inner: D, settings: SlowSettings) -> Result<Self> {
        settings.validate()?;
        Ok(Self {
            inner,
            settings,
            control_step: 0,
            clock: None,
        })
    }

    /// Wraps `inner`, advancing `clock` by the delay instead of waiting (give the same clock
    /// to the controller: [`RecedingHorizon::set_clock`](crate::RecedingHorizon::set_clock)).
    pub fn with_virtual_clock(
        inner: D,
        settings: SlowSettings,
        clock: Arc<VirtualClock>,
    ) -> Result<Self> {
        let mut slowed = Self::new(inner, settings)?;
        slowed.clock = Some(clock);
        Ok(slowed)
    }

    /// The control step the next evaluations belong to (selects the window).
    pub fn set_control_step(&mut self, step: u64) {
        self.control_step = step;
    }

    /// New settings (validated; on an error nothing changes).
    pub fn set_settings(&mut self, settings: SlowSettings) -> Result<()> {
        settings.validate()?;
        self.settings = settings;
        Ok(())
    }

    /// Advances `clock` instead of waiting (`Some`), or waits on the real clock (`None`).
    pub fn set_virtual_clock(&mut self, clock: Option<Arc<VirtualClock>>) {
        self.clock = clock;
    }

    /// The settings.
    pub fn settings(&self) -> &SlowSettings {
        &self.settings
    }

    /// The wrapped model.
    pub fn inner(&self) -> &D {
        &self.inner
    }

    /// The wrapped model, mutable.
    pub fn inner_mut(&mut self) -> &mut D {
        &mut self.inner
    }

    fn delay(&self) {
        let delay = self.settings.delay_per_batch;
        if delay.is_zero() || !self.settings.window.contains(self.control_step) {
            return;
        }
        match (&self.clock, self.settings.wait) {
            (Some(clock), _) => clock.advance(delay),
            (None, Wait::Sleep) => std::thread::sleep(delay),
            (None, Wait::Spin) => {
                let start = Instant::now();
                while start.elapsed() < delay {
                    std::hint::spin_loop();
                }
            }
        }
    }
}

impl<D: Dynamics> Dynamics for Slowed<D> {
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
    fn step(&self, state: &mut Self::State, control: &[f64], k: usize, forecast: &Forecast) {
        self.inner.step(state, control, k, forecast);
    }
    fn state_is_finite(&self, state: &Self::State) -> bool {
        self.inner.state_is_finite(state)
    }
    fn step_batch(
        &self,
        states: &mut [Self::State],
        controls: &[f64],
        k: usize,
        forecast: &Forecast,
    ) {
        if k == 0 {
            self.delay();
        }
        self.inner.step_batch(states, controls, k, forecast);
    }
    fn step_batch_with_scratch(
        &self,
        states: &mut [Self::State],
        controls: &[f64],
        k: usize,
        forecast: &Forecast,
        scratch: &mut Scratch,
    ) {
        if k == 0 {
            self.delay();
        }
        self.inner
            .step_batch_with_scratch(states, controls, k, forecast, scratch);
    }
}
