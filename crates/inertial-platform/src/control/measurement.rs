//! One measurement per control step: everything a controller may need from the two gyro
//! readings, computed once by the loop and handed to every controller.
//!
//! [`MeasurementPipeline::update`] turns the readings that close step `k - 1` into a
//! [`Measurement`] for the command of step `k`: the raw readings, the bias-corrected rates and
//! gyro-integrated angles of the platform and the base ([`IntegratedAngles`]), and, when the
//! controller asks for it ([`Controller::needs`](super::Controller::needs)), the base-vibration
//! estimate and its [`HorizonForecast`]. No controller integrates a gyro or runs a vibration
//! estimator of its own, so two controllers compared on one run see the same numbers, and a
//! fallback controller continues from the same state as the one it replaces.
//!
//! Each reading is validated first ([`ReadingValidation`]): a reading that is not finite,
//! missing (the plant says no new sample came, [`Plant::sample_freshness`]), stuck (exactly
//! repeated for longer than the gyro's noise allows), jumping (a change no physical rate of
//! the platform or the base can make in one step) or replayed (old samples again) is reported
//! on the measurement ([`Measurement::reading_fault`], [`Measurement::reading_ok`]) and kept
//! out of the integrated angles, the bias and the vibration window (a short base gap enters
//! it as the bridge's prediction, which the fit leaves out, see [`Measurement::vibration`]).
//!
//! [`Plant::sample_freshness`]: crate::plant::Plant::sample_freshness

use super::innovation::{PlatformPredictor, Prediction, PredictorInput};
use crate::error::{Result, check};
use crate::estimate::{
    GyroEstimate, GyroIntegratorSettings, IntegratedAngles, RESERVED_CALIBRATION_READINGS,
};
use crate::plant::{Gyro, GyroReadings, Plant, ReadingLimits, SampleFreshness};
use crate::vibration::{
    HorizonForecast, VibrationEstimate, VibrationEstimator, VibrationSettings, VibrationStatus,
};

/// What a controller asks the loop to compute besides the gyro angles.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct MeasurementNeeds {
    /// Estimate the base vibration every step. Default `false` (the PID and `Hold` do not
    /// need it, and it is the costly part).
    pub vibration: bool,
    /// Rows of the base-motion forecast ([`Measurement::forecast`]); row `j` is `j` steps
    /// after the readings (see [`Forecast`](sampo_core::Forecast) for the convention). A
    /// model reading one row ahead over a horizon `N` needs `N + 1`. Default 0; more than 0
    /// implies `vibration`.
    pub forecast_rows: usize,
}

impl MeasurementNeeds {
    /// The union of two controllers' needs (e.g. an MPC and the PID it falls back to).
    pub fn union(self, other: Self) -> Self {
        Self {
            vibration: self.vibration || other.vibration,
            forecast_rows: self.forecast_rows.max(other.forecast_rows),
        }
    }

    fn wants_vibration(&self) -> bool {
        self.vibration || self.forecast_rows > 0
    }
}

/// Settings of a [`MeasurementPipeline`].
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MeasurementSettings {
    /// Bias calibration and integration of both gyro channels. Default
    /// [`GyroIntegratorSettings::default`] (bias from the readings of steps 0..93, 0.02 s).
    pub gyro: GyroIntegratorSettings,
    /// The base-vibration estimator (used when a controller needs it or
    /// [`ReadingValidation::check_base_always`] is set). Default
    /// [`VibrationSettings::default`].
    pub vibration: VibrationSettings,
    /// Which readings count as bad. Default [`ReadingValidation::default`].
    pub validation: ReadingValidation,
}

/// When a gyro reading is bad: the checks of the [`MeasurementPipeline`], per gyro and step.
///
/// A reading is, in this order of precedence:
/// - **missing** when the plant says the gyro delivered no new sample;
/// - **non-finite** (NaN or infinite; a non-finite `y_p` makes both gyros' readings bad, as
///   the base reading is `y_p + y_b`; a non-finite `y_b` only the base gyro's, so the
///   platform's angle keeps being integrated through a base-gyro fault);
/// - **out of range** when its size exceeds `gyro_range_dps`: no gyro gives a reading beyond
///   its range (it clips there), whatever happened before it (the first reading of a run,
///   a reading after a long gap, where the jump rule's allowance has grown large). Treated as
///   a jump otherwise, except that such readings never make a new level;
/// - a **jump** when it differs from the last good reading of its gyro by more than
///   `max_*_acceleration_dps2 x sample period x (1 + unusable steps since that reading)`:
///   no rate of the platform or the base can change that fast (a spike, or a bias step of
///   that size; the allowance grows over missing, non-finite and stuck readings, during
///   which the rate moved unseen). A new level is accepted once `jump_confirm_steps` jumped
///   readings in a row agree with each other (each within one step's bound of the one
///   before): a persistent offset, not a spike;
/// - **stuck** when it equals the previous `stuck_steps` readings of its gyro (to 1e-9 deg/s,
///   the rounding of `y_p + y_b`).
///   A quantised gyro repeats its value now and then through noise alone, and a noise-free
///   one repeats it forever while the platform rests, so the check is armed per gyro only if
///   its longest run of exact repeats during the bias calibration (the still start of a run)
///   stayed below `stuck_steps`: the readings proved noisy enough that such a run is a fault.
///   At rest a stuck gyro is reported after the least `n` repeats whose chance `p^n` is
///   within `stuck_coincidence` (`p` its calibrated chance of a repeat), at most after
///   `stuck_steps`: `n - 1` steps after it froze (its first frozen reading equals the last
///   good one). Sooner where the readings make a
///   repeat implausible (same arming): after `moving_stuck_steps` repeats when the gyro was
///   moving (its recent step changes far above its calibration noise), and at once for the
///   base gyro when the locked vibration estimate says the reading should have moved by
///   many times the fit's residual (`forecast_stuck_sigmas`). And a single repeat once
///   repeats come far more often than the noise allows (same arming): a CUSUM over the
///   readings after fresh ones, each repeat's chance under "no fault" (at most `sqrt(2)`
///   times `p`, the most for any rate; the trusted prediction's chance of the old value
///   where smaller, as for the replay rule) against "half the readings repeat", reaching
///   `ln(1 / stuck_coincidence)`: a gyro handing out its previous sample every other
///   reading (a half-rate one) is reported within its first few repeats while it moves and
///   at every repeat after; a false report at most once in `1 / stuck_coincidence` steps on
///   average (the derivation on the channel's `repeat_evidence`). The frozen readings
///   integrated before the report are then taken back from its angle
///   ([`GyroIntegrator::retract`](crate::estimate::GyroIntegrator::retract)); the base
///   angle's are replaced by the estimate's prediction, as over a gap;
/// - a **replay** when it and the readings just before it each equal the reading the same
///   number of steps `L` (2 to `replay_window`) before them, `m` readings in a row, while
///   the readings before the run differed from those `L` before them by far more than the
///   noise (`moving_change_factor`: the signal was not `L`-periodic); `m` is set by
///   `replay_coincidence` and the gyro's calibrated chance of an exact coincidence (3 for
///   the default gyro): old samples handed out again, as an added delay of `d >= m` steps
///   does at its onset (its first `d` readings repeat the `d` before it). Sooner where
///   the readings have a trusted prediction (the model-free one of the platform reading
///   once its check is armed, the locked vibration estimate's of the base reading): a run
///   is also a replay once `replay_window - 1` times the product of its readings' chances
///   of the coincidence is at most `replay_predicted_coincidence`, each reading's chance
///   the quantum times the density of its prediction's residual (Laplace) at the old
///   value, at most `p` (a reading whose old value was many spreads from its prediction
///   is a far less likely coincidence than `p` says; the derivation on the channel's
///   `log_coincidence`). Armed as the stuck rule;
/// - **inconsistent** when, after a good (or inconsistent) reading, it differs from its
///   prediction by more than `residual_sigmas` spreads, or (the base) a CUSUM of its
///   residuals reaches `cusum_threshold_sigmas`: the platform reading against the
///   controller's model's prediction of the bias-corrected rate
///   ([`MeasurementPipeline::update_predicted`]; centre and spread running estimates from
///   the good readings' residuals, after 250 of them), the base reading against the locked
///   vibration estimate's (the spread the fit's residual rms); and the platform reading
///   against the model-free one-step prediction of
///   [`PlatformPredictor`](super::innovation::PlatformPredictor), for any controller
///   (`innovation_sigmas`; after 50 consistent residuals in a row since the last gap or
///   large residual, and after its own reports on the spike or level hypothesis of
///   `innovation_reports_in_a_row`). A bias step, a spike or a delay far outside a
///   prediction is reported at once, and every spike of a train;
///   `Measurement::residual_sigmas` gives the residual.
///
/// Not detectable from the readings alone: a bias step or spike smaller than the jump bound
/// and within the prediction's spread, or without a prediction (the PID has no model; the
/// base at rest has no locked vibration estimate); an added delay after its first `d`
/// readings (the delayed stream repeats no reading, it is a plausible signal and is
/// accepted), a delay shorter than `m` steps, and any delay of a gyro at rest (noise repeats
/// its values by chance); a stuck gyro during the calibration or on a noise-free gyro.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ReadingValidation {
    /// The most exact repeats after which a reading is stuck (`>= 2`), or 0 to switch the
    /// check off (fewer at rest when `stuck_coincidence` allows). Default 10: with the default
    /// gyro's noise a reading repeats its predecessor with a probability of about 0.09 at
    /// rest (50 seeds, the calibration period), so ten repeats in a row happen by chance
    /// about once in 10^10 steps.
    pub stuck_steps: usize,
    /// How unlikely a chance run of repeats at rest must be, per step: a gyro whose
    /// readings repeat their predecessor with chance `p` (the larger of the calibrated
    /// coincidence chance, as for `replay_coincidence`, and the fraction of calibration
    /// readings that did) is stuck after the least `n >= 2` exact repeats with
    /// `p^n <= stuck_coincidence`, if that is below `stuck_steps` (and the calibration
    /// made no such run; else after `stuck_steps`) (in (0, 1)). Also the budget of the
    /// CUSUM of isolated repeats (see the list above: its threshold is
    /// `ln(1 / stuck_coincidence)`). Default 1e-7: a false report at rest about once in 10^7
    /// steps (2.3 days at 50 Hz).
    pub stuck_coincidence: f64,
    /// Largest plausible change of the platform gyro's reading, per second, deg/s^2 (`> 0`;
    /// `inf` switches the check off). Default 25000: above what the default plant's motor
    /// at full current, friction, cogging and the stiffening cable at a 30 deg deflection
    /// can accelerate the platform by (about 21000 deg/s^2; 9300 from the motor alone); a
    /// plant with a stronger motor or less inertia needs its own bound.
    pub max_platform_acceleration_dps2: f64,
    /// Largest plausible change of the base gyro's reading, per second, deg/s^2 (`> 0`;
    /// `inf` switches the check off). Default 20000: above the peak acceleration of the
    /// harshest vibration condition the project runs (10 deg at 6.4 Hz, about 16200 deg/s^2).
    pub max_base_acceleration_dps2: f64,
    /// The gyros' output range, deg/s: a reading of larger size is out of range (`> 0`;
    /// `inf` switches the check off). Default 500, the default gyro's range
    /// ([`GyroParams::range`](crate::plant::GyroParams::range)). A closed-loop run raises it
    /// to the plant's range when the plant states one ([`ReadingValidation::covering`]).
    pub gyro_range_dps: f64,
    /// Jumped readings in a row, agreeing with each other, after which their level is
    /// accepted (`>= 1`; the same for the platform readings the model-free check reports,
    /// see `innovation_reports_in_a_row`). Default 3: two spikes of one sign and size in a row stay reported
    /// (1 in 100 steps with spikes on 20 % of them), a bias step is accepted after 3 steps.
    pub jump_confirm_steps: usize,
    /// Exact repeats after which a reading is stuck when its gyro was moving before the run
    /// (`>= 2` and at most `stuck_steps`, or 0 to switch this rule off). Default 2: a moving
    /// gyro's rate can pass through a value once (its change turning sign between two
    /// readings), but to repeat it twice the rate must stop dead, which a moving platform
    /// or base does not do in 0.04 s. Armed as the `stuck_steps` rule (only on a gyro whose
    /// calibration proved it noisy: a noise-free gyro repeats whenever its rate is steady).
    pub moving_stuck_steps: usize,
    /// When a gyro counts as moving: the rms of its last 4 step changes before the run
    /// exceeds this many times the rms step change of its calibration readings (its noise
    /// at rest) (`> 0`, finite). Default 10: then the rate turns by far more than the noise
    /// within a step, and three equal readings in a row would need it to stop dead.
    pub moving_change_factor: f64,
    /// A repeated base reading is stuck at once when the locked vibration estimate (taken
    /// at or before the run's first reading) says the reading should have changed since
    /// that first reading by more than this many times the fit's residual rms (the noise of
    /// one reading) (`> 0`; `inf` switches the rule off; it needs the vibration estimate,
    /// i.e. a controller that asks for it). Default 10: a noisy reading strays 10 rms from
    /// the fitted sinusoid essentially never; at a rate's turning point the predicted
    /// change is small and the rule waits.
    pub forecast_stuck_sigmas: f64,
    /// The longest lag of the replay rule, fresh readings (see the list above; 0 switches
    /// the rule off, else in `2..=500`, the longest delay the simulator injects). Default
    /// 16 (0.32 s): a delay of up to 16 steps is caught at its onset; a longer one replays
    /// readings older than the window (a longer window costs a scan of it per reading).
    pub replay_window: usize,
    /// How unlikely a chance replay must be: a run of `m` readings in a row, each equal to
    /// the one the same number of steps before it, is a replay once `p^m` is at most this,
    /// where `p` is the chance that two readings of one rate coincide exactly, estimated per
    /// gyro from its calibration readings (its smallest non-zero step change, the quantum,
    /// over `sqrt(2 pi)` times their rms step change) (in (0, 1)). Default 0.001: with the
    /// default gyro (`p` about 0.075) `m` = 3, so a delay of 3 or more steps is reported on
    /// its third reading; a gyro 4 times coarser and twice as noisy (`p` about 0.18) needs
    /// `m` = 5. A closed loop can make the rate periodic (the EM-MPC's command alternating
    /// between two values makes a period of 2 steps), and then noisy readings repeat the
    /// ones a period before with chance `p` each: with 0.01 (`m` = 2) `tests/faults.rs`
    /// counted 4 false replays in 72 000 fault-free EM-MPC steps, with 0.001 none.
    pub replay_coincidence: f64,
    /// How unlikely a chance replay must be where the readings have a trusted prediction,
    /// per step and over all the lags the rule scans (in (0, 1)): a run of readings each
    /// equal to the one the same number of steps before it is also a replay once
    /// `(replay_window - 1)` times the product of its readings' chances of such a
    /// coincidence is at most this, each reading's chance the chance of the old value under
    /// the reading's prediction (the model-free one for the platform, the locked vibration
    /// estimate's for the base; at most `p`, and `p` for a reading without one; see the
    /// list above). Default 1e-7, the stuck rule's budget: a false report about once in
    /// 10^7 steps.
    pub replay_predicted_coincidence: f64,
    /// A reading is **inconsistent** when it differs from its prediction by more than this
    /// many times the prediction's spread (`> 0`; `inf` switches the one-step test off): the
    /// platform reading against the controller's model
    /// ([`MeasurementPipeline::update_predicted`]; the spread a running estimate from the
    /// good readings' residuals), the base reading against the locked vibration estimate
    /// (the spread the fit's residual rms). Default 8: above the largest residuals of the
    /// fault-free runs of `tests/faults.rs` (24 EM-MPC runs of 60 s on 3 plants, at rest and
    /// under vibration: 4.66 spreads for the platform, 5.15 for the base).
    pub residual_sigmas: f64,
    /// The CUSUM of the same residuals in units of their spread: each step adds
    /// `residual / spread - cusum_drift_sigmas` (and its negative to the other sum; neither
    /// below 0), and a reading is inconsistent while a sum reaches `cusum_threshold_sigmas`
    /// (a small persistent offset) (`> 0`, finite). Used for the base only: it needs serially independent residuals, as
    /// a fit's to its own window are; a closed-loop model's errors follow the state for
    /// many steps (its CUSUM reached 545 spreads in those fault-free runs). Default
    /// 1: the classic half of the smallest offset it is for (2 spreads).
    pub cusum_drift_sigmas: f64,
    /// See `cusum_drift_sigmas` (`> 0`; `inf` switches the CUSUM off). Default 10: more than
    /// twice the largest base CUSUM of those fault-free runs (4.49); an offset of 2 spreads
    /// (about 0.1 deg/s on the default gyro) reaches it in 10 steps, 6 spreads in 2.
    pub cusum_threshold_sigmas: f64,
    /// A platform reading is also **inconsistent** when it differs from the model-free
    /// one-step prediction of [`PlatformPredictor`](super::innovation::PlatformPredictor)
    /// (a ridge regression of the reading's change on the last commands, readings and
    /// angles, fitted online to the good readings) by more than this many times its spread
    /// (the running mean size of its residuals, widened by the regressor's leverage) (`> 0`;
    /// `inf` switches the check off). It needs the applied commands
    /// ([`MeasurementPipeline::note_command`]) and gives the PID a check of its own.
    /// Default 8. The threshold widens when the good residuals' tail is heavier than this
    /// allows for: residuals beyond half of it are fitted with an exponential tail, and the
    /// threshold is where that tail's chance falls to `stuck_coincidence` (from 3 of them
    /// in the running means' memory of 500 residuals on; a platform breaking away from
    /// stiction every half period of a slow vibration). A residual beyond it right after a
    /// good one beyond half of it, of the same sign, is the onset of such a breakaway (the
    /// slip starts within a step) and is not reported; the check re-arms after it.
    pub innovation_sigmas: f64,
    /// The memory of that regression, steps: each step the earlier samples' weights are
    /// multiplied by `1 - 1 / innovation_memory_steps` (`> 1`, finite).
    pub innovation_memory_steps: f64,
    /// After a platform reading that check reported, the next ones are checked against two
    /// hypotheses: the report was a **spike** (the platform went on as predicted: a reading
    /// that fits the prediction made as if the reported readings had been their
    /// predictions is good, and the check stays armed, so a train of spikes is reported
    /// spike by spike) or a **bias step** (the readings are offset from that prediction by
    /// the same amount: `jump_confirm_steps` reported readings in a row whose residuals
    /// agree, each within `innovation_sigmas` spreads of the difference of two residuals
    /// of the one before, are a new level; the last is accepted, and the check re-arms as
    /// after a gap). A reading that fits neither is reported too, at most this many in a
    /// row; then the check stands down until it re-arms, since readings that fit no
    /// hypothesis for that long say that the regression does not describe the loop (each
    /// report holds the platform angle for the step). `>= 1`; default 3 (60 ms at 50 Hz).
    /// Not told apart: `jump_confirm_steps` spikes in a row of the same size and sign are
    /// a bias step's onset to this check, as to the others.
    pub innovation_reports_in_a_row: usize,
    /// Estimate the base vibration every step even when no controller asks for it, so that
    /// the base gyro is checked against the locked estimate (inconsistent, stuck at once,
    /// the replay chance) and bridged with it under every controller, the PID's too: a
    /// health check of both gyros whatever reads them. Default `true`. It costs one
    /// vibration analysis per step (about 18 us, `cargo bench -p inertial-platform --bench
    /// vibration`, `push_estimate_forecast`); a controller that reads no base (the PID)
    /// gives the same commands either way while no base reading is reported. `false`: the
    /// base is checked against the estimate only when a controller asks for one.
    pub check_base_always: bool,
}

