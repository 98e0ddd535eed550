//! [`EmMpc`]: the paper's EM-MPC on a learned platform model (see [`crate::identify`]).
//!
//! Each control step: the loop's [`Measurement`] gives the bias-corrected rates, the integrated
//! angles and the base-vibration estimate; the model's state is advanced with them (the measured history); while the base
//! vibration estimate is not `Locked` the PID drives the platform, afterwards sampo-core's
//! [`RecedingHorizon`] optimises the PWM over the horizon on the learned model, with the cost
//! on the predicted (integrated) platform angle. The PWM stays in [40, 60] through sampo-core's
//! constraint handling (the dual of Section 3.2, or projected samples) and its safety net, and
//! within the rate limit, if one is set, of the PWM applied last. The handover from the PID is
//! bumpless: the plan's warm start is the PWM applied last, and the weight on the PWM change
//! reads its first change from that PWM (the model state's PWM lag).

use std::sync::Arc;
use std::time::Duration;

use sampo_core::faults::{NanModel, NanSettings, SlowSettings, Slowed};
use sampo_core::learned::IntegratedState;
use sampo_core::{
    BoxRate, Clock, ControllerSettings, Cost, CovarianceReset, DualSettings, Dynamics, Forecast,
    FullGaussian, GaussianSettings, InputBounds, InvalidSetting, McEmSettings, Problem,
    RecedingHorizon, SafetyNet, SigmoidRankElites, Status, StepSchedule, VirtualClock,
};
use serde::{Deserialize, Serialize};

use super::angle_filter::{AngleFilter, AngleFilterSettings, AngleFilterStats};
use super::compensation::{
    AdaptiveCompensationStats, CompensationSettings, OnlineLearning, PlatformDynamics,
    condition_features, fill_one_step_forecast, platform_dynamics,
};
use super::fallback::{
    Action, FallbackCounts, FallbackSettings, ReadingUse, Supervisor, Verdict, held_fault,
    reading_ok,
};
use super::{ControlOutput, Controller, Measurement, MeasurementNeeds, Pid, PidGains};
use crate::estimate::GyroEstimate;
use crate::identify::features::tracked;
use crate::identify::{LoadedModel, PlatformModel};
use crate::plant::{CONTROL_STEP_S, Gyro, PWM_MAX, PWM_MIN, PWM_NEUTRAL};
use crate::vibration::VibrationEstimate;

/// How the PWM bounds enter the optimisation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum BoundHandling {
    /// The paper's Lagrange dual (Section 3.2): samples are drawn freely and violations
    /// penalised; the safety net clamps what leaves the controller.
    Dual,
    /// Every sample is projected onto the bounds (and the rate limit) before its rollout, and
    /// the policy is refitted to the projected samples
    /// ([`SampleHandling::ProjectAndFitProjected`](sampo_core::SampleHandling)): the
    /// policy stays near the feasible set (the bounds, and a rate limit when one is set),
    /// so its mean is a command the safety net does not have to clamp.
    #[default]
    Project,
}

/// What the guard applies while it holds the MPC (a bad reading, a failed or late
/// optimisation, for at most [`EmMpcSettings::hold_time_s`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum HoldCommand {
    /// The last command, repeated. With a vibration being cancelled it is a momentary point
    /// of the command's swing, so holding it is a torque step.
    Last,
    /// The MPC's last usable plan: the commands its last optimisation chose for these steps
    /// (beyond its horizon the plan's last one).
    Plan,
    /// The command of one vibration period before (the locked estimate's period, linearly
    /// interpolated between whole steps): the MPC's command under a periodic vibration is
    /// periodic, so this continues its cancelling of the vibration; the last command while
    /// fewer commands than a period are known.
    #[default]
    Period,
}

/// The two named settings of [`EmMpcSettings`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum EmMpcPreset {
    /// The paper's values exactly: N 6, M_I 5, M_s 50, alpha 0.4, phi 0.02, Q 10 on the angle,
    /// P 0.2 on u - 50, the dual, cold start with mean 50 and variance 50, no rate limit.
    Paper,
    /// The best settings measured on the simulated platform within 1 ms per step on one core,
    /// across vibration conditions and on two plants (docs/inertial-platform.md): N 3, M_I 6, M_s
    /// 128, variance 25, P 0.005 on the PWM change, no rate limit, projected samples.
    #[default]
    Tuned,
}

/// Longest plan [`EmMpcSettings::horizon`] may ask for, in control steps.
pub const MAX_HORIZON: usize = 1000;

/// Most samples per iteration [`EmMpcSettings::samples`] may ask for: the optimizer's bound
/// (its random streams index samples with 32 bits, `McEmSettings::validate`).
pub const MAX_SAMPLES: usize = u32::MAX as usize;

