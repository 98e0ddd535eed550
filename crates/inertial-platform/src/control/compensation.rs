//! The vibration compensation of [`EmMpc`](super::EmMpc): sampo-core's
//! [`Compensated`] wrapper around the learned platform model, with the base-vibration estimate
//! (amplitude in deg, frequency in Hz) as the condition.
//!
//! - [`CompensationKind::Paper`]: the paper's compensation (Section 3.3, Algorithm 2), fitted
//!   offline from datasets of other conditions and stored in the model directory
//!   (`identify --compensation-data`, see [`crate::identify::compensation`]); its residual
//!   distributions are re-evaluated at the estimated (A, f) every MPC step.
//! - [`CompensationKind::Adaptive`] (ours): recursive least squares over a few
//!   [`PlatformResidualFeatures`] of the prediction, learnt online from the one-step rate errors
//!   the controller observes (the model stepped from the measured state under the applied PWM,
//!   with the measured base rate, against the measured rate); bounded, reset when the estimated
//!   condition moves by more than [`CompensationSettings::reset_tolerance`], and zero-mean
//!   errors leave it near zero (see [`sampo_core::compensation::adaptive`]).
//! - [`CompensationKind::PaperAdaptive`]: both (the adaptive part learns what the paper's mean
//!   leaves).
//!
//! The rollouts step the wrapped model ([`PlatformDynamics`]); a correction of the predicted
//! rate also moves the predicted integrated angle, on which the cost acts.

use sampo_core::Forecast;
use sampo_core::compensation::{
    AdaptiveSettings, Compensated, CompensationError, PaperCompensation, PaperMode,
    ResidualFeatures, TrialPhase, TrialSettings,
};
use sampo_core::learned::IntegratedState;
use serde::{Deserialize, Serialize};

use super::em_mpc::EmMpcError;
use crate::identify::PlatformModel;
use crate::plant::PWM_NEUTRAL;
use crate::vibration::VibrationEstimate;

/// Which compensation the EM-MPC's rollouts use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CompensationKind {
    /// The model as identified (the default).
    #[default]
    None,
    /// The paper's compensation from the model directory (needs one fitted with
    /// `identify --compensation-data`).
    Paper,
    /// Ours: the online recursive least-squares correction.
    Adaptive,
    /// The paper's compensation and ours on top of it.
    PaperAdaptive,
}

impl CompensationKind {
    /// The name used on the command line and in reports.
    pub fn name(self) -> &'static str {
        match self {
            Self::None => "none",
            Self::Paper => "paper",
            Self::Adaptive => "adaptive",
            Self::PaperAdaptive => "paper-adaptive",
        }
    }

    /// Whether the paper's part is used.
    pub fn uses_paper(self) -> bool {
        matches!(self, Self::Paper | Self::PaperAdaptive)
    }

    /// Whether the adaptive part is used.
    pub fn uses_adaptive(self) -> bool {
        matches!(self, Self::Adaptive | Self::PaperAdaptive)
    }
}

/// Settings of the EM-MPC's compensation (field `compensation` of
/// [`EmMpcSettings`](super::EmMpcSettings), config keys `compensation*` in `[em-mpc]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CompensationSettings {
    /// Which compensation. Default [`CompensationKind::None`].
    pub kind: CompensationKind,
    /// Rollouts add a draw from the paper's cluster distribution (from each sample's own
    /// deterministic stream, seeded by the EM-MPC's seed) instead of its mean. Default `false`
    /// (the mean).
    pub paper_sampled: bool,
    /// Forgetting factor of the adaptive part, in (0, 1]. Default 0.99 (a memory of about 100
    /// steps, 2 s).
    pub forgetting: f64,
    /// Bound on the adaptive correction of the predicted rate, deg/s (`> 0`, may be infinite;
    /// it never exceeds the largest error observed since the last reset either). Default 20.
    pub max_correction_dps: f64,
    /// Relative change of the estimated amplitude or frequency that resets the adaptive part
    /// (`> 0`, infinite: never). Default 0.1.
    pub reset_tolerance: f64,
    /// The residual features of the adaptive part. Default [`PlatformResidualFeatures::default`].
    pub features: PlatformResidualFeatures,
    /// Guard the adaptive correction: scale it by its validated gain (how much of it the next
    /// observed errors confirm, [`sampo_core::compensation::AdaptiveCorrection::gain`]) and
    /// apply it only while the closed-loop trial shows that it lowers the measured squared
    /// angle ([`sampo_core::compensation::trial`], blocks of 25 steps). Default `true`.
    pub guard: bool,
    /// The weight on the squared PWM change ([`EmMpcSettings::p_change`](super::EmMpcSettings))
    /// while the adaptive correction is applied (`>= 0`, finite); `None` (the default): the
    /// EM-MPC's own. The EM-MPC's weight smooths the plans against the uncorrected model's
    /// error at the vibration frequency; where the correction removes that error the smoothing
    /// only delays the PWM (docs/inertial-platform.md, vibration compensation).
    pub p_change: Option<f64>,
}