/// Longest [`ReadingValidation::replay_window`]: the longest delay the simulator injects
/// ([`MAX_DELAY_STEPS`](crate::plant::faults::MAX_DELAY_STEPS)).
pub const MAX_REPLAY_WINDOW: usize = crate::plant::faults::MAX_DELAY_STEPS;

impl Default for ReadingValidation {
    fn default() -> Self {
        Self {
            stuck_steps: 10,
            stuck_coincidence: 1e-7,
            max_platform_acceleration_dps2: 25_000.0,
            max_base_acceleration_dps2: 20_000.0,
            gyro_range_dps: 500.0,
            jump_confirm_steps: 3,
            moving_stuck_steps: 2,
            moving_change_factor: 10.0,
            forecast_stuck_sigmas: 10.0,
            replay_window: 16,
            replay_coincidence: 0.001,
            replay_predicted_coincidence: 1e-7,
            residual_sigmas: 8.0,
            cusum_drift_sigmas: 1.0,
            cusum_threshold_sigmas: 10.0,
            innovation_sigmas: 8.0,
            innovation_memory_steps: 250.0,
            innovation_reports_in_a_row: 3,
            check_base_always: true,
        }
    }
}

impl ReadingValidation {
    /// Checks: `stuck_steps` 0 or `>= 2`, `moving_stuck_steps` 0 or in `2..=stuck_steps`,
    /// `jump_confirm_steps >= 1`, both accelerations, `moving_change_factor` and
    /// `forecast_stuck_sigmas` `> 0` (infinity allowed except for the factor).
    ///
    /// # Errors
    /// [`Error::InvalidSetting`](crate::Error::InvalidSetting) naming
    /// `validation.<field>`.
    pub fn validate(&self) -> Result<()> {
        check::require(
            self.stuck_steps != 1,
            "validation.stuck_steps",
            1.0,
            "must be 0 (off) or >= 2",
        )?;
        check::require(
            self.moving_stuck_steps == 0
                || (self.moving_stuck_steps >= 2
                    && (self.stuck_steps == 0 || self.moving_stuck_steps <= self.stuck_steps)),
            "validation.moving_stuck_steps",
            self.moving_stuck_steps as f64,
            "must be 0 (off) or >= 2 and <= stuck_steps",
        )?;
        check::require(
            self.moving_change_factor.is_finite() && self.moving_change_factor > 0.0,
            "validation.moving_change_factor",
            self.moving_change_factor,
            "must be finite and > 0",
        )?;
        check::require(
            self.forecast_stuck_sigmas > 0.0,
            "validation.forecast_stuck_sigmas",
            self.forecast_stuck_sigmas,
            "must be > 0 (inf: off)",
        )?;
        check::require(
            self.replay_window == 0 || (2..=MAX_REPLAY_WINDOW).contains(&self.replay_window),
            "validation.replay_window",
            self.replay_window as f64,
            "must be 0 (off) or in 2..=500",
        )?;
        check::require(
            self.stuck_coincidence > 0.0 && self.stuck_coincidence < 1.0,
            "validation.stuck_coincidence",
            self.stuck_coincidence,
            "must be in (0, 1)",
        )?;
        check::require(
            self.replay_coincidence > 0.0 && self.replay_coincidence < 1.0,
            "validation.replay_coincidence",
            self.replay_coincidence,
            "must be in (0, 1)",
        )?;
        check::require(
            self.replay_predicted_coincidence > 0.0 && self.replay_predicted_coincidence < 1.0,
            "validation.replay_predicted_coincidence",
            self.replay_predicted_coincidence,
            "must be in (0, 1)",
        )?;
        check::require(
            self.residual_sigmas > 0.0,
            "validation.residual_sigmas",
            self.residual_sigmas,
            "must be > 0 (inf: off)",
        )?;
        check::require(
            self.cusum_drift_sigmas.is_finite() && self.cusum_drift_sigmas > 0.0,
            "validation.cusum_drift_sigmas",
            self.cusum_drift_sigmas,
            "must be finite and > 0",
        )?;
        check::require(
            self.cusum_threshold_sigmas > 0.0,
            "validation.cusum_threshold_sigmas",
            self.cusum_threshold_sigmas,
            "must be > 0 (inf: off)",
        )?;
        check::require(
            self.innovation_sigmas > 0.0,
            "validation.innovation_sigmas",
            self.innovation_sigmas,
            "must be > 0 (inf: off)",
        )?;
        check::require(
            self.innovation_memory_steps.is_finite() && self.innovation_memory_steps > 1.0,
            "validation.innovation_memory_steps",
            self.innovation_memory_steps,
            "must be finite and > 1",
        )?;
        check::require(
            self.innovation_reports_in_a_row >= 1,
            "validation.innovation_reports_in_a_row",
            0.0,
            "must be >= 1",
        )?;
        check::require(
            self.jump_confirm_steps >= 1,
            "validation.jump_confirm_steps",
            0.0,
            "must be >= 1",
        )?;
        for (field, value) in [
            (
                "validation.max_platform_acceleration_dps2",
                self.max_platform_acceleration_dps2,
            ),
            (
                "validation.max_base_acceleration_dps2",
                self.max_base_acceleration_dps2,
            ),
            ("validation.gyro_range_dps", self.gyro_range_dps),
        ] {
            check::require(value > 0.0, field, value, "must be > 0 (inf: off)")?;
        }
        Ok(())
    }

    fn max_acceleration_dps2(&self, gyro: Gyro) -> f64 {
        match gyro {
            Gyro::Platform => self.max_platform_acceleration_dps2,
            Gyro::Base => self.max_base_acceleration_dps2,
        }
    }
}

/// What is wrong with a gyro reading (see [`ReadingValidation`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum ReadingFaultKind {
    /// The plant delivered no new sample.
    Missing,
    /// NaN or infinite.
    NonFinite,
    /// A change faster than the gyro's physical bound.
    Jump,
    /// Exactly repeated for longer than noise allows.
    Stuck,
    /// Larger than the gyro's range ([`ReadingValidation::gyro_range_dps`]).
    OutOfRange,
    /// Exactly repeats a reading of a few steps before while the gyro moves: old samples
    /// handed out again (an added delay at its onset).
    Replay,
    /// Far from its prediction (the controller's model, the vibration estimate), at once or
    /// persistently (a bias step).
    Inconsistent,
}

impl ReadingFaultKind {
    /// A short name for reports: `missing`, `non-finite`, `out-of-range`, `jump`, `stuck`,
    /// `replay`, `inconsistent`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Missing => "missing",
            Self::NonFinite => "non-finite",
            Self::OutOfRange => "out-of-range",
            Self::Jump => "jump",
            Self::Stuck => "stuck",
            Self::Replay => "replay",
            Self::Inconsistent => "inconsistent",
        }
    }

    /// A reading far off the last good one, beyond what the gyro could move (a jump) or
    /// give (out of range): a spike or a step, handled alike by the checks after it.
    fn is_spike(self) -> bool {
        matches!(self, Self::Jump | Self::OutOfRange)
    }
}