/// Settings of [`EmMpc`]; [`EmMpcSettings::preset`] gives the named ones.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EmMpcSettings {
    /// Prediction horizon N (steps of 0.02 s, in `1..=1000`). Paper: 6; tuned: 3.
    pub horizon: usize,
    /// EM iterations per control step M_I (`>= 1`). Paper: 5; tuned: 6.
    pub iterations: usize,
    /// Samples per iteration M_s (`>= 2`). Paper: 50; tuned: 128.
    pub samples: usize,
    /// Elite fraction alpha in (0, 1]. Paper and tuned: 0.4.
    pub alpha: f64,
    /// Rank slope phi of the elite weights (`>= 0`). Paper and tuned: 0.02.
    pub phi: f64,
    /// Weight Q of the squared predicted angle (deg^2, `>= 0`). Paper and tuned: 10.
    pub q: f64,
    /// Weight P of `(u - 50)^2` (`>= 0`). Paper: 0.2; tuned: 0.
    pub p_level: f64,
    /// Weight of the squared PWM change `(u(k) - u(k-1))^2` (`>= 0`; needs a model with at
    /// least two PWM lags). Paper: 0; tuned: 0.005.
    pub p_change: f64,
    /// Cold-start mean of every input of the horizon (in [40, 60]). Paper and tuned: 50.
    pub initial_mean: f64,
    /// Cold-start variance (PWM^2, `> 0`), also the variance after each reset. Paper: 50;
    /// tuned: 25.
    pub initial_variance: f64,
    /// Largest PWM change per control step (`> 0`), `None` = unlimited. Paper and tuned: none.
    pub rate_limit: Option<f64>,
    /// How the bounds enter the optimisation. Paper: dual; tuned: project.
    pub bounds: BoundHandling,
    /// Step size of the dual update (`>= 0`, with [`BoundHandling::Dual`]). Paper and tuned:
    /// 0.1 (sampo-core's default).
    pub dual_step: f64,
    /// Keep the covariance between control steps instead of resetting it. Paper and tuned:
    /// `false`.
    pub keep_covariance: bool,
    /// Gains of the PID that runs until the vibration estimate locks. Default the PID's
    /// defaults; the command line passes `tune-pid`'s gains through `--kp --ki --kd`.
    pub pid: PidGains,
    /// Tracked steps before the MPC may take over (`>= 1`; the model needs its lags). Default 4.
    pub warmup_steps: usize,
    /// Seed of the optimiser's random streams. Default 0.
    pub seed: u64,
    /// The vibration compensation of the rollouts ([`super::compensation`]). Default none.
    pub compensation: CompensationSettings,
    /// Time budget of one optimisation, ms (in `[1e-6, 1000]`: 1 ns to 1 s), `None` = none. Paper and tuned: none.
    /// The optimiser stops between batches when it would overrun
    /// ([`ControllerSettings::deadline`]); a step that overruns anyway is late: its result is
    /// not used (the guard holds, see `hold_time_s`).
    pub deadline_ms: Option<f64>,
    /// Samples per batch of rollouts (`>= 1`; one model call per horizon step and batch, one
    /// parallel task per batch). Default 64 (sampo-core's); results do not depend on it
    /// without a deadline.
    pub batch_size: usize,
    /// Batches of rollouts between two deadline checks (`>= 1`; see
    /// [`McEmSettings::batches_per_check`]). Default 1.
    pub batches_per_check: usize,
    /// The guard ([`Supervisor`]): longest hold of the last safe command after a bad reading
    /// or a failed or late optimisation before the PID takes over, s, in [0, 1]. Default 0.06
    /// ([`FallbackSettings::hold_time_s`]).
    pub hold_time_s: f64,
    /// The guard: the command while the MPC is held (at most `hold_time_s`, see
    /// [`HoldCommand`]). Default [`HoldCommand::Period`].
    pub hold_command: HoldCommand,
    /// The guard: good readings in a row after a handover to the PID before the MPC may act
    /// again (`>= 1`); it then restarts from the measured state with its warm start reset to
    /// the applied PWM. Default 10 ([`FallbackSettings::return_steps`]).
    pub return_steps: usize,
    /// The guard: time constant of the smooth handover to the PID, s, in [0, 10]
    /// ([`Supervisor::set_handover_blend`]): the PID starts at the mean command of the last
    /// vibration period (the MPC's cancelling of the vibration averaged out) plus an offset
    /// to the last command that decays with this time constant, and a hold that outlasts
    /// `hold_time_s` approaches that mean the same way; 0: the PID starts at the last
    /// command itself, and a hold holds it. Default 0.1.
    pub handover_blend_s: f64,
    /// Longest platform-gyro gap bridged with the model, s, in [0, 2] (0: off): while the
    /// platform reading is bad, the controller predicts the platform rate its command will
    /// leave (the model driven by the applied PWM, the base reading and the history) and the
    /// measurement integrates it in place of the reading
    /// ([`Controller::predicted_platform_rate`]), so the angle goes on and the MPC (or the
    /// PID) keeps acting on it; past this time the angle is held. Default 1 (twice the
    /// fault table's 0.5 s gaps, over which the bridge loses 0.1-0.3 deg; longer gaps, where
    /// the model's open-loop error grows, are not measured).
    pub platform_bridge_s: f64,
    /// The state estimate: the integrated angle corrected by a Kalman filter on the model's
    /// one-step errors ([`AngleFilter`]). Default off (paper and tuned).
    pub angle_filter: AngleFilterSettings,
}

impl Default for EmMpcSettings {
    fn default() -> Self {
        Self::preset(EmMpcPreset::Tuned)
    }
}

impl EmMpcSettings {
    /// The named settings.
    pub fn preset(preset: EmMpcPreset) -> Self {
        let paper = Self {
            horizon: 6,
            iterations: 5,
            samples: 50,
            alpha: 0.4,
            phi: 0.02,
            q: 10.0,
            p_level: 0.2,
            p_change: 0.0,
            initial_mean: PWM_NEUTRAL,
            initial_variance: 50.0,
            rate_limit: None,
            bounds: BoundHandling::Dual,
            dual_step: DualSettings::default().schedule.beta(0),
            keep_covariance: false,
            pid: PidGains::default(),
            warmup_steps: 4,
            seed: 0,
            compensation: CompensationSettings::default(),
            deadline_ms: None,
            batch_size: McEmSettings::default().batch_size,
            batches_per_check: 1,
            hold_time_s: FallbackSettings::default().hold_time_s,
            hold_command: HoldCommand::Period,
            return_steps: FallbackSettings::default().return_steps,
            handover_blend_s: 0.1,
            platform_bridge_s: 1.0,
            angle_filter: AngleFilterSettings::default(),
        };
        match preset {
            EmMpcPreset::Paper => paper,
            EmMpcPreset::Tuned => Self {
                horizon: 3,
                iterations: 6,
                samples: 128,
                p_level: 0.0,
                p_change: 0.005,
                initial_variance: 25.0,
                rate_limit: None,
                bounds: BoundHandling::Project,
                ..paper
            },
        }
    }