impl Default for CompensationSettings {
    fn default() -> Self {
        Self {
            kind: CompensationKind::None,
            paper_sampled: false,
            forgetting: 0.99,
            max_correction_dps: 20.0,
            reset_tolerance: 0.1,
            features: PlatformResidualFeatures::default(),
            guard: true,
            p_change: None,
        }
    }
}

impl CompensationSettings {
    /// The adaptive part's settings in sampo-core's terms.
    pub fn adaptive(&self) -> AdaptiveSettings {
        AdaptiveSettings {
            enabled: true,
            forgetting: self.forgetting,
            max_correction: self.max_correction_dps,
            reset_tolerance: self.reset_tolerance,
            guard: self.guard,
            trial: self.guard.then(TrialSettings::default),
            ..AdaptiveSettings::default()
        }
    }

    /// Checks every field.
    ///
    /// # Errors
    /// [`EmMpcError::InvalidSetting`] naming the field (`compensation.*`).
    pub fn validate(&self) -> Result<(), EmMpcError> {
        let fail = |field: &'static str, value: f64, rule: &'static str| {
            Err(invalid(&["compensation", field], value, rule))
        };
        if !(self.forgetting > 0.0 && self.forgetting <= 1.0) {
            return fail("forgetting", self.forgetting, "must be in (0, 1]");
        }
        if self.max_correction_dps.is_nan() || self.max_correction_dps <= 0.0 {
            return fail(
                "max_correction_dps",
                self.max_correction_dps,
                "must be > 0 (infinite allowed)",
            );
        }
        if self.reset_tolerance.is_nan() || self.reset_tolerance <= 0.0 {
            return fail(
                "reset_tolerance",
                self.reset_tolerance,
                "must be > 0 (infinite allowed)",
            );
        }
        if let Some(w) = self.p_change
            && !(w.is_finite() && w >= 0.0)
        {
            return fail("p_change", w, "must be finite and >= 0");
        }
        self.features.validate()
    }
}

/// The adaptive part's residual features of a prediction: `1`, then (if `pwm`)
/// `(u - 50) / pwm_scale`, then (if `base`) `b(k) / rate_scale, a(k) / angle_scale`, with `u`
/// the PWM, `b(k)` and `a(k)` the base rate and angle at the step's start (zeros for the
/// paper's layout, which has no base signals). The scales only bring the features to order
/// one.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlatformResidualFeatures {
    /// PWM excursion of order one, PWM (`> 0`). Default 5.
    pub pwm_scale: f64,
    /// Base rate of order one, deg/s (`> 0`). Default 100.
    pub rate_scale: f64,
    /// Base angle of order one, deg (`> 0`). Default 5.
    pub angle_scale: f64,
    /// Use the base rate and angle. Default `true`.
    pub base: bool,
    /// Use the PWM (a correction of the model's input gain). Default `true`.
    pub pwm: bool,
}

impl Default for PlatformResidualFeatures {
    fn default() -> Self {
        Self {
            pwm_scale: 5.0,
            rate_scale: 100.0,
            angle_scale: 5.0,
            base: true,
            pwm: true,
        }
    }
}

impl PlatformResidualFeatures {
    /// Checks the scales.
    ///
    /// # Errors
    /// [`EmMpcError::InvalidSetting`] naming the field.
    pub fn validate(&self) -> Result<(), EmMpcError> {
        for (field, value) in [
            ("pwm_scale", self.pwm_scale),
            ("rate_scale", self.rate_scale),
            ("angle_scale", self.angle_scale),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(invalid(
                    &["compensation", "features", field],
                    value,
                    "must be finite and > 0",
                ));
            }
        }
        Ok(())
    }
}