/// The prediction a reading was found [inconsistent](ReadingFaultKind::Inconsistent) with:
/// which of the residual checks of [`ReadingValidation`] reported it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum InconsistentWith {
    /// The controller's model (the platform gyro, when the controller supplies a
    /// prediction: the EM-MPC; [`ReadingValidation::residual_sigmas`]).
    ControllerModel,
    /// The model-free prediction of the platform reading from the last readings and commands
    /// ([`ReadingValidation::innovation_sigmas`]), for any controller.
    ModelFree,
    /// The locked base-vibration estimate (the base gyro;
    /// [`ReadingValidation::residual_sigmas`]).
    VibrationEstimate,
}

impl InconsistentWith {
    /// A short name for reports: `controller-model`, `model-free`, `vibration-estimate`.
    pub fn name(self) -> &'static str {
        match self {
            Self::ControllerModel => "controller-model",
            Self::ModelFree => "model-free",
            Self::VibrationEstimate => "vibration-estimate",
        }
    }
}

/// A bad reading: which gyro and what is wrong.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize)]
pub struct ReadingFault {
    /// The gyro.
    pub gyro: Gyro,
    /// What is wrong.
    pub kind: ReadingFaultKind,
    /// For [`ReadingFaultKind::Inconsistent`], the prediction it was inconsistent with
    /// (`None` for the other kinds: each has one rule).
    pub inconsistent_with: Option<InconsistentWith>,
}

/// How far above a plant's stated base acceleration the base's jump bound is set by
/// [`ReadingValidation::covering`]: the gyro's scale-factor error (1 % on the default gyro)
/// and noise (a few tenths of a deg/s per step against a bound of hundreds) with room to spare.
pub const BASE_ACCELERATION_MARGIN: f64 = 1.25;

impl ReadingValidation {
    /// These checks widened to what a plant states its gyros can read
    /// ([`Plant::reading_limits`](crate::plant::Plant::reading_limits)), so that no reading
    /// it can give is reported: `gyro_range_dps` raised to the plant's range,
    /// `max_base_acceleration_dps2` to [`BASE_ACCELERATION_MARGIN`] times its base's largest
    /// acceleration. Bounds are only raised (a larger one set here stays); a non-finite or
    /// negative limit changes nothing. [`run_closed_loop`](super::run_closed_loop) and the
    /// fault experiment apply it: without it a vibration that accelerates the base beyond the
    /// default bound (e.g. 3 deg at 15 Hz, about 27,000 deg/s^2) has healthy base readings
    /// reported as jumps, and the EM-MPC, which acts on the locked vibration estimate, hands
    /// over to the PID for good.
    pub fn covering(mut self, limits: ReadingLimits) -> Self {
        let raise = |bound: &mut f64, limit: f64| {
            if limit.is_finite() && limit > *bound {
                *bound = limit;
            }
        };
        raise(&mut self.gyro_range_dps, limits.gyro_range_dps);
        raise(
            &mut self.max_base_acceleration_dps2,
            BASE_ACCELERATION_MARGIN * limits.base_acceleration_dps2,
        );
        self
    }
}

impl MeasurementSettings {
    /// These settings with the validation [covering](ReadingValidation::covering) what
    /// `plant` states its gyros can read (unchanged for a plant that states nothing).
    pub fn for_plant<P: Plant + ?Sized>(mut self, plant: &P) -> Self {
        if let Some(limits) = plant.reading_limits() {
            self.validation = self.validation.covering(limits);
        }
        self
    }

    /// Checks both parts.
    ///
    /// # Errors
    /// [`Error::InvalidSetting`](crate::Error::InvalidSetting) for the gyro settings,
    /// [`Error::Vibration`](crate::Error::Vibration) for the vibration settings.
    pub fn validate(&self) -> Result<()> {
        self.gyro.validate()?;
        self.vibration.validate()?;
        self.validation.validate()
    }
}

/// What the controller of step `k` knows: the readings that closed step `k - 1` and what the
/// loop derived from them.
#[derive(Debug, Clone, PartialEq)]
pub struct Measurement {
    /// The step the command is for (`k >= 1`).
    pub k: usize,
    /// The raw readings.
    pub readings: GyroReadings,
    /// Time between readings, s (the control step).
    pub sample_period_s: f64,
    /// Platform gyro: calibrating, or the bias-corrected rate (deg/s) and integrated angle
    /// (deg). On a bad platform reading ([`Measurement::gyro_fault`]) the angle is held and
    /// the rate is 0.
    pub platform: GyroEstimate,
    /// Base gyro (`y_p + y_b`), as `platform`, except that through a bad base reading, when
    /// the vibration estimate was locked at the last good one (a controller asked for it),
    /// the angle goes on with the estimate's predicted reading (for up to 2 s; the rate is
    /// then the predicted one).
    pub base: GyroEstimate,
    /// The base-vibration estimate, when a controller asked for it (or
    /// [`ReadingValidation::check_base_always`]) and the estimator's window
    /// holds enough good readings (`None` otherwise, e.g. for 1.5 s after a gap in the
    /// window). A bad base reading that the bridge covers, while the platform reading is
    /// good, enters the window as the bridge's prediction, imputed, within
    /// [`VibrationSettings::max_imputed_share`] of the window (the estimate is fitted to the
    /// measured samples only and keeps its lock); any other bad base reading is a gap.
    pub vibration: Option<VibrationEstimate>,
    /// The first bad reading of this step (the platform gyro's before the base gyro's),
    /// `None` when both are good; see [`ReadingValidation`].
    pub reading_fault: Option<ReadingFault>,
    gyro_faults: [Option<ReadingFaultKind>; 2],
    bridged: [bool; 2],
    residuals: [Option<f64>; 2],
    innovation: Option<(f64, f64)>,
    forecast: HorizonForecast,
}

impl Measurement {
    /// Whether both readings are finite. A finite reading may still be bad: a controller
    /// should act on [`Measurement::reading_ok`].
    pub fn is_finite(&self) -> bool {
        self.readings.is_finite()
    }

    /// Whether both readings passed the [`ReadingValidation`] (finite, fresh, not stuck, no
    /// implausible jump): the one predicate a controller or a supervisor asks before it uses
    /// the readings.
    pub fn reading_ok(&self) -> bool {
        self.reading_fault.is_none()
    }

    /// What is wrong with `gyro`'s reading, `None` if it is good. A bad platform reading
    /// leaves the base estimate usable and vice versa.
    pub fn gyro_fault(&self, gyro: Gyro) -> Option<ReadingFaultKind> {
        self.gyro_faults[gyro as usize]
    }

    /// Whether `gyro`'s reading was bad and its estimate goes on with a prediction instead
    /// of being held: the base's with the locked vibration estimate, the platform's with
    /// the controller's model ([`MeasurementPipeline::update_predicted`]), or without one
    /// during a run of reports of the model-free check with its prediction
    /// ([`ReadingValidation::innovation_reports_in_a_row`]).
    pub fn bridged(&self, gyro: Gyro) -> bool {
        self.bridged[gyro as usize]
    }

    /// `gyro`'s reading minus its prediction, in units of the prediction's spread (see
    /// [`ReadingValidation::residual_sigmas`]); `None` without a prediction (the platform's
    /// needs a controller with a model, the base's a locked vibration estimate) or while the
    /// spread is being learnt.
    pub fn residual_sigmas(&self, gyro: Gyro) -> Option<f64> {
        self.residuals[gyro as usize]
    }

    /// The platform reading minus the model-free one-step prediction, in units of its
    /// spread (see [`ReadingValidation::innovation_sigmas`]); `None` without a prediction
    /// (no commands noted, a bad reading among the last two) or while the spread is learnt.
    pub fn innovation_sigmas(&self) -> Option<f64> {
        self.innovation.map(|(z, _)| z)
    }

    /// The spread of the model-free one-step prediction of the platform reading, deg/s (the
    /// unit of [`Measurement::innovation_sigmas`]), with it.
    pub fn innovation_spread_dps(&self) -> Option<f64> {
        self.innovation.map(|(_, spread)| spread)
    }

    /// The vibration estimate if it is [`VibrationStatus::Locked`].
    pub fn locked_vibration(&self) -> Option<&VibrationEstimate> {
        self.vibration
            .as_ref()
            .filter(|e| e.status == VibrationStatus::Locked)
    }

    /// The base-motion forecast from [`Measurement::vibration`] (row `j` is `j` steps after
    /// the readings; row 0 is the estimate at the readings themselves), with the rows the
    /// controller asked for; all zero while `vibration` is `None`.
    pub fn forecast(&self) -> &HorizonForecast {
        &self.forecast
    }
}

/// Computes one [`Measurement`] per control step. Every buffer is allocated by
/// [`new`](Self::new); [`update`](Self::update) does not allocate.
#[derive(Debug, Clone)]
pub struct MeasurementPipeline {
    angles: IntegratedAngles,
    vibration: Option<VibrationEstimator>,
    validation: ReadingValidation,
    calibration_samples: usize,
    checks: [ChannelCheck; 2],
    residual_checks: [ResidualCheck; 2],
    /// The model-free one-step predictor of the platform reading and its residual test.
    predictor: PlatformPredictor,
    innovation_check: ResidualCheck,
    /// Consistent model-free residuals in a row (the check reports after
    /// [`INNOVATION_REARM_STEPS`] of them).
    innovation_consistent: usize,
    /// The platform readings that check just reported, until a reading tells a spike from
    /// a new level.
    reported: Option<ReportedRun>,
    /// The locked vibration estimate at the last good base reading that was not a repeat of
    /// its predecessor, and the steps since it (a gap is bridged with its prediction).
    bridge: Option<VibrationEstimate>,
    bridge_steps: usize,
    /// Bad platform readings in a row.
    platform_gap: usize,
    /// The last base reading was bad, and the current run of equal base readings began with
    /// a good one after a bad one (a gap): a gyro that froze during the gap hands out a
    /// stale value from before it first, which repeats no reading and passes.
    base_was_bad: bool,
    base_run_after_gap: bool,
    /// The base readings just reported as inconsistent, in a row, whose residuals agree with
    /// each other (a new level, see [`BaseLevel`]).
    base_level: BaseLevel,
    measurement: Measurement,
}

/// A run of base readings reported as inconsistent with the vibration estimate whose
/// residuals agree with each other (each within `residual_sigmas` spreads of the difference
/// of two readings, `sqrt(2)` times the fit's residual rms, of the one before): after
/// `jump_confirm_steps` of them the offset is a new level of the gyro (a bias step), not a
/// spike, and the reading is accepted: it enters the vibration window as measured, and the
/// fit takes the level in as the window fills with it (until then the readings are checked
/// against the estimate as it learns the level, and a run may start again). Spikes of a
/// random sign, or with good readings between them, never make such a run.
#[derive(Debug, Clone, Copy, Default)]
struct BaseLevel {
    run: usize,
    last_residual_dps: f64,
}

/// Platform readings the model-free check reported in a row, and the predictor the next
/// reading is checked with ([`ReadingValidation::innovation_reports_in_a_row`]).
#[derive(Debug, Clone)]
struct ReportedRun {
    /// The predictor fed the predictions in place of the reported readings: its prediction
    /// is the next reading's if the reports were spikes (the platform went on as predicted).
    clean: PlatformPredictor,
    /// The last report's residual from the clean prediction, deg/s (scaled to leverage
    /// 0), and the reports in a row before it whose residuals agree with it (a new level).
    residual: f64,
    level_run: usize,
    reports: usize,
}

/// Consistent model-free residuals in a row, since the last large one and the last gap,
/// before one beyond [`ReadingValidation::innovation_sigmas`] is reported (1 s): one that
/// follows large ones, or a gap's transient, is the regression's error, not the gyro's.
const INNOVATION_REARM_STEPS: usize = 50;

/// Longest base-gyro gap bridged with the vibration estimate's prediction, steps (2 s: a
/// phase error of 0.01 Hz grows to 0.13 rad over it); the base angle is held after it.
const BRIDGE_MAX_STEPS: usize = 100;