    /// Checks every field.
    ///
    /// # Errors
    /// [`EmMpcError::InvalidSetting`] naming the field (a field of these settings, e.g.
    /// `samples`; `pid.kp` for the PID's gains), its value and the rule.
    pub fn validate(&self) -> Result<(), EmMpcError> {
        use sampo_core::setting::check;
        check::at_least("horizon", self.horizon, 1, "must be >= 1")?;
        // The policy's covariance holds horizon^2 values: a mistyped horizon would be an
        // allocation abort, not an error. 1000 steps are 20 s, far beyond any useful plan.
        check::at_most(
            "horizon",
            self.horizon,
            MAX_HORIZON,
            "must be at most 1000 (20 s)",
        )?;
        check::at_least("iterations", self.iterations, 1, "must be >= 1")?;
        check::at_least("samples", self.samples, 2, "must be >= 2")?;
        // The optimizer's own bound (`McEmSettings::validate`), checked here so that a command
        // refuses it before it collects or fits anything.
        check::at_most(
            "samples",
            self.samples,
            MAX_SAMPLES,
            "must be at most 2^32 - 1",
        )?;
        check::rule(
            "alpha",
            self.alpha,
            self.alpha > 0.0 && self.alpha <= 1.0,
            "must be in (0, 1]",
        )?;
        check::rule(
            "phi",
            self.phi,
            self.phi >= 0.0 && self.phi <= sampo_core::weighting::max_phi(),
            "must be finite, >= 0 and <= 708",
        )?;
        for (field, value) in [
            ("q", self.q),
            ("p_level", self.p_level),
            ("p_change", self.p_change),
            ("dual_step", self.dual_step),
        ] {
            check::non_negative(field, value)?;
        }
        check::in_range(
            "initial_mean",
            self.initial_mean,
            PWM_MIN,
            PWM_MAX,
            "must be in [40, 60]",
        )?;
        check::positive("initial_variance", self.initial_variance)?;
        if let Some(rate) = self.rate_limit {
            check::positive("rate_limit", rate)?;
        }
        check::at_least("warmup_steps", self.warmup_steps, 1, "must be >= 1")?;
        if let Some(ms) = self.deadline_ms {
            check::rule(
                "deadline_ms",
                ms,
                // Below a nanosecond (the clock's resolution) a budget rounds to none.
                (1e-6..=1000.0).contains(&ms),
                "must be in [1e-6, 1000] (1 ns to 1 s)",
            )?;
        }
        check::at_least("batch_size", self.batch_size, 1, "must be >= 1")?;
        check::at_least(
            "batches_per_check",
            self.batches_per_check,
            1,
            "must be >= 1",
        )?;
        check::in_range(
            "hold_time_s",
            self.hold_time_s,
            0.0,
            1.0,
            "must be in [0, 1]",
        )?;
        check::at_least("return_steps", self.return_steps, 1, "must be >= 1")?;
        check::in_range(
            "platform_bridge_s",
            self.platform_bridge_s,
            0.0,
            2.0,
            "must be in [0, 2]",
        )?;
        check::in_range(
            "handover_blend_s",
            self.handover_blend_s,
            0.0,
            10.0,
            "must be in [0, 10]",
        )?;
        self.compensation.validate()?;
        self.angle_filter.validate()?;
        self.pid.validate().map_err(|e| match e {
            // `gains.kp` of the PID's own settings is `pid.kp` here.
            crate::Error::InvalidSetting(e) => EmMpcError::InvalidSetting(InvalidSetting {
                path: vec!["pid", e.path.last().copied().unwrap_or("gains")],
                ..e
            }),
            other => EmMpcError::Platform(Box::new(other)),
        })
    }
}