impl ResidualFeatures<IntegratedState> for PlatformResidualFeatures {
    fn dim(&self) -> usize {
        1 + usize::from(self.pwm) + 2 * usize::from(self.base)
    }

    #[inline]
    fn write(&self, predicted: &IntegratedState, control: &[f64], out: &mut [f64]) {
        out[0] = 1.0;
        let mut i = 1;
        if self.pwm {
            out[i] = control
                .first()
                .map_or(0.0, |u| (u - PWM_NEUTRAL) / self.pwm_scale);
            i += 1;
        }
        if self.base {
            // After the step, the newest past exogenous values are b(k), a(k) (one lag per
            // channel at least whenever the model has the channel).
            let past = predicted.narx.past_exogenous();
            let channel = past.len() / 2;
            let (b, a) = if channel > 0 {
                (past[0], past[channel])
            } else {
                (0.0, 0.0)
            };
            out[i] = b / self.rate_scale;
            out[i + 1] = a / self.angle_scale;
        }
    }
}

/// The EM-MPC's rollout model: the learned platform model with the chosen compensation.
pub type PlatformDynamics = Compensated<PlatformModel, PlatformResidualFeatures>;

/// A settings error at `path` (fields of [`EmMpcSettings`](super::EmMpcSettings)).
fn invalid(
    path: &[&'static str],
    value: impl Into<sampo_core::SettingValue>,
    rule: &'static str,
) -> EmMpcError {
    EmMpcError::InvalidSetting(sampo_core::InvalidSetting {
        path: path.to_vec(),
        index: None,
        value: value.into(),
        rule,
        involves: sampo_core::setting::Involved::none(),
    })
}

/// The rollout model for `settings` (`paper`: the fitted compensation from the model
/// directory, required by the paper's kinds); `seed` seeds the paper's sampled mode.
///
/// # Errors
/// [`EmMpcError::InvalidSetting`] (`compensation.kind`) for the paper's compensation
/// without a fitted one, or a fitted one whose conditions are not (amplitude, frequency);
/// invalid settings.
pub fn platform_dynamics(
    model: PlatformModel,
    paper: Option<PaperCompensation>,
    settings: &CompensationSettings,
    seed: u64,
) -> Result<PlatformDynamics, EmMpcError> {
    settings.validate()?;
    let core = |e: CompensationError| EmMpcError::Optimizer(e.into());
    let mut dynamics = Compensated::new(model, 0)
        .map_err(core)?
        .with_adaptive(settings.adaptive(), settings.features)
        .map_err(core)?;
    dynamics.set_adaptive_enabled(settings.kind.uses_adaptive());
    if settings.kind.uses_paper() {
        let Some(paper) = paper else {
            return Err(invalid(
                &["compensation", "kind"],
                settings.kind.name(),
                "needs the paper's compensation in the model directory (identify \
                 --compensation-data DIR[,DIR])",
            ));
        };
        if paper.num_features() != 2 {
            return Err(invalid(
                &["compensation", "kind"],
                settings.kind.name(),
                "needs a stored compensation with 2 condition features (amplitude, frequency)",
            ));
        }
        let mode = if settings.paper_sampled {
            PaperMode::Sampled { seed }
        } else {
            PaperMode::Mean
        };
        // Evaluated at a neutral condition until the first vibration estimate.
        let neutral = paper.to_parts().feature_center;
        dynamics = dynamics.with_paper(paper, mode, &neutral).map_err(core)?;
    }
    Ok(dynamics)
}

/// The state of the adaptive compensation at one moment (the end of a run:
/// [`EmMpcStats::compensation`](super::EmMpcStats::compensation)).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AdaptiveCompensationStats {
    /// The estimate: the rate correction's coefficient of each residual feature.
    pub coefficients: AdaptiveCoefficients,
    /// The validated gain in [0, 1] that scales the correction (1 without the guard):
    /// [`sampo_core::compensation::AdaptiveCorrection::gain`].
    pub gain: f64,
    /// Share of the one-step rate errors' energy that the a-priori corrections at that gain
    /// removed over the forgetting window (1 = all, 0 = none or nothing observed; negative
    /// when they added error): [`sampo_core::compensation::AdaptiveCorrection::explained`].
    pub explained: f64,
    /// Whether the correction is applied in the rollouts now.
    pub applied: bool,
    /// One-step errors learnt since the last reset.
    pub observations: u64,
    /// Resets of the estimate since the controller was built (the controller's reset at a
    /// run's start is one; each change of the estimated condition beyond
    /// [`CompensationSettings::reset_tolerance`] is one more).
    pub resets: u64,
    /// The closed-loop trial (with the guard only).
    pub trial: Option<TrialStats>,
}