impl MeasurementPipeline {
    /// A pipeline computing what `needs` asks for. For a plant that states what its gyros can
    /// read, pass `settings.for_plant(&plant)` ([`MeasurementSettings::for_plant`]), as
    /// [`run_closed_loop`](super::run_closed_loop) does: otherwise a faster vibration than the
    /// defaults cover looks like jumps.
    ///
    /// # Errors
    /// From [`MeasurementSettings::validate`].
    pub fn new(settings: MeasurementSettings, needs: MeasurementNeeds) -> Result<Self> {
        settings.validate()?;
        let vibration = (needs.wants_vibration() || settings.validation.check_base_always)
            .then(|| VibrationEstimator::new(settings.vibration))
            .transpose()?;
        Ok(Self {
            angles: IntegratedAngles::new(settings.gyro)?,
            vibration,
            validation: settings.validation,
            calibration_samples: settings.gyro.calibration_samples,
            checks: [(); 2].map(|_| {
                ChannelCheck::new(
                    settings.validation.replay_window,
                    settings.gyro.calibration_samples,
                )
            }),
            residual_checks: [ResidualCheck::default(); 2],
            predictor: PlatformPredictor::new(settings.validation.innovation_memory_steps),
            innovation_check: ResidualCheck::default(),
            innovation_consistent: 0,
            reported: None,
            bridge: None,
            bridge_steps: 0,
            platform_gap: 0,
            base_was_bad: false,
            base_run_after_gap: false,
            base_level: BaseLevel::default(),
            measurement: Measurement {
                k: 0,
                readings: GyroReadings { y_p: 0.0, y_b: 0.0 },
                sample_period_s: settings.gyro.sample_period_s,
                platform: GyroEstimate::Calibrating,
                base: GyroEstimate::Calibrating,
                vibration: None,
                reading_fault: None,
                gyro_faults: [None; 2],
                bridged: [false; 2],
                residuals: [None; 2],
                innovation: None,
                forecast: HorizonForecast::new(needs.forecast_rows),
            },
        })
    }

    /// Forgets every reading (keeps the settings and the buffers).
    pub fn reset(&mut self) {
        self.angles.reset();
        for check in &mut self.checks {
            check.reset();
        }
        self.residual_checks = [ResidualCheck::default(); 2];
        self.predictor.reset();
        self.innovation_check = ResidualCheck::default();
        self.innovation_consistent = 0;
        self.reported = None;
        self.bridge = None;
        self.bridge_steps = 0;
        self.platform_gap = 0;
        self.base_was_bad = false;
        self.base_run_after_gap = false;
        self.base_level = BaseLevel::default();
        if let Some(estimator) = &mut self.vibration {
            estimator.clear();
        }
        let m = &mut self.measurement;
        m.k = 0;
        m.readings = GyroReadings { y_p: 0.0, y_b: 0.0 };
        m.platform = GyroEstimate::Calibrating;
        m.base = GyroEstimate::Calibrating;
        m.vibration = None;
        m.reading_fault = None;
        m.gyro_faults = [None; 2];
        m.bridged = [false; 2];
        m.residuals = [None; 2];
        m.innovation = None;
        m.forecast.clear();
    }

    /// The command (PWM) applied over the step whose closing readings the next
    /// [`update`](Self::update) takes: the model-free prediction of the platform reading
    /// reads it ([`ReadingValidation::innovation_sigmas`]); without it that check is off for
    /// the next reading.
    pub fn note_command(&mut self, pwm: f64) {
        self.predictor.note_command(pwm);
        if let Some(run) = &mut self.reported {
            run.clean.note_command(pwm);
        }
    }

    /// The latest measurement.
    pub fn measurement(&self) -> &Measurement {
        &self.measurement
    }

    /// Takes the readings that closed step `k - 1` (both gyros sampled anew) and returns the
    /// measurement for step `k`; [`update_sample`](Self::update_sample) with
    /// [`SampleFreshness::BOTH`].
    pub fn update(&mut self, readings: GyroReadings, k: usize) -> &Measurement {
        self.update_sample(readings, SampleFreshness::BOTH, k)
    }

    /// Takes the readings that closed step `k - 1`, with which gyros sampled anew
    /// ([`Plant::sample_freshness`](crate::plant::Plant::sample_freshness)), and returns the
    /// measurement for step `k`.
    ///
    /// Each reading is validated ([`ReadingValidation`]). A bad one does not enter its gyro's
    /// integrator (during the calibration it uses up its slot without entering the bias, so
    /// the calibration stays within the quiet start; later the angle is held, the rate is 0; a bad base
    /// reading is bridged with the locked vibration estimate's prediction, see
    /// [`Measurement::base`]); a bad base
    /// reading enters the vibration window as the bridge's prediction (imputed, see
    /// [`Measurement::vibration`]) or as a gap (its time base must stay right), which
    /// yields no estimate until it has left the window. Good readings are processed exactly
    /// as without validation.
    pub fn update_sample(
        &mut self,
        readings: GyroReadings,
        fresh: SampleFreshness,
        k: usize,
    ) -> &Measurement {
        self.update_predicted(readings, fresh, k, None)
    }

    /// [`update_sample`](Self::update_sample) with the controller's prediction of the
    /// bias-corrected platform rate at these readings
    /// ([`Controller::predicted_platform_rate`](super::Controller::predicted_platform_rate)):
    /// a bad platform reading is then bridged, the prediction integrated in place of it (the
    /// measurement's rate is the prediction; [`Measurement::bridged`]), for at most 2 s of
    /// consecutive bad readings. A good reading ignores it.
    pub fn update_predicted(
        &mut self,
        readings: GyroReadings,
        fresh: SampleFreshness,
        k: usize,
        platform_rate_dps: Option<f64>,
    ) -> &Measurement {
        // The base reading is `y_p + y_b`: a non-finite `y_p` spoils both, a non-finite `y_b`
        // only the base (the platform gyro is read directly, and losing its rate for the gap
        // would lose the platform's angle for good).
        let platform = if readings.y_p.is_finite() {
            readings.y_p
        } else {
            f64::NAN
        };
        let base = if readings.is_finite() {
            readings.base_rate()
        } else {
            f64::NAN
        };
        let values = [platform, base];
        // The base reading's forecast: the bridge estimate and this reading's steps after it.
        let forecast = self
            .bridge
            .filter(|_| self.bridge_steps < BRIDGE_MAX_STEPS)
            .map(|estimate| (estimate, self.bridge_steps + 1));
        // The model-free prediction of the platform reading, from the last two good readings
        // of both gyros and the commands after them.
        let tracking = self.angles.platform.is_tracking() && self.angles.base.is_tracking();
        let innovation = self.predictor.predict().filter(|_| tracking);
        // The predictions the replay rule trusts: the model-free one once its check is armed
        // (its spread learnt, the regression describing the loop), the base's from the
        // locked estimate of the previous reading (as its residual check).
        let platform_prediction = innovation
            .filter(|_| self.innovation_consistent >= INNOVATION_REARM_STEPS)
            .filter(|_| self.reported.is_none())
            .and_then(|p| {
                let (centre, spread) = self.innovation_check.centre_spread()?;
                let widen = (1.0 + p.leverage).sqrt();
                Some(ReadingPrediction {
                    centre_dps: p.reading_dps + centre * widen,
                    spread_dps: spread * widen,
                })
            });
        let base_prediction = forecast
            .filter(|&(_, steps)| steps == 1 && self.residual_checks[1].ready)
            .map(|(estimate, steps)| ReadingPrediction {
                centre_dps: estimate.measured_rate_at(steps as f64 * estimate.sample_period_s),
                spread_dps: estimate.quality.residual_rms_dps,
            });
        let predictions = [platform_prediction, base_prediction]
            .map(|p| p.filter(|p| p.spread_dps > 0.0 && p.spread_dps.is_finite()));
        let mut faults = [None; 2];
        for gyro in Gyro::BOTH {
            let i = gyro as usize;
            let context = CheckContext {
                validation: &self.validation,
                gyro,
                calibration_samples: self.calibration_samples,
                period_s: self.measurement.sample_period_s,
                forecast: if gyro == Gyro::Base { forecast } else { None },
                prediction: predictions[i],
            };
            faults[i] = self.checks[i].check(values[i], fresh.of(gyro), &context);
        }
        // The readings that passed against their predictions: the platform's from the
        // controller's model (of the bias-corrected rate), the base's from the locked
        // vibration estimate (of the reading itself, with the fit's residual as spread).
        let platform_residual = platform_rate_dps
            .filter(|r| r.is_finite() && self.angles.platform.is_tracking())
            .map(|r| (values[0] - self.angles.platform.bias_dps() - r, None));
        // Only against the estimate of the previous reading: the fit's residual rms is the
        // spread of a reading about it at its own window's end, while the error of a
        // prediction further out grows with the estimate's age (its frequency error turns
        // into phase; an estimate kept over a gap is older). The estimate is renewed after a
        // reading found inconsistent or jumping too (it entered the window imputed, which the
        // fit leaves out), so a train of spikes is checked reading by reading; after a gap of
        // another kind the check waits for the estimate to be renewed.
        let base_residual = forecast
            .filter(|&(_, steps)| steps == 1)
            .map(|(estimate, steps)| {
                let tau_s = steps as f64 * estimate.sample_period_s;
                (
                    values[1] - estimate.measured_rate_at(tau_s),
                    Some(estimate.quality.residual_rms_dps),
                )
            });
        let mut residuals = [None; 2];
        let mut inconsistent_with = [None; 2];
        for (i, residual) in [platform_residual, base_residual].into_iter().enumerate() {
            let check = &mut self.residual_checks[i];
            match (faults[i], residual) {
                // Only after a reading that was good or itself inconsistent: after a gap of
                // another kind the prediction went on without readings (a bridge), and its
                // error is not the residual's spread.
                (None, Some((residual, spread))) if check.ready => {
                    let (z, fault) = check.check(
                        residual,
                        spread,
                        self.validation.residual_sigmas,
                        &self.validation,
                    );
                    residuals[i] = z;
                    let confirmed = match (fault, spread) {
                        (true, Some(spread)) if i == Gyro::Base as usize => {
                            self.base_level.confirm(residual, spread, &self.validation)
                        }
                        _ => false,
                    };
                    if confirmed {
                        // A new level: accepted as a reading (measured in the window, whose
                        // fit takes it in as it fills with it), the sums restart.
                        check.restart();
                    } else if fault {
                        faults[i] = Some(ReadingFaultKind::Inconsistent);
                        inconsistent_with[i] = Some(if i == Gyro::Base as usize {
                            InconsistentWith::VibrationEstimate
                        } else {
                            InconsistentWith::ControllerModel
                        });
                        self.checks[i].note_inconsistent();
                    }
                }
                _ => check.restart(),
            }
        }
        if faults[1] != Some(ReadingFaultKind::Inconsistent) {
            self.base_level = BaseLevel::default();
        }
        // The bridge's prediction of a bad base reading (the base angle goes on with it,
        // below). While the platform reading is good the model-free check of it goes on too,
        // with the bridged reading as the base's input (its error, the fit's residual, is a
        // fraction of the prediction's spread), so a platform spike during a base fault (or a
        // glitch on both gyros) is still reported.
        let bridged_base = faults[1].and(bridged_base_reading(
            self.bridge,
            self.bridge_steps.saturating_add(1),
        ));
        let base_bridge = bridged_base.filter(|_| faults[0].is_none());
        // The model-free check: the prediction the reading is learnt with if it is good, and
        // the run of reports it continues (with the clean prediction fed in its place).
        let (innovation_z, learn_with, run) =
            self.check_innovation(values[0], innovation, &mut faults, tracking, base_bridge);
        if faults[0] == Some(ReadingFaultKind::Inconsistent) && inconsistent_with[0].is_none() {
            // Not the controller's model (the model-free check runs only on readings no other
            // check reported).
            inconsistent_with[0] = Some(InconsistentWith::ModelFree);
        }
        // Ready for the next reading: its own reading good or inconsistent (not a gap of
        // another kind), and for the platform the base's good and its vibration estimate
        // current (locked or quiet) too: the model's prediction reads the base's forecast,
        // and one made from a bridged base or an old estimate is not the residual's spread.
        let usable = |i: usize| matches!(faults[i], None | Some(ReadingFaultKind::Inconsistent));
        // The base check also after a jump (a spike above the bound): its reading is imputed
        // and the estimate renewed, as after an inconsistent one.
        let base_ready = usable(1) || faults[1].is_some_and(ReadingFaultKind::is_spike);
        let ready = [usable(0) && faults[1].is_none(), base_ready];
        let m = &mut self.measurement;
        m.k = k;
        m.readings = readings;
        m.gyro_faults = faults;
        m.residuals = residuals;
        m.innovation = innovation_z;
        m.reading_fault = Gyro::BOTH.into_iter().find_map(|gyro| {
            faults[gyro as usize].map(|kind| ReadingFault {
                gyro,
                kind,
                inconsistent_with: inconsistent_with[gyro as usize],
            })
        });
        // A gyro just found frozen: the frozen readings integrated before the run was long
        // enough to tell are taken back (a frozen rate integrated for stuck_steps - 1 steps
        // is a large angle error; holding the angle over them is a bounded one).
        let mut retract = [0, 1].map(|i| std::mem::take(&mut self.checks[i].retract));
        if retract[0] > 0 {
            m.platform = self.angles.platform.retract(values[0], retract[0]);
        }
        let base_bridge_estimate = self.bridge.filter(|_| self.bridge_steps < BRIDGE_MAX_STEPS);
        // A base run found frozen whose first reading followed a gap: the gyro may have
        // frozen during the gap, at a value from before it, and that first reading (which
        // repeated nothing, so passed) is taken back too. With the bridge it is replaced by
        // the prediction, which is right whether the reading was stale or not (the error is
        // the prediction's); a stale one is a step of the base angle (up to twice the rate
        // amplitude times the step) that moves the model's relative angle for good.
        if faults[1] == Some(ReadingFaultKind::Stuck)
            && std::mem::take(&mut self.base_run_after_gap)
        {
            retract[1] += usize::from(base_bridge_estimate.is_some());
        }
        if retract[1] > 0 {
            m.base = self.angles.base.retract(values[1], retract[1]);
            // The frozen readings taken back are replaced by what the base did meanwhile,
            // as the estimate from before the freeze predicts (the bridge is not renewed
            // during a run of repeats, so it is that estimate, `bridge_steps` old; it may be
            // the run's first reading's own, 0 steps before it).
            if let Some(estimate) = base_bridge_estimate {
                let first = (self.bridge_steps + 1).saturating_sub(retract[1]);
                for step in first..=self.bridge_steps {
                    let tau_s = step as f64 * estimate.sample_period_s;
                    m.base = self.angles.base.bridge(estimate.measured_rate_at(tau_s));
                }
            }
        }
        self.platform_gap = if faults[0].is_none() {
            0
        } else {
            self.platform_gap.saturating_add(1)
        };
        let prediction = platform_rate_dps
            .filter(|r| r.is_finite() && self.platform_gap <= BRIDGE_MAX_STEPS)
            .filter(|_| self.angles.platform.is_tracking());
        // Without the controller's prediction, a reading in a run of the model-free check's
        // is bridged with its clean prediction (of the reading, the bias included): the
        // platform goes on moving while the spikes are left out.
        let clean_reading = run.as_ref().map(|&(_, clean)| clean);
        m.bridged = [
            faults[0].is_some() && (prediction.is_some() || clean_reading.is_some()),
            false,
        ];
        m.platform = match (faults[0], prediction) {
            (None, _) => self.angles.platform.update(values[0]),
            // During the calibration a bad reading uses up its slot (without entering the
            // bias): the calibration is the quiet start's readings, and a gap must not push
            // it into the vibration after it.
            (Some(_), _) if !self.angles.platform.is_tracking() => {
                self.angles.platform.update(f64::NAN)
            }
            // The controller's model says how the platform moved: its rate is integrated
            // (as a reading: the bias added back for the integrator to take off).
            (Some(_), Some(rate)) => self
                .angles
                .platform
                .bridge(rate + self.angles.platform.bias_dps()),
            (Some(_), None) => match clean_reading {
                Some(reading) => self.angles.platform.bridge(reading),
                None => held(m.platform),
            },
        };
        // Steps since the bridge estimate's last reading.
        self.bridge_steps = self.bridge_steps.saturating_add(1);
        m.base = match (faults[1], bridged_base) {
            (None, _) => self.angles.base.update(values[1]),
            (Some(_), _) if !self.angles.base.is_tracking() => self.angles.base.update(f64::NAN),
            // The base vibrates as the locked estimate says: its predicted reading keeps
            // the base angle going through the gap (a held angle would lose the base's
            // motion for good, and the model reads the relative angle).
            (Some(_), Some(predicted)) => {
                m.bridged[1] = true;
                self.angles.base.bridge(predicted)
            }
            (Some(_), None) => held(m.base),
        };
        // The calibration's last step: a glitch the bias left out leaves the noise figures.
        let bands = [&self.angles.platform, &self.angles.base].map(|g| g.calibration_band());
        for (check, band) in self.checks.iter_mut().zip(bands) {
            if let Some(band) = band.filter(|_| check.seen == self.calibration_samples) {
                check.leave_out_calibration_outside(band);
            }
        }
        // A fresh reading that repeats none begins a run (a missing one continues it): the
        // run's first reading is one to take back only if it was integrated.
        if fresh.of(Gyro::Base) && self.checks[1].repeats == 0 {
            self.base_run_after_gap = faults[1].is_none() && self.base_was_bad;
        }
        self.base_was_bad = faults[1].is_some();
        if let Some(estimator) = &mut self.vibration {
            // Imputed only while the platform reading is good: with both gyros bridged nothing
            // measured is left to act on, and the lock, the MPC's licence to act, goes.
            let imputable = bridged_base.filter(|_| faults[0].is_none());
            let imputed = push_base_sample(estimator, values[1], faults[1].is_none(), imputable);
            m.vibration = estimator.estimate().ok();
            // A gap is bridged from the locked estimate of the last good reading that moved:
            // a repeated one may be the first of a frozen run, whose readings (in the window)
            // spoil the estimate before the run is long enough to be called stuck. While the
            // window holds an earlier gap (no estimate) the older estimate goes on serving,
            // up to `BRIDGE_MAX_STEPS` old; a still base ends the bridge (held is right).
            // A reading off its prediction (inconsistent, or a jump), imputed, renews it too:
            // the fit leaves the imputed sample out and is as current as the window.
            let off_prediction = imputed
                && faults[1]
                    .is_some_and(|kind| kind == ReadingFaultKind::Inconsistent || kind.is_spike());
            if (faults[1].is_none() || off_prediction) && self.checks[1].repeats == 0 {
                match m.vibration.map(|e| e.status) {
                    Some(VibrationStatus::Locked) => {
                        self.bridge = m.vibration;
                        self.bridge_steps = 0;
                    }
                    Some(VibrationStatus::Quiet) => self.bridge = None,
                    _ => {}
                }
            }
            match &m.vibration {
                Some(estimate) => estimate.forecast_into(&mut m.forecast),
                None => m.forecast.clear(),
            }
        }
        let current = self.vibration.is_none()
            || m.vibration.is_some_and(|e| {
                matches!(e.status, VibrationStatus::Locked | VibrationStatus::Quiet)
            });
        // The inputs of the next prediction: readings that were good or only inconsistent
        // (a bias step's offset reading is the level the next ones continue from); learnt
        // from only when good.
        let good = faults[0].is_none() && faults[1].is_none() && tracking;
        let input = PredictorInput {
            platform_dps: values[0],
            base_dps: base_bridge.unwrap_or(values[1]),
            platform_deg: self.angles.platform.angle_deg(),
            base_deg: self.angles.base.angle_deg(),
        };
        self.predictor.push(
            input,
            usable(0) && (usable(1) || base_bridge.is_some()) && tracking,
            learn_with.filter(|_| good),
        );
        self.reported = run.map(|(mut run, clean)| {
            let input = PredictorInput {
                platform_dps: clean,
                ..input
            };
            run.clean.push(input, true, None);
            run
        });
        self.residual_checks[0].ready = ready[0] && current;
        self.residual_checks[1].ready = ready[1];
        &self.measurement
    }