/// Why an [`EmMpc`] could not be built.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum EmMpcError {
    /// A setting is out of range: the shared shape, naming the field of [`EmMpcSettings`]
    /// (`samples`, `pid.kp`, ...), the value and the rule.
    #[error("invalid EM-MPC setting {0}")]
    InvalidSetting(#[from] InvalidSetting),
    /// sampo-core rejected the optimiser's pieces.
    #[error("EM-MPC optimiser: {0}")]
    Optimizer(#[from] sampo_core::Error),
    /// The model rejected its initial state.
    #[error("EM-MPC model: {0}")]
    Model(#[from] sampo_core::learned::LearnedError),
    /// A platform part (PID, gyro integration, vibration estimator) rejected its settings.
    #[error(transparent)]
    Platform(#[from] Box<crate::Error>),
}

/// The stage cost on the learned model's state: `q theta(k+1)^2 + p_level (u(k) - 50)^2 +
/// p_change (u(k) - u(k-1))^2`, theta the predicted integrated angle (deg), u the PWM.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AngleCost {
    /// Weight of the squared angle.
    pub q: f64,
    /// Weight of the squared distance to 50.
    pub p_level: f64,
    /// Weight of the squared PWM change (read from the state's PWM lags).
    pub p_change: f64,
}

impl Cost<IntegratedState> for AngleCost {
    #[inline]
    fn stage(&self, next: &IntegratedState, control: &[f64], _k: usize, _f: &Forecast) -> f64 {
        let theta = next.integral;
        let u = control.first().copied().unwrap_or(f64::NAN);
        let level = u - PWM_NEUTRAL;
        // After the step the PWM lags are u(k), u(k-1), ...
        let change = match next.narx.past_inputs() {
            [now, before, ..] => now - before,
            _ => 0.0,
        };
        self.q * theta * theta + self.p_level * level * level + self.p_change * change * change
    }
}

/// The rollouts' model: the platform model with its compensation, inside the controller-side
/// fault injection (inactive unless set: [`EmMpc::set_nan_fault`], [`EmMpc::set_slow_fault`]).
pub type FaultyPlatformDynamics = Slowed<NanModel<PlatformDynamics>>;

type Mpc =
    RecedingHorizon<FaultyPlatformDynamics, AngleCost, BoxRate, FullGaussian, SigmoidRankElites>;

/// What an [`EmMpc`] did over a run.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct EmMpcStats {
    /// Control calls since the last reset.
    pub steps: usize,
    /// Calls decided by the MPC (the rest by the PID or held).
    pub mpc_steps: usize,
    /// Optimisations that ended in a numerical error (e.g. a model returning NaN or
    /// infinities); the PID decided those steps.
    pub numerical_errors: usize,
    /// Optimisations refused as invalid (e.g. a forecast that does not fit); the PID decided
    /// those steps.
    pub invalid_steps: usize,
    /// Handovers back to the PID after the vibration estimate lost its lock.
    pub lock_losses: usize,
    /// Optimisations the deadline stopped early (their result used: the best mean so far).
    pub deadline_stops: usize,
    /// Optimisations that ended after their budget (their result not used).
    pub overruns: usize,
    /// Optimisations run (used, late and failed ones alike).
    pub optimisations: usize,
    /// Total optimisation time, s (of all `optimisations`).
    pub mpc_time_s: f64,
    /// Control step of the first MPC decision.
    pub first_mpc_step: Option<usize>,
    /// The state estimate's diagnostics, when it is on.
    pub angle_filter: Option<AngleFilterStats>,
    /// The adaptive compensation's state, when the compensation uses it
    /// ([`CompensationKind::uses_adaptive`](super::CompensationKind::uses_adaptive)).
    pub compensation: Option<AdaptiveCompensationStats>,
}

impl EmMpcStats {
    /// Fraction of the control calls decided by the MPC.
    pub fn mpc_fraction(&self) -> f64 {
        if self.steps == 0 {
            0.0
        } else {
            self.mpc_steps as f64 / self.steps as f64
        }
    }

    /// Mean time of one optimisation, s (late and failed ones included: each took its
    /// time, whether its result was used or not); 0 before the first.
    pub fn mean_mpc_time_s(&self) -> f64 {
        self.mpc_time_s / self.optimisations.max(1) as f64
    }
}

/// The EM-MPC controller; see the module docs.
pub struct EmMpc {
    settings: EmMpcSettings,
    mpc: Mpc,
    pid: Pid,
    forecast: Forecast,
    /// The measured model state at the current time.
    state: IntegratedState,
    /// The last tracked `[b, a]` (bias-corrected base rate, integrated base angle).
    exogenous_now: [f64; 2],
    tracked: usize,
    locked: bool,
    last_output: f64,
    stats: EmMpcStats,
    faults: usize,
    learning: OnlineLearning,
    angle_filter: AngleFilter,
    supervisor: Supervisor,
    /// The platform-rate prediction for the next reading ([`EmMpcSettings::platform_bridge_s`]),
    /// bad platform readings in a row, and the scratch state and forecast it is made with.
    prediction: Option<f64>,
    platform_gap: usize,
    /// The last locked vibration estimate and the steps since it (the base's next reading
    /// for the prediction while the lock is lost).
    last_locked: Option<(VibrationEstimate, usize)>,
    predicted: IntegratedState,
    one_step: Forecast,
    /// The mean of the last usable optimisation (`u(k), u(k+1), ...` of its step `k`) and the
    /// steps since it: while the guard holds the MPC, its step `k + j` follows `plan[j]`
    /// (the last entry beyond the horizon), as a deadline-cut step keeps the warm start. Kept
    /// for [`HoldCommand::Plan`] only (empty otherwise).
    plan: Vec<f64>,
    plan_age: usize,
    /// The period of the last locked vibration estimate, control steps.
    period_steps: Option<f64>,
}

impl std::fmt::Debug for EmMpc {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("EmMpc")
            .field("settings", &self.settings)
            .field("stats", &self.stats)
            .finish_non_exhaustive()
    }
}

impl EmMpc {
    /// The controller on `model` with `settings` (without a fitted paper's compensation: see
    /// [`EmMpc::with_compensation`]).
    ///
    /// # Errors
    /// [`EmMpcError::InvalidSetting`] for settings out of range or a PWM-change weight on a model
    /// without two PWM lags; [`EmMpcError::Optimizer`] if sampo-core rejects the pieces.
    pub fn new(model: PlatformModel, settings: EmMpcSettings) -> Result<Self, EmMpcError> {
        Self::with_compensation(model, None, settings)
    }