/// The coefficients of the adaptive compensation's rate correction, deg/s per unit of each
/// [`PlatformResidualFeature`](PlatformResidualFeatures) (the features are of order one); a
/// feature that is off has none.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct AdaptiveCoefficients {
    /// Of the constant feature (a rate bias), deg/s.
    pub bias_dps: f64,
    /// Of the PWM excursion `(u - 50) / pwm_scale` (`None` without the PWM feature).
    pub pwm_dps: Option<f64>,
    /// Of the base rate `b / rate_scale` (`None` without the base features).
    pub base_rate_dps: Option<f64>,
    /// Of the base angle `a / angle_scale` (`None` without the base features).
    pub base_angle_dps: Option<f64>,
}

/// Where the adaptive compensation's closed-loop trial stands
/// ([`sampo_core::compensation::trial`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TrialStats {
    /// Comparisons the correction won.
    pub wins: u64,
    /// Comparisons the correction lost.
    pub losses: u64,
    /// The current block.
    pub phase: TrialBlock,
    /// Blocks left off before the next candidate block (`phase` `off` only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub off_blocks_remaining: Option<usize>,
}

/// What the trial's current block is for (mirror of sampo-core's `TrialPhase`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TrialBlock {
    /// Without the correction, not scored: the controller settles.
    Warmup,
    /// Without the correction: the reference before the candidate block.
    Before,
    /// With the correction, compared with the references around it.
    Candidate,
    /// Without the correction: the reference after the candidate block.
    After,
    /// The correction won and is on.
    On,
    /// The correction lost and is off.
    Off,
}

impl TrialBlock {
    /// The name in reports and JSON, e.g. `candidate`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Warmup => "warmup",
            Self::Before => "before",
            Self::Candidate => "candidate",
            Self::After => "after",
            Self::On => "on",
            Self::Off => "off",
        }
    }
}

impl AdaptiveCompensationStats {
    /// The adaptive part's state in `dynamics` with the residual `features` it was built
    /// with; `None` when the adaptive part is off (its kind does not use it) or absent.
    pub fn of(dynamics: &PlatformDynamics, features: &PlatformResidualFeatures) -> Option<Self> {
        let a = dynamics.adaptive().filter(|a| a.enabled())?;
        let mut theta = a.parameters().iter().copied();
        let mut coefficients = AdaptiveCoefficients {
            bias_dps: theta.next().unwrap_or(0.0),
            ..AdaptiveCoefficients::default()
        };
        if features.pwm {
            coefficients.pwm_dps = theta.next();
        }
        if features.base {
            coefficients.base_rate_dps = theta.next();
            coefficients.base_angle_dps = theta.next();
        }
        let trial = a.trial().map(|t| {
            let (wins, losses) = t.record();
            let (phase, remaining) = match t.phase() {
                TrialPhase::Warmup => (TrialBlock::Warmup, None),
                TrialPhase::Before => (TrialBlock::Before, None),
                TrialPhase::Candidate => (TrialBlock::Candidate, None),
                TrialPhase::After => (TrialBlock::After, None),
                TrialPhase::On => (TrialBlock::On, None),
                TrialPhase::Off { remaining } => (TrialBlock::Off, Some(remaining)),
            };
            TrialStats {
                wins,
                losses,
                phase,
                off_blocks_remaining: remaining,
            }
        });
        Some(Self {
            coefficients,
            gain: a.gain(),
            explained: a.explained(),
            applied: a.applies(),
            observations: a.observations(),
            resets: a.resets(),
            trial,
        })
    }
}

/// The condition features of a vibration estimate: `[amplitude deg, frequency Hz]`.
pub fn condition_features(estimate: &VibrationEstimate) -> [f64; 2] {
    [estimate.amplitude_deg, estimate.frequency_hz]
}

/// What the controller keeps to feed the adaptive part: the model state before the last
/// observation and a one-step forecast of the measured base signals (no allocation per step).
#[derive(Debug, Clone)]
pub(crate) struct OnlineLearning {
    before: IntegratedState,
    forecast: Forecast,
    /// Observations fed since the last reset (diagnostics).
    pub(crate) observed: usize,
}