    /// The model-free check of the platform reading `reading` (the reading's faults so far
    /// in `faults`; a report is added there): its residual in spreads and the spread, the
    /// prediction to learn from if the reading is good, and the run of reports it opens or
    /// continues with the clean prediction to feed in place of the reading
    /// ([`ReadingValidation::innovation_reports_in_a_row`]).
    #[allow(clippy::type_complexity)]
    fn check_innovation(
        &mut self,
        reading: f64,
        innovation: Option<Prediction>,
        faults: &mut [Option<ReadingFaultKind>; 2],
        tracking: bool,
        base_bridge: Option<f64>,
    ) -> (
        Option<(f64, f64)>,
        Option<Prediction>,
        Option<(ReportedRun, f64)>,
    ) {
        let reported = self.reported.take();
        // The last good residual, only for a fresh prediction right after it.
        let last_sigmas = std::mem::take(&mut self.innovation_check.last_sigmas);
        let armed = reported.is_some() || self.innovation_consistent >= INNOVATION_REARM_STEPS;
        let base_known = faults[1].is_none() || base_bridge.is_some();
        if faults[0].is_some_and(ReadingFaultKind::is_spike) && base_known && armed && tracking {
            // A spike above the jump bound: the run goes on with its clean prediction in
            // its place, so that one large spike among smaller ones does not stand the
            // check down. (After the other faults, a replay, a frozen or missing reading,
            // the loop may be in a transient: the check re-arms.)
            let mut run = reported.unwrap_or_else(|| ReportedRun {
                clean: self.predictor.clone(),
                residual: f64::NAN,
                level_run: 0,
                reports: 0,
            });
            let clean = run.clean.predict();
            if let Some(p) =
                clean.filter(|_| run.reports < self.validation.innovation_reports_in_a_row)
            {
                run.reports += 1;
                run.residual = f64::NAN;
                run.level_run = 0;
                return (None, None, Some((run, p.reading_dps)));
            }
            self.innovation_consistent = 0;
            return (None, innovation, None);
        }
        if faults[0].is_some() || !base_known {
            // A gap (or a report of another check) the run does not bridge: the loop after
            // it may be in a transient the regression has not seen; consistent readings
            // must show first that it describes the loop again.
            self.innovation_consistent = 0;
            return (None, innovation, None);
        }
        // The threshold, widened when the good residuals' tail is heavy.
        let sigmas = self.innovation_check.tail_threshold(
            self.validation.innovation_sigmas,
            self.validation.stuck_coincidence,
        );
        let tail_level = TAIL_LEVEL * self.validation.innovation_sigmas;
        // The residual scaled to the spread of a regressor of leverage 0.
        let scaled =
            |p: &Prediction, reading: f64| (reading - p.reading_dps) / (1.0 + p.leverage).sqrt();
        let spread = self.innovation_check.spread();
        // The residual in spreads and the spread of the prediction (deg/s), `chained`
        // times the one-step spread.
        let with_spread = |z: Option<f64>, p: &Prediction, chained: f64| {
            z.zip(spread)
                .map(|(z, spread)| (z, spread * chained * (1.0 + p.leverage).sqrt()))
        };
        if let Some(mut run) = reported {
            let Some(p) = run.clean.predict().filter(|_| tracking) else {
                self.innovation_consistent = 0;
                return (None, innovation, None);
            };
            let spike = scaled(&p, reading);
            // The clean prediction stands on `reports` predictions in place of readings:
            // the rate's error is the sum of that many one-step errors and its own.
            let chained = ((run.reports + 1) as f64).sqrt();
            let z = self.innovation_check.sigmas(spike / chained);
            // The residuals of a new level agree: their difference (centred on 0) has the
            // spread of two.
            let agrees = spread.is_some_and(|spread| {
                (spike - run.residual).abs() <= sigmas * std::f64::consts::SQRT_2 * spread
            });
            run.level_run = if agrees { run.level_run + 1 } else { 1 };
            run.residual = spike;
            if z.is_some_and(|z| z.abs() <= sigmas) {
                // The reports were spikes: the platform went on as predicted. The clean
                // predictor takes over and the check stays armed.
                let (z, _) =
                    self.innovation_check
                        .check(spike / chained, None, sigmas, &self.validation);
                if let Some(z) = z {
                    self.innovation_check
                        .learn_tail(z, self.validation.innovation_sigmas);
                }
                self.predictor = run.clean;
                self.innovation_consistent = self.innovation_consistent.saturating_add(1);
                (with_spread(z, &p, chained), Some(p), None)
            } else if run.level_run >= self.validation.jump_confirm_steps {
                // A new level (a bias step): the readings carry it, and the check re-arms
                // after consistent readings, as after a gap. Not learnt from: the
                // predictor's inputs straddle the step.
                self.innovation_consistent = 0;
                (with_spread(z, &p, chained), None, None)
            } else if run.reports < self.validation.innovation_reports_in_a_row {
                // Another spike, or a level still to be confirmed.
                faults[0] = Some(ReadingFaultKind::Inconsistent);
                self.checks[0].note_inconsistent();
                run.reports += 1;
                (
                    with_spread(z, &p, chained),
                    None,
                    Some((run, p.reading_dps)),
                )
            } else {
                // Readings that fit no hypothesis: the regression does not describe the
                // loop; the check stands down until it re-arms.
                self.innovation_consistent = 0;
                (with_spread(z, &p, chained), innovation, None)
            }
        } else if let Some(p) = innovation {
            let residual = scaled(&p, reading);
            let (z, fault) = self
                .innovation_check
                .check(residual, None, sigmas, &self.validation);
            if let Some(z) = z.filter(|_| !fault) {
                self.innovation_check
                    .learn_tail(z, self.validation.innovation_sigmas);
                self.innovation_check.last_sigmas = z;
            }
            // The onset of a transient the regression cannot foresee: a platform breaking
            // away from stiction starts to slip within a step, so the first residual of the
            // change in its acceleration is a part of the next (a good one beyond the tail
            // level, then one beyond the threshold of the same sign; 4.4 and 15 spreads on
            // the coarse gyro's plant at 2 deg, 0.3 Hz). Not reported: the check re-arms.
            let onset = z.is_some_and(|z| last_sigmas.abs() > tail_level && last_sigmas * z > 0.0);
            // Reported only after a stretch of consistent readings: residuals that stay
            // large mean that the regression does not describe the loop at the moment (a
            // limit cycle, a saturated command), not that the gyro is wrong.
            let run = if fault && !onset && self.innovation_consistent >= INNOVATION_REARM_STEPS {
                faults[0] = Some(ReadingFaultKind::Inconsistent);
                self.checks[0].note_inconsistent();
                let run = ReportedRun {
                    clean: self.predictor.clone(),
                    residual,
                    level_run: 1,
                    reports: 1,
                };
                Some((run, p.reading_dps))
            } else {
                self.innovation_consistent = if fault {
                    0
                } else {
                    self.innovation_consistent
                        .saturating_add(usize::from(z.is_some()))
                };
                None
            };
            (with_spread(z, &p, 1.0), Some(p), run)
        } else {
            self.innovation_consistent = 0;
            (None, None, None)
        }
    }
}