    /// The controller on `model` with `settings` and the paper's compensation `paper` fitted
    /// for it (from the model directory: `LoadedModel::compensation`), which
    /// `settings.compensation.kind` `paper` or `paper-adaptive` requires.
    ///
    /// # Errors
    /// As [`EmMpc::new`], and [`EmMpcError::InvalidSetting`] for the paper's compensation
    /// without `paper`.
    pub fn with_compensation(
        model: PlatformModel,
        paper: Option<sampo_core::compensation::PaperCompensation>,
        settings: EmMpcSettings,
    ) -> Result<Self, EmMpcError> {
        settings.validate()?;
        // A weight on the PWM change reads u(k-1) from the state's PWM lags: the EM-MPC's own,
        // and the one while the adaptive correction applies.
        let too_few_lags = model.spec().narx.inputs[0].offsets.len() < 3;
        let change_weight = |w: f64| {
            if w > 0.0 && too_few_lags {
                Err(InvalidSetting::new(
                    "p_change",
                    w,
                    "must be 0 on a model with fewer than two past PWM lags",
                ))
            } else {
                Ok(())
            }
        };
        change_weight(settings.p_change).map_err(EmMpcError::InvalidSetting)?;
        if let Some(w) = settings.compensation.p_change {
            change_weight(w).map_err(|e| EmMpcError::InvalidSetting(e.within("compensation")))?;
        }
        let bounds = InputBounds::uniform(1, PWM_MIN, PWM_MAX)?;
        let constraint = match settings.rate_limit {
            Some(rate) => BoxRate::with_rate(bounds.clone(), vec![rate])?,
            None => BoxRate::new(bounds.clone()),
        };
        let n_e = model.spec().narx.num_exogenous();
        let forecast = if n_e == 0 {
            Forecast::none()
        } else {
            Forecast::zeros(model.forecast_rows_needed(settings.horizon), n_e)
        };
        let one_step = if n_e == 0 {
            Forecast::none()
        } else {
            Forecast::zeros(model.forecast_rows_needed(1), n_e)
        };
        let state = model.constant_state(0.0, &[PWM_NEUTRAL], &vec![0.0; n_e], 0.0)?;
        let angle_filter = AngleFilter::new(settings.angle_filter, &model, &state, CONTROL_STEP_S)?;
        let dynamics = platform_dynamics(model, paper, &settings.compensation, settings.seed)?;
        let learning = OnlineLearning::new(&dynamics, &state);
        let inactive = NanSettings {
            probability: 0.0,
            ..NanSettings::default()
        };
        let unslowed = SlowSettings {
            delay_per_batch: Duration::ZERO,
            ..SlowSettings::default()
        };
        let dynamics = Slowed::new(NanModel::new(dynamics, inactive)?, unslowed)?;
        let problem = Problem {
            dynamics,
            cost: AngleCost {
                q: settings.q,
                p_level: settings.p_level,
                p_change: settings.p_change,
            },
            constraint,
        };
        let policy = FullGaussian::new(GaussianSettings {
            horizon: settings.horizon,
            initial_mean: vec![settings.initial_mean],
            initial_variance: vec![settings.initial_variance],
            min_variance: 1e-4,
        })?;
        let controller = ControllerSettings {
            optimizer: McEmSettings {
                samples: settings.samples,
                iterations: settings.iterations,
                seed: settings.seed,
                sample_handling: match settings.bounds {
                    BoundHandling::Project => sampo_core::SampleHandling::ProjectAndFitProjected,
                    BoundHandling::Dual => sampo_core::SampleHandling::AsDrawn,
                },
                batch_size: settings.batch_size,
                batches_per_check: settings.batches_per_check,
                ..McEmSettings::default()
            },
            deadline: settings
                .deadline_ms
                .map(|ms| Duration::from_secs_f64(ms / 1e3)),
            // The paper's update (nu += beta sum_m max(C, 0)) with the dual; sampo-core's
            // default (projected mean) with projected samples.
            dual: DualSettings {
                schedule: StepSchedule::Constant {
                    beta: settings.dual_step,
                },
                ..match settings.bounds {
                    BoundHandling::Dual => DualSettings::paper(),
                    BoundHandling::Project => DualSettings::default(),
                }
            },
            covariance_reset: if settings.keep_covariance {
                CovarianceReset::Keep
            } else {
                CovarianceReset::Initial
            },
            ..ControllerSettings::default()
        };
        let mpc = RecedingHorizon::new(
            problem,
            policy,
            SigmoidRankElites {
                alpha: settings.alpha,
                phi: settings.phi,
            },
            SafetyNet::new(bounds, vec![PWM_NEUTRAL])?,
            controller,
        )?;
        let boxed = |e: crate::Error| EmMpcError::Platform(Box::new(e));
        let mut supervisor = Supervisor::new(FallbackSettings {
            require_lock: true,
            hold_time_s: settings.hold_time_s,
            return_steps: settings.return_steps,
        })
        .map_err(boxed)?;
        supervisor.set_handover_blend(settings.handover_blend_s);
        Ok(Self {
            settings,
            mpc,
            pid: Pid::with_gains(settings.pid).map_err(boxed)?,
            forecast,
            exogenous_now: [0.0; 2],
            tracked: 0,
            locked: false,
            last_output: PWM_NEUTRAL,
            stats: EmMpcStats::default(),
            faults: 0,
            learning,
            angle_filter,
            supervisor,
            prediction: None,
            platform_gap: 0,
            last_locked: None,
            predicted: state.clone(),
            one_step,
            state,
            plan: Vec::with_capacity(settings.horizon),
            plan_age: 0,
            period_steps: None,
        })
    }

    /// The controller on a model read from a model directory ([`read_model`]), with the
    /// paper's compensation stored beside it if one was fitted (`compensation.json`), which
    /// `settings.compensation.kind` `paper` or `paper-adaptive` requires: what the command
    /// line's `--model` does. The model and compensation are cloned, so one loaded model
    /// builds several controllers.
    ///
    /// ```no_run
    /// use std::path::Path;
    /// use inertial_platform::control::{EmMpc, EmMpcSettings};
    /// use inertial_platform::identify::{ModelExpectations, read_model};
    /// use inertial_platform::plant::PlantParams;
    ///
    /// let plant = PlantParams::default();
    /// let expect = ModelExpectations { plant: Some(&plant), ..ModelExpectations::default() };
    /// let loaded = read_model(Path::new("out/model"), expect)?;
    /// let mpc = EmMpc::from_loaded(&loaded, EmMpcSettings::default())?;
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    ///
    /// # Errors
    /// As [`EmMpc::with_compensation`].
    ///
    /// [`read_model`]: crate::identify::read_model
    pub fn from_loaded(loaded: &LoadedModel, settings: EmMpcSettings) -> Result<Self, EmMpcError> {
        let paper = loaded.compensation.as_ref().map(|c| c.paper.clone());
        Self::with_compensation(loaded.model.clone(), paper, settings)
    }

    /// Reads the time for the deadline from `clock` (default: the real clock), e.g. the
    /// [`VirtualClock`] a slowed model advances ([`EmMpc::set_slow_fault`]).
    pub fn set_clock(&mut self, clock: Arc<dyn Clock>) {
        self.mpc.set_clock(clock);
    }

    /// Fault injection: the model's evaluations return NaN as `settings` say (control steps are
    /// the loop's `k`); `None` switches it off.
    ///
    /// # Errors
    /// [`EmMpcError::Optimizer`] for invalid settings (nothing changes).
    pub fn set_nan_fault(&mut self, settings: Option<NanSettings>) -> Result<(), EmMpcError> {
        let settings = settings.unwrap_or(NanSettings {
            probability: 0.0,
            ..NanSettings::default()
        });
        self.mpc
            .problem_mut()
            .dynamics
            .inner_mut()
            .set_settings(settings)?;
        Ok(())
    }

    /// Fault injection: every batch rollout takes `settings.delay_per_batch` longer, on the
    /// real clock, or, with `clock`, by advancing that clock (which then becomes the
    /// controller's clock, [`EmMpc::set_clock`]); `None` switches it off.
    ///
    /// # Errors
    /// [`EmMpcError::Optimizer`] for invalid settings (nothing changes).
    pub fn set_slow_fault(
        &mut self,
        settings: Option<SlowSettings>,
        clock: Option<Arc<VirtualClock>>,
    ) -> Result<(), EmMpcError> {
        let settings = settings.unwrap_or(SlowSettings {
            delay_per_batch: Duration::ZERO,
            ..SlowSettings::default()
        });
        let dynamics = &mut self.mpc.problem_mut().dynamics;
        dynamics.set_settings(settings)?;
        dynamics.set_virtual_clock(clock.clone());
        if let Some(clock) = clock {
            self.mpc.set_clock(clock);
        }
        Ok(())
    }