impl OnlineLearning {
    /// Buffers shaped after `state` and `dynamics`' one-step forecast.
    pub(crate) fn new(dynamics: &PlatformDynamics, state: &IntegratedState) -> Self {
        let model = dynamics.inner();
        let n_e = model.spec().narx.num_exogenous();
        let forecast = if n_e == 0 {
            Forecast::none()
        } else {
            Forecast::zeros(model.forecast_rows_needed(1), n_e)
        };
        Self {
            before: state.clone(),
            forecast,
            observed: 0,
        }
    }

    /// Remembers the measured state before it is advanced.
    pub(crate) fn remember(&mut self, state: &IntegratedState) {
        self.before.clone_from(state);
    }

    /// Feeds the adaptive part the step from the remembered state under `applied`, with the
    /// base signals `exogenous_before` at its start and `exogenous_after` at its end (the
    /// measured ones), against the measured rate `rate_dps`. Does nothing unless the adaptive
    /// part is on.
    pub(crate) fn learn(
        &mut self,
        dynamics: &mut PlatformDynamics,
        applied: f64,
        exogenous_before: &[f64],
        exogenous_after: &[f64],
        rate_dps: f64,
    ) {
        if !dynamics.adaptive().is_some_and(|a| a.enabled()) {
            return;
        }
        fill_one_step_forecast(&mut self.forecast, exogenous_before, exogenous_after);
        if dynamics
            .observe(&self.before, &[applied], &self.forecast, rate_dps)
            .is_ok()
        {
            self.observed += 1;
        }
    }

    /// Scores a step the MPC decides for the adaptive part's closed-loop trial: the squared
    /// measured angle `angle_deg`.
    pub(crate) fn score(&mut self, dynamics: &mut PlatformDynamics, angle_deg: f64) {
        dynamics.score(angle_deg * angle_deg);
    }

    /// Forgets the count (the estimator itself is reset by the wrapper).
    pub(crate) fn reset(&mut self) {
        self.observed = 0;
    }
}

/// The forecast of one measured step: row 0 the base signals at its start, every later row
/// those at its end (what the model reads for a step from `before` to `after`).
pub(crate) fn fill_one_step_forecast(forecast: &mut Forecast, before: &[f64], after: &[f64]) {
    for j in 0..forecast.horizon() {
        let row = if j == 0 { before } else { after };
        forecast.row_mut(j).copy_from_slice(row);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::identify::{PlatformRegressor, narx_spec};
    use sampo_core::learned::LinearModel;

    #[test]
    fn the_features_read_the_pwm_and_the_base_signals_at_the_steps_start() {
        let spec = narx_spec();
        let n = spec.num_features();
        let linear = LinearModel::new(vec![0.0; n], 0.0, vec![], vec![]).unwrap();
        let model = PlatformModel::new(spec, PlatformRegressor::Linear(linear)).unwrap();
        // b = 30 deg/s and a = 2 deg held: the past exogenous values after a step are those.
        let state = model
            .constant_state(1.0, &[50.0], &[30.0, 2.0], 0.0)
            .unwrap();
        let features = PlatformResidualFeatures::default();
        assert_eq!(ResidualFeatures::<IntegratedState>::dim(&features), 4);
        let mut out = [0.0; 4];
        features.write(&state, &[55.0], &mut out);
        assert_eq!(out, [1.0, 1.0, 0.3, 0.4]);
        let bias_only = PlatformResidualFeatures {
            base: false,
            pwm: false,
            ..features
        };
        assert_eq!(ResidualFeatures::<IntegratedState>::dim(&bias_only), 1);
    }

    #[test]
    fn trial_blocks_are_named_as_in_json() {
        use TrialBlock::*;
        for block in [Warmup, Before, Candidate, After, On, Off] {
            let json = serde_json::to_string(&block).unwrap();
            assert_eq!(json, format!("\"{}\"", block.name()));
        }
    }

    #[test]
    fn the_kinds_say_which_parts_they_use() {
        use CompensationKind::*;
        let parts =
            [None, Paper, Adaptive, PaperAdaptive].map(|k| (k.uses_paper(), k.uses_adaptive()));
        assert_eq!(
            parts,
            [(false, false), (true, false), (false, true), (true, true)]
        );
    }
}