/// The base reading the bridge estimate predicts `steps` after its last reading, while it is
/// at most `BRIDGE_MAX_STEPS` old: the prediction's phase error grows with time.
fn bridged_base_reading(bridge: Option<VibrationEstimate>, steps: usize) -> Option<f64> {
    bridge
        .filter(|_| steps <= BRIDGE_MAX_STEPS)
        .map(|estimate| estimate.measured_rate_at(steps as f64 * estimate.sample_period_s))
}

/// Records the step's base sample in the vibration window: a good reading as it is; a bad one
/// that the bridge covers (`prediction`) as the bridge's prediction, while the imputed samples
/// stay within `VibrationSettings::max_imputed_share` of the window (the estimate, fitted to
/// the measured samples only, then keeps its lock through a short gap); otherwise a gap, which
/// yields no estimate until it has left the window.
/// Returns whether the sample was imputed.
fn push_base_sample(
    estimator: &mut VibrationEstimator,
    reading: f64,
    good: bool,
    prediction: Option<f64>,
) -> bool {
    match (good, prediction) {
        (true, _) => {
            estimator.push(reading);
            false
        }
        (false, Some(predicted)) => estimator.push_imputed(predicted),
        (false, None) => {
            estimator.push(f64::NAN);
            false
        }
    }
}

impl BaseLevel {
    /// Counts a base reading found inconsistent with residual `residual_dps` (the fit's
    /// residual rms `spread_dps`); whether it completes a new level (the run is then over).
    fn confirm(
        &mut self,
        residual_dps: f64,
        spread_dps: f64,
        validation: &ReadingValidation,
    ) -> bool {
        let tolerance = validation.residual_sigmas * std::f64::consts::SQRT_2 * spread_dps;
        let agrees = self.run > 0 && (residual_dps - self.last_residual_dps).abs() <= tolerance;
        self.run = if agrees { self.run + 1 } else { 1 };
        self.last_residual_dps = residual_dps;
        if self.run >= validation.jump_confirm_steps {
            *self = Self::default();
            true
        } else {
            false
        }
    }
}

/// Two readings this close are the same value: the base reading `y_p + y_b` of a frozen
/// base gyro differs from step to step by the rounding of the sum alone, far below any gyro's
/// quantum.
const REPEAT_TOLERANCE_DPS: f64 = 1e-9;

/// Step changes before a run of repeats whose rms tells whether the gyro was moving
/// ([`ReadingValidation::moving_change_factor`]): 0.08 s.
const MOTION_HISTORY: usize = 4;

/// The share of repeated readings the CUSUM of isolated repeats tests for
/// ([`ChannelCheck::repeat_evidence`]): a gyro handing out its previous sample every other
/// reading. One that does so more often is found sooner (and its runs of repeats by the stuck
/// rule), one that does so less often later.
const REPEAT_SHARE: f64 = 0.5;

/// What a [`ChannelCheck`] needs besides the reading.
struct CheckContext<'a> {
    validation: &'a ReadingValidation,
    gyro: Gyro,
    calibration_samples: usize,
    period_s: f64,
    /// The base reading's forecast: the bridge estimate and this reading's steps after it.
    forecast: Option<(VibrationEstimate, usize)>,
    /// A trusted prediction of this reading, for the replay rule's coincidence chance.
    prediction: Option<ReadingPrediction>,
}

/// A prediction of a reading with the spread of its residual (a Gaussian), deg/s.
#[derive(Debug, Clone, Copy, PartialEq)]
struct ReadingPrediction {
    centre_dps: f64,
    spread_dps: f64,
}

/// The log of the chance that a reading predicted by `prediction` falls on the quantisation
/// cell (width `quantum`) of `value`, bounded above: the cell's width times the density at
/// its point nearest the centre, the density a Laplace one with the prediction's mean
/// absolute residual (its spread over `sqrt(pi / 2)`), see [`ChannelCheck::log_coincidence`].
fn log_cell_chance(value: f64, prediction: ReadingPrediction, quantum: f64) -> f64 {
    let mean_abs = prediction.spread_dps / (std::f64::consts::PI / 2.0).sqrt();
    let distance = ((value - prediction.centre_dps).abs() - 0.5 * quantum).max(0.0);
    (quantum / (2.0 * mean_abs)).ln() - distance / mean_abs
}

/// The validation state of one gyro.
#[derive(Debug, Clone, Default)]
struct ChannelCheck {
    /// The last fresh finite readings (a ring of `replay_window + 4` slots, newest at
    /// `history_head`; `history_len` of them filled), for the replay rule.
    history: Vec<f64>,
    replay_window: usize,
    history_head: usize,
    history_len: usize,
    /// The current run of replayed readings: its length and its lag.
    replay_run: usize,
    replay_lag: usize,
    /// The current replay run began while the readings differed from those its lag before
    /// them by far more than the noise.
    replay_moving: bool,
    /// The natural logarithm of the current run's chance: the sum over its readings of the
    /// log of each one's chance of coinciding by chance (see
    /// [`ChannelCheck::log_coincidence`]).
    replay_log_chance: f64,
    /// Steps seen (the readings of the first `calibration_samples` are the calibration's).
    seen: usize,
    /// The previous fresh reading and how many fresh readings in a row equalled it.
    previous: Option<f64>,
    repeats: usize,
    /// The longest run of repeats during the calibration.
    calibration_repeats: usize,
    /// Calibration readings that repeated their predecessor exactly.
    calibration_repeat_count: usize,
    /// The last good reading, and the steps since it without a usable reading (missing,
    /// non-finite, stuck), over which the rate may have moved unseen.
    last_good: Option<f64>,
    gap_steps: usize,
    /// Both before the latest good reading (to take it back when it is found inconsistent).
    undo_good: (Option<f64>, usize),
    /// The latest run of jumps that agree with each other: its length and last reading.
    jump_run: usize,
    jump_last: Option<f64>,
    /// Readings of the current run of repeats that passed as good after the calibration
    /// (integrated before the run was long enough to be called stuck).
    run_passed: usize,
    /// Set when a run is first called stuck: how many of its readings were integrated, to be
    /// taken back by the pipeline.
    retract: usize,
    /// Sum of the squared step changes of the calibration readings, and their count.
    calibration_change_sq: f64,
    /// The smallest non-zero step change of the calibration readings (the gyro's quantum,
    /// as far as they show it).
    calibration_min_change: Option<f64>,
    calibration_changes: usize,
    /// The calibration's step changes as (the reading before, the reading), in order: at
    /// the calibration's end those of a glitch the bias left out leave these figures too.
    calibration_pairs: Vec<(f64, f64)>,
    /// The latest step changes `|reading - previous|` of fresh finite readings (a ring).
    recent_changes: [f64; MOTION_HISTORY],
    recent_count: usize,
    /// The last reading was found bad after it entered the ring: the change from it is
    /// left out too (a spike is no evidence that the gyro moves).
    skip_change: bool,
    /// The ring's value the last reading's change replaced, while it is there.
    replaced_change: Option<f64>,
    /// The current run of repeats began while the gyro was moving (see
    /// [`ReadingValidation::moving_change_factor`]).
    run_moving: bool,
    /// Steps since the current run's first reading (missing ones included).
    run_steps: usize,
    /// The CUSUM of the isolated repeats, natural log, in `[0, ln(1 / stuck_coincidence)]`
    /// (see [`ChannelCheck::repeat_evidence`]).
    repeat_cusum: f64,
}

impl ChannelCheck {
    /// A fresh state whose replay history holds `replay_window` readings (allocated here
    /// only).
    fn new(replay_window: usize, calibration_samples: usize) -> Self {
        let size = if replay_window == 0 {
            0
        } else {
            replay_window + MOTION_HISTORY
        };
        let reserved = calibration_samples.min(RESERVED_CALIBRATION_READINGS);
        Self {
            history: vec![0.0; size],
            replay_window,
            calibration_pairs: Vec::with_capacity(reserved),
            ..Self::default()
        }
    }

    /// Forgets every reading, keeping the buffers.
    fn reset(&mut self) {
        let history = std::mem::take(&mut self.history);
        let mut calibration_pairs = std::mem::take(&mut self.calibration_pairs);
        calibration_pairs.clear();
        *self = Self {
            history,
            replay_window: self.replay_window,
            calibration_pairs,
            ..Self::default()
        };
    }

    /// The end of a calibration whose bias left readings outside `(low, high)` out (a
    /// glitch): the noise figures (rms and smallest step change, repeats) are taken again
    /// from the step changes between readings inside it, so that a glitch's large changes
    /// do not make the gyro look noisier than it is (which would make the later rules that
    /// scale with that noise wait longer).
    fn leave_out_calibration_outside(&mut self, (low, high): (f64, f64)) {
        let inside = |v: f64| (low..=high).contains(&v);
        let kept = |&&(before, after): &&(f64, f64)| inside(before) && inside(after);
        if self.calibration_pairs.iter().all(|pair| kept(&pair)) {
            return;
        }
        self.calibration_change_sq = 0.0;
        self.calibration_changes = 0;
        self.calibration_repeat_count = 0;
        self.calibration_min_change = None;
        let pairs = std::mem::take(&mut self.calibration_pairs);
        for &(before, after) in pairs.iter().filter(kept) {
            self.note_calibration_change((after - before).abs());
        }
        self.calibration_pairs = pairs;
    }

    /// A calibration reading's step change enters the noise figures.
    fn note_calibration_change(&mut self, change: f64) {
        self.calibration_change_sq += change * change;
        if change <= REPEAT_TOLERANCE_DPS {
            self.calibration_repeat_count += 1;
        } else {
            self.calibration_min_change = Some(
                self.calibration_min_change
                    .map_or(change, |least| least.min(change)),
            );
        }
        self.calibration_changes += 1;
    }

    /// The lag (in `2..=replay_window` fresh readings back) of the most recent earlier
    /// reading that `value` repeats exactly, preferring `preferred` (the current run's lag);
    /// `None` when it repeats none. Lag 1, the predecessor, is the stuck rule's.
    fn replayed_lag(&self, value: f64, preferred: usize) -> Option<usize> {
        let same = |lag: usize| (value - self.reading_back(lag)).abs() <= REPEAT_TOLERANCE_DPS;
        let longest = self.history_len.min(self.replay_window);
        if preferred >= 2 && preferred <= longest && same(preferred) {
            return Some(preferred);
        }
        (2..=longest).find(|&lag| same(lag))
    }

    /// The reading just passed was found inconsistent with its prediction afterwards: it is
    /// not the last good one (a gap for the jump bound).
    fn note_inconsistent(&mut self) {
        let (last_good, gap_steps) = self.undo_good;
        self.last_good = last_good;
        self.gap_steps = gap_steps.saturating_add(1);
        self.forget_change();
    }

    /// The reading just passed was bad (a jump, inconsistent): its step changes, into it
    /// and out of it, are no evidence of motion (for the moving stuck rule), and a later
    /// reading equal to it is no replay of a delivered one (spikes of one size coincide).
    fn forget_change(&mut self) {
        if !self.history.is_empty() && self.history_len > 0 {
            self.history[self.history_head] = f64::NAN;
        }
        if let Some(replaced) = self.replaced_change.take() {
            self.recent_count -= 1;
            self.recent_changes[self.recent_count % MOTION_HISTORY] = replaced;
        }
        self.skip_change = true;
    }

    /// Whether the last [`MOTION_HISTORY`] readings (before this one) differ from the ones
    /// `lag` readings before them by an rms above `moving_change_factor` times the
    /// calibration's rms step change: the signal is not `lag`-periodic (a platform following
    /// a vibration of that period repeats its rate every period, up to the noise), so an
    /// exact repeat at that lag is improbable.
    fn moved_over(&self, lag: usize, validation: &ReadingValidation) -> bool {
        let Some(rms) = self.calibration_rms() else {
            return false;
        };
        if self.history_len < lag + MOTION_HISTORY {
            return false;
        }
        // Over the pairs of readings that were not found bad (those are NaN in the history).
        let (sum_sq, pairs) = (1..=MOTION_HISTORY)
            .map(|j| self.reading_back(j) - self.reading_back(j + lag))
            .filter(|d| d.is_finite())
            .fold((0.0, 0_usize), |(sum, n), d| (sum + d * d, n + 1));
        if pairs == 0 {
            return false;
        }
        let moved = (sum_sq / pairs as f64).sqrt();
        rms > 0.0 && moved > validation.moving_change_factor * rms
    }

    /// The fresh finite reading `back` readings ago in the replay history (1 = the newest;
    /// `back` at most its length).
    fn reading_back(&self, back: usize) -> f64 {
        let n = self.history.len();
        self.history[(self.history_head + n - (back - 1)) % n]
    }

    /// The rms step change of the calibration readings; `None` before any.
    fn calibration_rms(&self) -> Option<f64> {
        (self.calibration_changes > 0)
            .then(|| (self.calibration_change_sq / self.calibration_changes as f64).sqrt())
    }

    /// Appends a fresh finite reading to the replay history.
    fn remember(&mut self, value: f64) {
        let n = self.history.len();
        if n == 0 {
            return;
        }
        self.history_head = (self.history_head + 1) % n;
        self.history[self.history_head] = value;
        self.history_len = (self.history_len + 1).min(n);
    }