    /// What the guard counted since the last reset.
    pub fn fallback_counts(&self) -> FallbackCounts {
        self.supervisor.counts()
    }

    /// Whether the MPC made the latest command.
    pub fn mpc_active(&self) -> bool {
        self.supervisor.primary_active()
    }

    /// The PID the guard hands over to.
    pub fn pid(&self) -> &Pid {
        &self.pid
    }

    /// Optimisations since the MPC last started (from cold, or from the applied PWM on a
    /// return from the PID).
    pub fn optimizer_steps(&self) -> u64 {
        self.mpc.control_step()
    }

    /// The settings.
    pub fn settings(&self) -> &EmMpcSettings {
        &self.settings
    }

    /// What the controller did since the last reset.
    pub fn stats(&self) -> EmMpcStats {
        EmMpcStats {
            angle_filter: self
                .angle_filter
                .enabled()
                .then(|| self.angle_filter.stats()),
            compensation: AdaptiveCompensationStats::of(
                self.dynamics(),
                &self.settings.compensation.features,
            )
            .filter(|_| self.settings.compensation.kind.uses_adaptive()),
            ..self.stats
        }
    }

    /// The model.
    pub fn model(&self) -> &PlatformModel {
        self.dynamics().inner()
    }

    /// The model with its compensation, as the rollouts step it.
    pub fn dynamics(&self) -> &PlatformDynamics {
        self.mpc.problem().dynamics.inner().inner()
    }

    fn dynamics_mut(&mut self) -> &mut PlatformDynamics {
        self.mpc.problem_mut().dynamics.inner_mut().inner_mut()
    }

    /// Tells the fault injection the loop's control step.
    fn set_fault_step(&mut self, k: usize) {
        let dynamics = &mut self.mpc.problem_mut().dynamics;
        dynamics.set_control_step(k as u64);
        dynamics.inner_mut().set_control_step(k as u64);
    }

    fn num_exogenous(&self) -> usize {
        self.model().spec().narx.num_exogenous()
    }

    /// Fills the forecast rows `[b(k+j), a(k+j)]`, `j = 0, 1, ...`: row 0 is the measurement,
    /// later rows the estimate's expected bias-free base-gyro reading and its integral.
    fn fill_forecast(&mut self, estimate: &VibrationEstimate) {
        let [b_now, a_now] = self.exogenous_now;
        let mut a = a_now;
        for j in 0..self.forecast.horizon() {
            let row = self.forecast.row_mut(j);
            if j == 0 {
                row.copy_from_slice(&[b_now, a_now]);
            } else {
                let b = estimate.measured_rate_at(j as f64 * CONTROL_STEP_S) - estimate.offset_dps;
                a += CONTROL_STEP_S * b;
                row.copy_from_slice(&[b, a]);
            }
        }
    }

    /// The platform rate the model predicts at the end of this step under `pwm`, from the
    /// measured state; the base's next reading from the last locked vibration estimate (for
    /// up to 2 s; else the base reading held). `None` if not finite.
    fn predict_rate(&mut self, pwm: f64) -> Option<f64> {
        let n_e = self.num_exogenous();
        if n_e > 0 {
            let now = self.exogenous_now;
            let mut next = now;
            if let Some((estimate, steps)) = self.last_locked.filter(|(_, s)| *s < 100) {
                let tau_s = (steps + 1) as f64 * CONTROL_STEP_S;
                let b = estimate.measured_rate_at(tau_s) - estimate.offset_dps;
                next = [b, now[1] + CONTROL_STEP_S * b];
            }
            fill_one_step_forecast(&mut self.one_step, &now[..n_e], &next[..n_e]);
        }
        self.predicted.clone_from(&self.state);
        let dynamics = self.mpc.problem().dynamics.inner().inner();
        dynamics.step(&mut self.predicted, &[pwm], 0, &self.one_step);
        let rate = self.predicted.output();
        rate.is_finite().then_some(rate)
    }

    /// Advances the measured model state with the readings' rates and angles (`measured`:
    /// real readings; a bridged one, the model's own prediction, neither corrects the angle
    /// nor teaches the adaptive correction).
    fn observe(&mut self, estimates: (GyroEstimate, GyroEstimate), measured: bool) {
        let Some([rate_dps, angle_deg, base_rate, base_angle]) = tracked(estimates) else {
            return;
        };
        let n_e = self.num_exogenous();
        let previous = self.exogenous_now;
        let angle_deg = if measured {
            self.learning.remember(&self.state);
            // The state estimate reads the model's error from the state before this reading.
            let model = self.mpc.problem().dynamics.inner().inner().inner();
            self.angle_filter.correct(
                model,
                &self.state,
                self.last_output,
                &previous[..n_e],
                &[base_rate, base_angle][..n_e],
                rate_dps,
                angle_deg,
                self.tracked >= self.settings.warmup_steps,
            )
        } else {
            angle_deg
        };
        let observed = self.mpc.problem().dynamics.inner().inner().inner().observe(
            &mut self.state,
            &[self.last_output],
            &previous[..n_e],
            rate_dps,
            angle_deg,
        );
        if observed.is_err() {
            return;
        }
        self.exogenous_now = [base_rate, base_angle];
        // The remembered state is a measured one once the lags are filled.
        if measured && self.tracked >= self.settings.warmup_steps {
            self.learning.learn(
                self.mpc.problem_mut().dynamics.inner_mut().inner_mut(),
                self.last_output,
                &previous[..n_e],
                &self.exogenous_now[..n_e],
                rate_dps,
            );
        }
        self.tracked += 1;
    }

    /// The measured model state and the forecast of the last control call: a recorded
    /// situation to optimise from offline ([`EmMpc::plan_cold`], e.g. learning curves).
    pub fn situation(&self) -> (&IntegratedState, &Forecast) {
        (&self.state, &self.forecast)
    }