    fn check(
        &mut self,
        value: f64,
        fresh: bool,
        context: &CheckContext<'_>,
    ) -> Option<ReadingFaultKind> {
        let calibration_samples = context.calibration_samples;
        self.run_steps = self.run_steps.saturating_add(1);
        let fault = self.classify(value, fresh, context);
        if self.repeats == 0 {
            self.run_passed = 0;
        }
        match fault {
            None => {
                if self.repeats > 0 && self.seen > calibration_samples {
                    self.run_passed += 1;
                }
                self.undo_good = (self.last_good, self.gap_steps);
                self.last_good = Some(value);
                self.gap_steps = 0;
            }
            Some(kind) if kind.is_spike() => self.forget_change(),
            Some(kind) => {
                // The run's first stuck reading: its earlier readings were the frozen value too.
                if kind == ReadingFaultKind::Stuck {
                    self.retract = std::mem::take(&mut self.run_passed);
                }
                self.gap_steps = self.gap_steps.saturating_add(1);
            }
        }
        if fault != Some(ReadingFaultKind::Jump) {
            self.jump_run = 0;
            self.jump_last = None;
        }
        fault
    }

    fn classify(
        &mut self,
        value: f64,
        fresh: bool,
        context: &CheckContext<'_>,
    ) -> Option<ReadingFaultKind> {
        let &CheckContext {
            validation,
            gyro,
            calibration_samples,
            period_s,
            forecast,
            prediction,
        } = context;
        // Steps, fresh or not: the calibration is the quiet start's readings, whatever a
        // dropout in it leaves of them.
        self.seen = self.seen.saturating_add(1);
        if !fresh {
            return Some(ReadingFaultKind::Missing);
        }
        let calibrating = self.seen <= calibration_samples;
        let previous_repeats = self.repeats;
        let change = self
            .previous
            .map(|previous| (value - previous).abs())
            .filter(|c| c.is_finite());
        self.repeats = if change.is_some_and(|c| c <= REPEAT_TOLERANCE_DPS) {
            self.repeats.saturating_add(1)
        } else {
            0
        };
        let before = self.previous.replace(value);
        if self.repeats == 0 {
            self.run_steps = 0;
        } else if self.repeats == 1 {
            self.run_moving = self.was_moving(validation);
        }
        let change = change.filter(|_| !std::mem::take(&mut self.skip_change));
        self.replaced_change = None;
        if let Some(change) = change {
            if calibrating {
                if let Some(before) = before {
                    self.calibration_pairs.push((before, value));
                }
                self.note_calibration_change(change);
            }
            let slot = &mut self.recent_changes[self.recent_count % MOTION_HISTORY];
            self.replaced_change = Some(std::mem::replace(slot, change));
            self.recent_count = self.recent_count.saturating_add(1);
        }
        if calibrating {
            self.calibration_repeats = self.calibration_repeats.max(self.repeats);
        }
        if !value.is_finite() {
            return Some(ReadingFaultKind::NonFinite);
        }
        // The replay rule: this reading against the delivered readings before it.
        match self.replayed_lag(value, self.replay_lag) {
            Some(lag) if self.replay_run > 0 && lag == self.replay_lag => {
                self.replay_run = self.replay_run.saturating_add(1);
                self.replay_log_chance += self.log_coincidence(value, prediction);
            }
            Some(lag) => {
                self.replay_run = 1;
                self.replay_lag = lag;
                self.replay_moving = self.moved_over(lag, validation);
                self.replay_log_chance = self.log_coincidence(value, prediction);
            }
            None => {
                self.replay_run = 0;
                self.replay_lag = 0;
                self.replay_log_chance = 0.0;
            }
        }
        self.remember(value);
        if value.abs() > validation.gyro_range_dps {
            return Some(ReadingFaultKind::OutOfRange);
        }
        let per_step = validation.max_acceleration_dps2(gyro) * period_s;
        if let Some(good) = self.last_good
            && (value - good).abs() > per_step * (1 + self.gap_steps) as f64
        {
            // A new level is accepted once enough jumped readings agree with each other.
            let agrees = self
                .jump_last
                .is_some_and(|last| (value - last).abs() <= per_step);
            self.jump_run = if agrees { self.jump_run + 1 } else { 1 };
            self.jump_last = Some(value);
            if self.jump_run < validation.jump_confirm_steps {
                return Some(ReadingFaultKind::Jump);
            }
        }
        let n = self.stuck_run_needed(validation);
        let armed = n > 0 && !calibrating && self.calibration_repeats < n;
        let repeats_too_often =
            armed && self.repeat_evidence(before, previous_repeats, prediction, validation);
        let armed = armed && self.repeats > 0;
        if armed
            && (self.repeats >= n
                || repeats_too_often
                || (validation.moving_stuck_steps > 0
                    && self.run_moving
                    && self.repeats >= validation.moving_stuck_steps)
                || self.forecast_says_moved(forecast, validation, period_s))
        {
            return Some(ReadingFaultKind::Stuck);
        }
        let noisy = validation.stuck_steps > 0
            && !calibrating
            && self.calibration_repeats < validation.stuck_steps;
        if noisy
            && self.replay_moving
            && self.replay_run > 0
            && (self
                .replay_run_needed(validation)
                .is_some_and(|m| self.replay_run >= m)
                || self.replay_unlikely(validation))
        {
            return Some(ReadingFaultKind::Replay);
        }
        None
    }

    /// Whether the rms of the last [`MOTION_HISTORY`] step changes before this reading's (a
    /// repeat) exceeded `moving_change_factor` times the calibration's rms step change.
    fn was_moving(&self, validation: &ReadingValidation) -> bool {
        let Some(rms) = self.calibration_rms() else {
            return false;
        };
        if self.recent_count < MOTION_HISTORY {
            return false;
        }
        // This reading's own change (0) is not in the ring yet.
        let recent = self.recent_changes.iter().map(|c| c * c).sum::<f64>() / MOTION_HISTORY as f64;
        rms > 0.0 && recent.sqrt() > validation.moving_change_factor * rms
    }

    /// The chance that a reading coincides exactly with another of the same rate, from the
    /// calibration readings: the quantum over `sqrt(2 pi)` times their rms step change (the
    /// density of the difference of two noisy readings at 0); `None` when the calibration
    /// showed no noise or no quantum.
    fn coincidence_chance(&self) -> Option<f64> {
        let rms = self.calibration_rms()?;
        let quantum = self.calibration_min_change?;
        let p = quantum / ((2.0 * std::f64::consts::PI).sqrt() * rms);
        (p > 0.0 && p.is_finite()).then_some(p)
    }

    /// The log of the chance that the reading `value`, equal to the one `replay_lag` back,
    /// took that value by chance, given the readings before it.
    ///
    /// Under "no fault", a reading is the rate plus noise, quantised. With a prediction of
    /// it from the readings before (centre `c`, residual spread `s`), the chance that it
    /// lands exactly on the quantisation cell of a given old value `v` is the residual's
    /// probability over that cell: about `quantum x f(v - c)`, `f` the residual's density.
    /// Bounded above by the cell's width times the density at the cell's point nearest `c`,
    /// and the density taken as the Laplace one with the residual's mean absolute size
    /// `b = s / sqrt(pi / 2)` (the running spread is that mean size, scaled), `f(x) =
    /// exp(-|x| / b) / (2 b)`: heavier tails than a Gaussian's (the model-free residuals of
    /// the clean runs reach 6.2 spreads, which a Gaussian gives once in 2 x 10^9 residuals,
    /// of about 10^5 there), so a reading
    /// a few spreads off is not taken for an impossible one. It is further capped at the
    /// one-rate chance `p` (the coincidence of two noisy readings of one rate,
    /// [`coincidence_chance`](Self::coincidence_chance)), so a periodic rate whose
    /// prediction says "as `L` steps before" (the EM-MPC's 2-periodic command) is judged as
    /// by `p` alone; without a trusted prediction the chance is `p` (the rule as before).
    ///
    /// A run's chance is the sum of these logs over its readings: by the chain rule the
    /// chance of the joint event is the product of each reading's chance given the readings
    /// before it, which is what the one-step prediction conditions on (it takes the run's
    /// earlier readings as its inputs). Under "no fault", `1 / product` over a growing run
    /// is a martingale of mean 1 (each factor is the reading's chance of exactly that
    /// event), so the chance that a run at a given lag ever gets as unlikely as `a` is at
    /// most `a` (Ville's inequality). The rule scans `replay_window - 1` lags at every
    /// reading; a run at any of them is a report, so the budget is shared over them
    /// (Bonferroni: `(replay_window - 1) x product <= replay_predicted_coincidence`): the
    /// chance of a false report starting at a given reading is at most that budget, if the
    /// predictions' spreads are honest (docs/reliability.md compares the coincidences the
    /// chances predict with those seen in clean runs).
    fn log_coincidence(&self, value: f64, prediction: Option<ReadingPrediction>) -> f64 {
        // `coincidence_chance` is `Some` only with a calibrated quantum.
        let (Some(p), Some(quantum)) = (self.coincidence_chance(), self.calibration_min_change)
        else {
            return 0.0;
        };
        match prediction {
            Some(pr) => log_cell_chance(value, pr, quantum).min(p.ln()),
            None => p.ln(),
        }
    }

    /// The fraction of the calibration's step changes that were exact repeats; `None`
    /// before any.
    fn calibration_repeat_fraction(&self) -> Option<f64> {
        (self.calibration_changes > 0)
            .then(|| self.calibration_repeat_count as f64 / self.calibration_changes as f64)
    }

    /// The exact repeats after which a reading is stuck at rest: the least `n >= 2` with
    /// `p^n <= stuck_coincidence`, `p` the larger of the calibrated coincidence chance and
    /// the fraction of calibration readings that repeated their predecessor, if that is
    /// below `stuck_steps` and the calibration made no run of `n` repeats; else
    /// `stuck_steps` (0: off).
    fn stuck_run_needed(&self, validation: &ReadingValidation) -> usize {
        let cap = validation.stuck_steps;
        if cap == 0 {
            return 0;
        }
        let observed = self.calibration_repeat_fraction();
        let Some(p) = self
            .coincidence_chance()
            .map(|p| observed.map_or(p, |o| p.max(o)))
            .filter(|&p| p < 1.0)
        else {
            return cap;
        };
        let n = (validation.stuck_coincidence.ln() / p.ln()).ceil();
        if !(n.is_finite() && n >= 0.0) {
            return cap;
        }
        let n = (n as usize).max(2);
        if n < cap && self.calibration_repeats < n {
            n
        } else {
            cap
        }
    }

    /// The chance that a reading equals its predecessor `previous` by chance, given the
    /// readings before it, bounded above: the largest chance of it for any rate, `sqrt(2)`
    /// times the calibrated coincidence chance `p` (the quantum times the peak density of
    /// one reading's noise, whose rms is the calibration's rms step change over `sqrt(2)`:
    /// the rate's own motion, spread over the noise, only lowers the density at any value),
    /// or the fraction of calibration readings that repeated their predecessor if larger;
    /// with a trusted prediction, its chance of the cell of `previous` if smaller (as for
    /// the replay rule, [`log_coincidence`](Self::log_coincidence)). `None` without a
    /// calibrated quantum.
    fn repeat_chance(&self, previous: f64, prediction: Option<ReadingPrediction>) -> Option<f64> {
        let (p, quantum) = self.coincidence_chance().zip(self.calibration_min_change)?;
        let observed = self.calibration_repeat_fraction().unwrap_or(0.0);
        let bound = (std::f64::consts::SQRT_2 * p).max(observed);
        let predicted = prediction.map_or(bound, |pr| log_cell_chance(previous, pr, quantum).exp());
        // At or above the fault's share a repeat says nothing either way (the ratios are 1);
        // capped there, a chance of exactly 1 cannot make them 0 / 0.
        let chance = bound.min(predicted).min(REPEAT_SHARE);
        (chance.is_finite() && chance > 0.0).then_some(chance)
    }

    /// Adds this reading (a repeat of its predecessor `previous` or not; `previous_repeats`
    /// the repeats in a row that `previous` ended) to the CUSUM of the isolated repeats and
    /// says whether this reading is a repeat and the sum is at `ln(1 / stuck_coincidence)`:
    /// the gyro repeats its readings far more often than their noise allows. A gyro handing
    /// out its previous sample every other reading (a half-rate one) makes single repeats,
    /// the runs the stuck rules never see.
    ///
    /// Each reading after a fresh (non-repeated) one adds the log of the ratio of its chance
    /// under "half the readings repeat" to its chance under "no fault": a repeat `ln(r / c)`,
    /// any other reading `ln((1 - r) / (1 - c))`, `c` its
    /// [`repeat_chance`](Self::repeat_chance) and `r` the larger of 1/2 and `c` (no evidence
    /// where noise alone repeats that often); a reading after a repeat adds nothing (the
    /// alternative is "isolated repeats": the readings of a run are the stuck rules'). The
    /// sum restarts at 0 when it falls below (Page's CUSUM) and when a run of 2 or more
    /// repeats ends. Under "no fault" `c` bounds each reading's chance of a repeat given the
    /// readings before, so every product of ratios from a start is a supermartingale, and
    /// the mean time to a false report is at least `1 / stuck_coincidence` steps (Lorden's
    /// bound, through the Shiryaev-Roberts sum): the stuck rule's budget, for any rate. The
    /// sum is kept at most at the threshold, so each repeat of a half-rate gyro is reported
    /// while it goes on (at the threshold a repeat adds at least `ln(1/2 / c) > 0` and the
    /// fresh reading after it nothing), and it falls below within a few readings of its end.
    fn repeat_evidence(
        &mut self,
        previous: Option<f64>,
        previous_repeats: usize,
        prediction: Option<ReadingPrediction>,
        validation: &ReadingValidation,
    ) -> bool {
        let Some(c) = previous
            .filter(|v| v.is_finite())
            .and_then(|v| self.repeat_chance(v, prediction))
        else {
            return false;
        };
        // A run of repeats is the stuck rules' fault: once it ends the sum starts over (so a
        // frozen gyro's run found here at its first repeat does not carry its evidence to
        // the healthy readings after it).
        if self.repeats == 0 && previous_repeats >= 2 {
            self.repeat_cusum = 0.0;
        }
        // After a repeat the alternative is "no fault" (the ratio 1): isolated repeats are
        // tested here, runs of them by the stuck rules.
        let r = if previous_repeats > 0 {
            c
        } else {
            REPEAT_SHARE.max(c)
        };
        let ratio = if self.repeats > 0 {
            (r / c).ln()
        } else {
            ((1.0 - r) / (1.0 - c)).ln()
        };
        let threshold = -validation.stuck_coincidence.ln();
        self.repeat_cusum = (self.repeat_cusum + ratio).clamp(0.0, threshold);
        self.repeats > 0 && self.repeat_cusum >= threshold
    }

    /// The replayed readings in a row after which a run is a replay: the least `m` with
    /// `p^m <= replay_coincidence`, `p` the chance that two readings of one rate coincide
    /// (the calibration's quantum over `sqrt(2 pi)` times its rms step change, the density
    /// of the difference of two noisy readings at 0); `None` (the rule unarmed) when the
    /// calibration showed no noise or no quantum, or `p >= 1`.
    fn replay_run_needed(&self, validation: &ReadingValidation) -> Option<usize> {
        let p = self.coincidence_chance()?;
        if p >= 1.0 {
            return None;
        }
        let m = (validation.replay_coincidence.ln() / p.ln()).ceil();
        // `m` is finite and >= 1 (both logarithms negative); bounded by the window anyway.
        Some((m.max(1.0) as usize).min(MAX_REPLAY_WINDOW))
    }

    /// Whether the current run's chance, times the lags scanned, is within
    /// `replay_predicted_coincidence`.
    fn replay_unlikely(&self, validation: &ReadingValidation) -> bool {
        let lags = self.replay_window.saturating_sub(1).max(1) as f64;
        self.replay_log_chance + lags.ln() <= validation.replay_predicted_coincidence.ln()
    }

    /// Whether the vibration estimate `forecast` (with this reading's steps after its last
    /// sample) says the reading should have changed since the run's first reading by more
    /// than `forecast_stuck_sigmas` times the fit's residual rms.
    fn forecast_says_moved(
        &self,
        forecast: Option<(VibrationEstimate, usize)>,
        validation: &ReadingValidation,
        period_s: f64,
    ) -> bool {
        let Some((estimate, steps)) = forecast else {
            return false;
        };
        // The estimate must predate the run's first reading (it is the bridge, not renewed
        // during a run, so it does unless the run started before it).
        let Some(first) = steps.checked_sub(self.run_steps) else {
            return false;
        };
        let predicted = estimate.measured_rate_at(steps as f64 * period_s)
            - estimate.measured_rate_at(first as f64 * period_s);
        predicted.abs() > validation.forecast_stuck_sigmas * estimate.quality.residual_rms_dps
    }
}

/// Residuals before a running spread is trusted, and the time constant of its running mean,
/// steps (5 and 10 s). A closed loop's residuals are not stationary (the controller hands
/// over, the vibration estimate locks); with 50 (1 s) a spread learnt in a run's first
/// seconds was too small for the residuals after a handover (tests/faults.rs: readings
/// after a model fault called inconsistent).
const RESIDUAL_WARMUP: usize = 250;
const RESIDUAL_SPREAD_STEPS: f64 = 500.0;

/// The model-free check's tail level, a share of its threshold
/// ([`ReadingValidation::innovation_sigmas`]): half, 4 spreads at the default, which a normal
/// residual exceeds with chance 6e-5. A good residual beyond it of the sign of the next
/// reading's is also the onset the check does not report on (`check_innovation`).
const TAIL_LEVEL: f64 = 0.5;

/// Residuals beyond the tail level, in the memory of the running means
/// ([`RESIDUAL_SPREAD_STEPS`]), before their tail widens the threshold
/// ([`ResidualCheck::tail_threshold`]).
const TAIL_MIN_EXCEEDANCES: f64 = 3.0;

/// The residual test of one gyro: a one-step threshold and a two-sided CUSUM of the
/// residuals in units of their spread ([`ReadingValidation::residual_sigmas`]).
#[derive(Debug, Clone, Copy, Default)]
struct ResidualCheck {
    /// Running means of the good readings' residual and of its distance from that mean
    /// (for a prediction without a spread of its own: a model's systematic error at the
    /// current operating point is its centre, not a fault), and how many entered them.
    mean: f64,
    mean_abs: f64,
    count: usize,
    /// The CUSUMs of positive and negative offsets, in spreads (at most the threshold).
    high: f64,
    low: f64,
    /// The previous reading was good or inconsistent (not a gap of another kind).
    ready: bool,
    /// The model-free check's tail ([`ResidualCheck::tail_threshold`]): running means, over
    /// the good residuals, of the share beyond the tail level and of the excess over it, in
    /// spreads.
    tail_share: f64,
    tail_excess: f64,
    /// The model-free check's last good residual in spreads (0 after any other reading),
    /// for its onset rule (see `check_innovation`).
    last_sigmas: f64,
}

impl ResidualCheck {
    /// The residual in spreads (`None` while the running spread is learnt) and whether the
    /// reading is inconsistent. `spread`: the prediction's own, else the running one.
    fn check(
        &mut self,
        residual: f64,
        spread: Option<f64>,
        threshold_sigmas: f64,
        validation: &ReadingValidation,
    ) -> (Option<f64>, bool) {
        if !residual.is_finite() {
            return (None, false);
        }
        let running = self.centre_spread();
        let given = spread.map(|spread| (0.0, spread));
        let Some((centre, spread)) = given.or(running).filter(|(_, s)| *s > 0.0 && s.is_finite())
        else {
            self.learn(residual);
            return (None, false);
        };
        let z = (residual - centre) / spread;
        // The CUSUM needs serially independent residuals: a fit's to its own window's
        // readings (the base's), not a closed-loop model's, whose errors follow the state
        // for many steps (tests/faults.rs measured its CUSUM at up to 545 spreads in
        // fault-free runs).
        let h = if given.is_some() {
            validation.cusum_threshold_sigmas
        } else {
            f64::INFINITY
        };
        // A residual beyond the one-step threshold is reported on its own and left out of the
        // sums: they are for small persistent offsets, and a spike's thousand spreads, clamped
        // at the threshold, would carry a sum to it for the next small residual of its sign.
        let outlier = z.abs() > threshold_sigmas;
        if !outlier {
            let kappa = validation.cusum_drift_sigmas;
            self.high = (self.high + z - kappa).clamp(0.0, h.min(f64::MAX));
            self.low = (self.low - z - kappa).clamp(0.0, h.min(f64::MAX));
        }
        let fault = outlier || self.high >= h || self.low >= h;
        if !fault {
            self.learn(residual);
        }
        (Some(z), fault)
    }

    /// A residual in running spreads from the running centre (as
    /// [`check`](Self::check) without a spread of its own), without learning it; `None` while
    /// they are learnt.
    fn sigmas(&self, residual: f64) -> Option<f64> {
        let (centre, spread) = self.centre_spread()?;
        (spread > 0.0 && spread.is_finite() && residual.is_finite())
            .then(|| (residual - centre) / spread)
    }

    /// The running centre and spread, `None` while they are learnt.
    fn centre_spread(&self) -> Option<(f64, f64)> {
        self.spread().map(|spread| (self.mean, spread))
    }

    /// The running spread, `None` while it is learnt (the mean |residual| of a normal
    /// residual is sqrt(2 / pi) of its standard deviation).
    fn spread(&self) -> Option<f64> {
        (self.count >= RESIDUAL_WARMUP).then(|| self.mean_abs * (std::f64::consts::PI / 2.0).sqrt())
    }

    /// The model-free check's threshold, in spreads, for `sigmas`
    /// ([`ReadingValidation::innovation_sigmas`]): `sigmas` itself while the good residuals'
    /// tail is normal, wider once it is heavy. The residuals beyond the tail level `u`
    /// (half of `sigmas`) are modelled as an exponential tail, the classic peaks over a
    /// threshold: a share `p` of the readings exceeds `u`, by `beta` spreads on average, so
    /// a residual exceeds `u + x` with chance `p exp(-x / beta)`, which is `budget` at
    /// `x = beta ln(p / budget)`. A normal residual's tail is far inside `sigmas` (8 at the
    /// default: `p` = 6e-5, `beta` = 1 / u, `u + x` under 6); a platform that breaks away from
    /// stiction every half period of a slow vibration (residuals of 4-10 spreads on 4 % of
    /// the readings: `p` = 0.04, `beta` = 1.6-1.9) is not predicted within `sigmas`, and the
    /// threshold is what its residuals reach at the budget. Trusted from
    /// [`TAIL_MIN_EXCEEDANCES`] residuals beyond `u` in the memory on: one or two (a spike
    /// within `sigmas`) say nothing of a tail.
    fn tail_threshold(&self, sigmas: f64, budget: f64) -> f64 {
        let u = TAIL_LEVEL * sigmas;
        let share = self.tail_share;
        if !(u.is_finite() && share * RESIDUAL_SPREAD_STEPS >= TAIL_MIN_EXCEEDANCES) {
            return sigmas;
        }
        let beta = self.tail_excess / share;
        let wide = u + beta * (share / budget).ln();
        if wide.is_finite() {
            wide.max(sigmas)
        } else {
            sigmas
        }
    }

    /// A good residual of `z` spreads enters the tail's running means (after
    /// [`learn`](Self::learn) took it, with its weight), `sigmas` as for
    /// [`tail_threshold`](Self::tail_threshold).
    fn learn_tail(&mut self, z: f64, sigmas: f64) {
        let u = TAIL_LEVEL * sigmas;
        if !(z.is_finite() && u.is_finite()) {
            return;
        }
        let weight = 1.0 / (self.count.max(1) as f64).min(RESIDUAL_SPREAD_STEPS);
        let beyond = z.abs() - u;
        self.tail_share += (f64::from(u8::from(beyond > 0.0)) - self.tail_share) * weight;
        self.tail_excess += (beyond.max(0.0) - self.tail_excess) * weight;
    }

    fn learn(&mut self, residual: f64) {
        self.count = self.count.saturating_add(1);
        let weight = 1.0 / (self.count as f64).min(RESIDUAL_SPREAD_STEPS);
        self.mean_abs += ((residual - self.mean).abs() - self.mean_abs) * weight;
        self.mean += (residual - self.mean) * weight;
    }

    /// No prediction or a bad reading: the sums start again (the spread is kept).
    fn restart(&mut self) {
        self.high = 0.0;
        self.low = 0.0;
    }
}

/// The estimate after a missing reading: the angle held, no rate.
fn held(estimate: GyroEstimate) -> GyroEstimate {
    match estimate {
        GyroEstimate::Calibrating => GyroEstimate::Calibrating,
        GyroEstimate::Tracking { angle_deg, .. } => GyroEstimate::Tracking {
            rate_dps: 0.0,
            angle_deg,
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The replay rule's per-reading chance bounds the probability of a quantisation cell
    /// from above: over every cell it sums to at least 1 (and not much more for a spread of
    /// a few quanta and more), it is largest at the prediction and falls by `e` per mean absolute
    /// residual beyond half a cell.
    #[test]
    fn the_cell_chance_bounds_a_probability_and_has_laplace_tails() {
        let quantum = 1.0 / 65.5;
        for spread in [0.5 * quantum, 3.0 * quantum, 60.0 * quantum] {
            let prediction = ReadingPrediction {
                centre_dps: 0.3 * quantum,
                spread_dps: spread,
            };
            let total: f64 = (-100_000..=100_000)
                .map(|k| log_cell_chance(k as f64 * quantum, prediction, quantum).exp())
                .sum();
            // A monotone density's largest value over each cell overshoots its integral by
            // at most two cells' width times its peak, `1 / (2 b)`.
            let b = spread / (std::f64::consts::PI / 2.0).sqrt();
            assert!(total >= 1.0, "{spread}: {total}");
            assert!(total <= 1.0 + quantum / b + 1e-9, "{spread}: {total}");
            let at = |x: f64| log_cell_chance(x, prediction, quantum);
            let far = 0.3 * quantum + 10.0 * b;
            assert!((at(far) - at(far + b) - 1.0).abs() < 1e-9);
            assert!(at(0.3 * quantum) >= at(far));
        }
    }
}