    /// One optimisation from `state` and `forecast` after a cold start (the policy's initial
    /// distribution, zero multipliers, control step 0), with `observer` called after every EM
    /// iteration; the first input, `None` if the optimiser gave none. The measured state and
    /// the statistics do not change.
    pub fn plan_cold(
        &mut self,
        state: &IntegratedState,
        forecast: &Forecast,
        observer: &mut dyn sampo_core::Observer,
    ) -> Option<f64> {
        self.mpc.reset();
        let report = self.mpc.step_observed(state, forecast, observer);
        report.input.first().copied()
    }

    /// Runs one optimisation on the current measured state and forecast, as
    /// [`Controller::control`] does once the vibration estimate is locked, and returns the
    /// PWM it would apply (before the rate limit); `None` if the optimisation failed (counted
    /// in [`EmMpcStats`]; the PID would decide). For
    /// benchmarks and diagnostics: the controller's state does not advance.
    pub fn plan(&mut self, k: usize) -> Option<f64> {
        self.mpc_step(k)
    }

    fn mpc_step(&mut self, k: usize) -> Option<f64> {
        match optimise(
            &mut self.mpc,
            &self.state,
            &self.forecast,
            &mut self.stats,
            k,
        ) {
            Verdict::Usable(u) => Some(u),
            _ => None,
        }
    }
}

/// One optimisation and its verdict for the guard, counted in `stats`: a result after its
/// budget is late, a numerical error (e.g. a model returning NaN or infinities) or a rejected
/// input (a forecast that does not fit) failed.
fn optimise(
    mpc: &mut Mpc,
    state: &IntegratedState,
    forecast: &Forecast,
    stats: &mut EmMpcStats,
    k: usize,
) -> Verdict {
    let report = mpc.step(state, forecast);
    stats.optimisations += 1;
    stats.mpc_time_s += report.elapsed.as_secs_f64();
    match report.outcome.status {
        Status::NumericalError => {
            stats.numerical_errors += 1;
            return Verdict::Failed;
        }
        Status::InvalidInput => {
            stats.invalid_steps += 1;
            return Verdict::Failed;
        }
        Status::DeadlineReached => stats.deadline_stops += 1,
        _ => {}
    }
    if report.overran {
        stats.overruns += 1;
        return Verdict::Late;
    }
    match report.input.first().copied() {
        Some(u) if u.is_finite() => {
            stats.mpc_steps += 1;
            stats.first_mpc_step.get_or_insert(k);
            Verdict::Usable(u)
        }
        _ => Verdict::Failed,
    }
}

impl Controller for EmMpc {
    fn name(&self) -> &str {
        "em-mpc"
    }

    fn reset(&mut self) {
        self.mpc.reset();
        self.pid.reset();
        let n_e = self.num_exogenous();
        if let Ok(state) = self
            .model()
            .constant_state(0.0, &[PWM_NEUTRAL], &vec![0.0; n_e], 0.0)
        {
            self.state = state;
        }
        self.exogenous_now = [0.0; 2];
        self.tracked = 0;
        self.locked = false;
        self.last_output = PWM_NEUTRAL;
        self.stats = EmMpcStats::default();
        self.faults = 0;
        self.supervisor.reset();
        if let Some(a) = self.dynamics_mut().adaptive_mut() {
            a.reset();
        }
        self.learning.reset();
        self.angle_filter.reset();
        self.prediction = None;
        self.platform_gap = 0;
        self.last_locked = None;
        self.plan.clear();
        self.plan_age = 0;
        self.period_steps = None;
    }

    fn first_command(&mut self) -> ControlOutput {
        self.last_output = PWM_NEUTRAL;
        self.supervisor.note_command(PWM_NEUTRAL);
        // The PID's first command: the supervisor starts on the fallback.
        ControlOutput::from_fallback(PWM_NEUTRAL)
    }

    fn control(&mut self, measurement: &Measurement) -> ControlOutput {
        self.stats.steps += 1;
        let k = measurement.k;
        self.set_fault_step(k);
        let ok = reading_ok(measurement);
        if ok && measurement.platform == GyroEstimate::Calibrating {
            self.angle_filter
                .calibration_reading(measurement.readings.y_p);
        }
        // A bad reading that the measurement bridged (the platform with this controller's
        // own prediction, the base with the vibration estimate) keeps the history going.
        let usable = |gyro| measurement.gyro_fault(gyro).is_none() || measurement.bridged(gyro);
        let platform_usable = usable(Gyro::Platform);
        let both_usable = platform_usable && usable(Gyro::Base);
        if both_usable {
            self.observe((measurement.platform, measurement.base), ok);
        } else {
            // A missing sample breaks the measured history: the model's lags must refill.
            self.tracked = 0;
        }
        let estimate = if both_usable && self.tracked >= self.settings.warmup_steps {
            measurement.locked_vibration().copied()
        } else {
            None
        };
        if both_usable {
            if self.locked && estimate.is_none() {
                self.stats.lock_losses += 1;
            }
            self.locked = estimate.is_some();
        }
        if let Some(estimate) = &estimate {
            // The handover's reference: the mean command over one vibration period.
            let period_steps = 1.0 / (estimate.frequency_hz * measurement.sample_period_s);
            if period_steps.is_finite() {
                self.supervisor
                    .set_reference_steps(period_steps.round().max(1.0) as usize);
                self.period_steps = Some(period_steps);
            }
            if self.num_exogenous() > 0 {
                self.fill_forecast(estimate);
            }
            // The estimate is finite when locked; a rejected condition keeps the last one.
            let _ = self
                .dynamics_mut()
                .set_condition(&condition_features(estimate));
        }
        let last = self.last_output;
        let (p_change, corrected_p_change) =
            (self.settings.p_change, self.settings.compensation.p_change);
        let (mpc, state, forecast, stats, learning, plan) = (
            &mut self.mpc,
            &self.state,
            &self.forecast,
            &mut self.stats,
            &mut self.learning,
            &mut self.plan,
        );
        self.plan_age = self.plan_age.saturating_add(1);
        let plan_age = &mut self.plan_age;
        // Only the `plan` hold reads the plan: the other holds copy nothing per step.
        let keeps_plan = self.settings.hold_command == HoldCommand::Plan;
        // The PID reads the platform gyro only: through a base-gyro fault it may act.
        let readings = ReadingUse {
            primary: both_usable,
            fallback: platform_usable,
        };
        let action = self.supervisor.step_with(
            readings,
            measurement.sample_period_s,
            estimate.is_some(),
            |resuming| {
                // Back from the PID: restart from the measured state with the warm start at
                // the applied PWM (the very first takeover is the configured cold start).
                if resuming && mpc.control_step() > 0 {
                    let _ = mpc.reset_to(&[last]);
                }
                // The adaptive correction's closed-loop trial scores the steps the MPC decides.
                let dynamics = mpc.problem_mut().dynamics.inner_mut().inner_mut();
                learning.score(dynamics, state.integral);
                let corrected = dynamics.adaptive().is_some_and(|a| a.applies());
                mpc.problem_mut().cost.p_change = match corrected_p_change {
                    Some(w) if corrected => w,
                    _ => p_change,
                };
                let verdict = optimise(mpc, state, forecast, stats, k);
                if keeps_plan && matches!(verdict, Verdict::Usable(_)) {
                    use sampo_core::Policy;
                    plan.clear();
                    plan.extend_from_slice(mpc.policy().mean());
                    *plan_age = 0;
                }
                verdict
            },
        );
        let out = match action {
            Action::Primary(u) => {
                // The rate limit holds from the PWM actually applied.
                let u = match self.settings.rate_limit {
                    Some(rate) => u.clamp(last - rate, last + rate),
                    None => u,
                };
                self.supervisor.emit(u)
            }
            Action::Fallback { handover } => {
                if handover {
                    // Bumpless: the PID's integrator is set so that it starts at `last`, or,
                    // with the blend, at the recent mean, the offset to `last` decaying.
                    let from = if self.supervisor.blends() {
                        self.supervisor.reference_command()
                    } else {
                        last
                    };
                    self.pid.take_over(from);
                }
                let pid = self.pid.control(measurement);
                self.supervisor
                    .emit_fallback(pid.pwm, handover, measurement.sample_period_s)
            }
            Action::Hold(fault) => {
                let fault = held_fault(measurement, fault);
                let dt = measurement.sample_period_s;
                // The MPC held: follow its last usable plan (the command it chose for this
                // step then), within the rate limit from the PWM applied.
                let planned = match self.settings.hold_command {
                    _ if !self.supervisor.holding_primary() => None,
                    HoldCommand::Last => None,
                    HoldCommand::Plan => self
                        .plan
                        .get(self.plan_age.min(self.plan.len().saturating_sub(1)))
                        .copied()
                        .filter(|_| self.plan_age >= 1),
                    HoldCommand::Period => self
                        .period_steps
                        .and_then(|p| self.supervisor.command_before(p)),
                };
                match planned {
                    Some(u) => {
                        let u = match self.settings.rate_limit {
                            Some(rate) => u.clamp(last - rate, last + rate),
                            None => u,
                        };
                        self.supervisor.emit_planned(u, fault, dt)
                    }
                    None => self.supervisor.emit_held(fault, dt),
                }
            }
        };
        if out.fault.is_some() {
            self.faults += 1;
        }
        self.last_output = out.pwm;
        self.platform_gap = match measurement.gyro_fault(Gyro::Platform) {
            None => 0,
            Some(_) => self.platform_gap.saturating_add(1),
        };
        self.last_locked = match (estimate, self.last_locked) {
            (Some(e), _) => Some((e, 0)),
            (None, Some((e, steps))) => Some((e, steps + 1)),
            (None, None) => None,
        };
        let limit = (self.settings.platform_bridge_s / measurement.sample_period_s).floor();
        self.prediction = (self.tracked >= self.settings.warmup_steps
            && (self.platform_gap as f64) < limit)
            .then(|| self.predict_rate(out.pwm))
            .flatten();
        out
    }

    fn take_over(&mut self, previous_pwm: f64) {
        if super::is_safe_pwm(previous_pwm) {
            self.last_output = previous_pwm;
            self.supervisor.note_command(previous_pwm);
        }
    }

    fn fallback_counts(&self) -> Option<FallbackCounts> {
        Some(self.supervisor.counts())
    }

    /// The vibration estimate (the forecast rows are made from it).
    fn needs(&self) -> MeasurementNeeds {
        MeasurementNeeds {
            vibration: true,
            forecast_rows: 0,
        }
    }

    fn fault_count(&self) -> usize {
        self.faults + self.pid.fault_count()
    }

    fn predicted_platform_rate(&self) -> Option<f64> {
        self.prediction
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_are_valid_and_the_paper_preset_has_the_papers_values() {
        let paper = EmMpcSettings::preset(EmMpcPreset::Paper);
        paper.validate().unwrap();
        EmMpcSettings::preset(EmMpcPreset::Tuned)
            .validate()
            .unwrap();
        assert_eq!((paper.horizon, paper.iterations, paper.samples), (6, 5, 50));
        assert_eq!(
            (paper.alpha, paper.phi, paper.q, paper.p_level),
            (0.4, 0.02, 10.0, 0.2)
        );
        assert_eq!((paper.initial_mean, paper.initial_variance), (50.0, 50.0));
        assert_eq!(paper.bounds, BoundHandling::Dual);
    }

    #[test]
    fn invalid_settings_name_their_field() {
        type Change = fn(&mut EmMpcSettings);
        let cases: [(Change, &str); 6] = [
            (|s| s.samples = 1, "samples"),
            (|s| s.alpha = 0.0, "alpha"),
            (|s| s.q = f64::NAN, "q"),
            (|s| s.initial_mean = 70.0, "initial_mean"),
            (|s| s.rate_limit = Some(0.0), "rate_limit"),
            (|s| s.pid.kd = -1.0, "pid.kd"),
        ];
        for (change, name) in cases {
            let mut settings = EmMpcSettings::default();
            change(&mut settings);
            match settings.validate() {
                Err(EmMpcError::InvalidSetting(e)) => assert_eq!(e.field(), name),
                other => panic!("{name}: {other:?}"),
            }
        }
    }
}
