//! Our adaptive compensation: the residual the model leaves, estimated online from the one-step
//! prediction errors the controller observes ([`AdaptiveCorrection`]).
//!
//! The error `e = y_measured - y_predicted` is modelled as `theta . phi` over a few residual
//! features `phi` ([`ResidualFeatures`]; by default [`InputAffine`]: a bias and the input),
//! estimated by recursive least squares with exponential forgetting. Three guards keep it from
//! doing harm:
//! - **No drift on noise.** RLS is the running (forgotten) least-squares fit, so zero-mean
//!   errors keep `theta` near zero: its spread is about `sigma * sqrt((1 - lambda) / 2)` per
//!   unit feature (0.07 sigma at the default `lambda = 0.99`).
//! - **Bounded.** The covariance never grows past its initial trace (forgetting with little
//!   excitation would otherwise wind it up, and one noisy error would then move `theta` far),
//!   and the correction never exceeds the largest error observed since the last reset (nor
//!   [`AdaptiveSettings::max_correction`]): a mean error cannot be larger than the errors
//!   themselves.
//! - **Reset on a change of condition** (see
//!   [`Compensated::set_condition`](crate::compensation::Compensated::set_condition)): what
//!   was learnt at one condition does not leak into another.

use crate::compensation::error::{CompensationError, CompensationResult};
use crate::compensation::trial::{Trial, TrialSettings};
use crate::setting::{InvalidSetting, check};

/// The most residual features an [`AdaptiveCorrection`] takes (keeps its state on the stack).
pub const MAX_ADAPTIVE_FEATURES: usize = 6;

/// Residual features computed from the model's (uncorrected) prediction and the input, the same
/// way in rollouts and when observing an error.
///
/// [`write`](Self::write) runs in every rollout step of every sample, from several threads at
/// once (`&self`), so it should be cheap and a function of its arguments. A non-finite feature
/// is not an error: the observation is skipped ([`ObserveStatus::NonFinite`]) and the
/// correction is 0.
pub trait ResidualFeatures<S>: Send + Sync {
    /// Number of features (`1..=MAX_ADAPTIVE_FEATURES`, checked by
    /// [`Compensated::with_adaptive`](crate::Compensated::with_adaptive)); the same on every
    /// call.
    fn dim(&self) -> usize;

    /// Writes the features of the prediction `predicted` (the state after the model's step,
    /// before any correction) made under `control` into `out` (`out.len() == self.dim()`).
    fn write(&self, predicted: &S, control: &[f64], out: &mut [f64]);
}

/// The default residual features: a bias and one input channel, affinely scaled:
/// `[1, (u[channel] - center) / scale]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct InputAffine {
    /// The input channel; default 0.
    pub channel: usize,
    /// Subtracted from the input (e.g. the neutral input); default 0.
    pub center: f64,
    /// Divides the centred input (about its typical excursion, so both features are of order
    /// one); default 1.
    pub scale: f64,
}

impl Default for InputAffine {
    /// `channel = 0`, `center = 0`, `scale = 1`.
    fn default() -> Self {
        Self {
            channel: 0,
            center: 0.0,
            scale: 1.0,
        }
    }
}

impl<S> ResidualFeatures<S> for InputAffine {
    fn dim(&self) -> usize {
        2
    }

    fn write(&self, _predicted: &S, control: &[f64], out: &mut [f64]) {
        out[0] = 1.0;
        out[1] = control
            .get(self.channel)
            .map_or(0.0, |u| (u - self.center) / self.scale);
    }
}

/// A bias only: `[1]` (the residual as a slowly varying offset).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Bias;

impl<S> ResidualFeatures<S> for Bias {
    fn dim(&self) -> usize {
        1
    }

    fn write(&self, _predicted: &S, _control: &[f64], out: &mut [f64]) {
        out[0] = 1.0;
    }
}

/// Settings of the adaptive compensation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AdaptiveSettings {
    /// Whether the correction is applied and learnt; default `true`. A disabled correction adds
    /// nothing and ignores observations.
    pub enabled: bool,
    /// Forgetting factor `lambda` in `(0, 1]`; default 0.99 (a memory of about 100 steps).
    pub forgetting: f64,
    /// Initial covariance `P_0 = c I`, in units of (error / feature)^2 relative to the noise;
    /// also the cap of the covariance trace (`c` times the feature count); default 1.
    pub initial_covariance: f64,
    /// Absolute bound on the correction's magnitude (`> 0`, may be infinite); default infinite
    /// (the correction is still bounded by the largest error observed since the last reset).
    pub max_correction: f64,
    /// Relative change of any condition feature, `|new - old| / max(|old|, 1e-9)`, that resets
    /// the correction (`> 0`, infinite: never); default 0.1.
    pub reset_tolerance: f64,
    /// Scale the correction by its validated gain ([`AdaptiveCorrection::gain`]): how much of
    /// it the errors observed after it was made confirm; default `true`. Off: the correction
    /// is applied in full.
    pub guard: bool,
    /// The closed-loop trial ([`crate::compensation::trial`]): the correction is applied only
    /// while the controller's cost, fed to [`AdaptiveCorrection::score`], shows that it helps;
    /// `None` (the default: a model used without a controller's cost): always applied.
    pub trial: Option<TrialSettings>,
}

impl Default for AdaptiveSettings {
    /// `enabled = true`, `forgetting = 0.99`, `initial_covariance = 1`, `max_correction = inf`,
    /// `reset_tolerance = 0.1`, `guard = true`, `trial = None`.
    fn default() -> Self {
        Self {
            enabled: true,
            forgetting: 0.99,
            initial_covariance: 1.0,
            max_correction: f64::INFINITY,
            reset_tolerance: 0.1,
            guard: true,
            trial: None,
        }
    }
}

impl AdaptiveSettings {
    /// Checks every field.
    ///
    /// # Errors
    /// [`CompensationError::InvalidSetting`] naming the field.
    pub fn validate(&self) -> CompensationResult<()> {
        if !(self.forgetting > 0.0 && self.forgetting <= 1.0) {
            return Err(
                InvalidSetting::new("forgetting", self.forgetting, "must be in (0, 1]")
                    .within("adaptive")
                    .into(),
            );
        }
        check::positive("initial_covariance", self.initial_covariance)
            .map_err(|e| e.within("adaptive"))?;
        for (field, value) in [
            ("max_correction", self.max_correction),
            ("reset_tolerance", self.reset_tolerance),
        ] {
            if value.is_nan() || value <= 0.0 {
                return Err(
                    InvalidSetting::new(field, value, "must be > 0 (infinite allowed)")
                        .within("adaptive")
                        .into(),
                );
            }
        }
        if let Some(trial) = &self.trial {
            trial.validate().map_err(|e| match e {
                CompensationError::InvalidSetting(e) => e.within("adaptive").into(),
                other => other,
            })?;
        }
        Ok(())
    }
}

/// What [`AdaptiveCorrection::observe`] did with an observation.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum ObserveStatus {
    /// The estimate was updated.
    Updated,
    /// The correction is disabled: nothing was learnt.
    Disabled,
    /// The error or a feature was not finite: the observation was skipped.
    NonFinite,
}

/// The recursive least-squares estimate of the residual `theta . phi`.
#[derive(Clone, Debug, PartialEq)]
pub struct AdaptiveCorrection {
    settings: AdaptiveSettings,
    dim: usize,
    theta: [f64; MAX_ADAPTIVE_FEATURES],
    p: [[f64; MAX_ADAPTIVE_FEATURES]; MAX_ADAPTIVE_FEATURES],
    /// The largest |error| observed since the last reset (bounds the correction).
    envelope: f64,
    observations: u64,
    /// A-priori statistics of the correction against the errors it was made for.
    validation: Validation,
    /// [`AdaptiveCorrection::gain`], kept from the last observation (rollouts read it often).
    gain: f64,
    /// Resets since construction (diagnostics).
    resets: u64,
    /// The closed-loop trial, if any.
    trial: Option<Trial>,
}

/// Forgotten sums over the observations of the error `e` and the correction `c` the estimate
/// gave for it *before* learning from it (an out-of-sample prediction): `sum e c` and
/// `sum c^2`, `sum e^2`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Validation {
    ec: f64,
    cc: f64,
    ee: f64,
}

impl AdaptiveCorrection {
    /// A zero correction over `dim` features.
    ///
    /// # Errors
    /// Invalid settings, or `dim` outside `1..=MAX_ADAPTIVE_FEATURES`.
    pub fn new(settings: AdaptiveSettings, dim: usize) -> CompensationResult<Self> {
        settings.validate()?;
        if dim == 0 || dim > MAX_ADAPTIVE_FEATURES {
            return Err(InvalidSetting::new(
                "features",
                dim,
                "the feature count must be in 1..=MAX_ADAPTIVE_FEATURES",
            )
            .within("adaptive")
            .into());
        }
        let mut out = Self {
            settings,
            dim,
            theta: [0.0; MAX_ADAPTIVE_FEATURES],
            p: [[0.0; MAX_ADAPTIVE_FEATURES]; MAX_ADAPTIVE_FEATURES],
            envelope: 0.0,
            observations: 0,
            validation: Validation::default(),
            gain: 0.0,
            resets: 0,
            trial: settings.trial.map(Trial::new).transpose()?,
        };
        out.reset();
        out.resets = 0;
        Ok(out)
    }

    /// The settings.
    pub fn settings(&self) -> &AdaptiveSettings {
        &self.settings
    }

    /// Number of features.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// Whether the correction is applied and learnt.
    pub fn enabled(&self) -> bool {
        self.settings.enabled
    }

    /// Switches the correction on or off (off: it adds nothing and learns nothing; the estimate
    /// is kept for when it is switched on again).
    pub fn set_enabled(&mut self, enabled: bool) {
        self.settings.enabled = enabled;
    }

    /// The current estimate `theta`.
    pub fn parameters(&self) -> &[f64] {
        &self.theta[..self.dim]
    }

    /// Observations since the last reset.
    pub fn observations(&self) -> u64 {
        self.observations
    }

    /// Forgets everything: `theta = 0`, `P = P_0`, no observation.
    pub fn reset(&mut self) {
        self.theta = [0.0; MAX_ADAPTIVE_FEATURES];
        self.p = [[0.0; MAX_ADAPTIVE_FEATURES]; MAX_ADAPTIVE_FEATURES];
        for i in 0..self.dim {
            self.p[i][i] = self.settings.initial_covariance;
        }
        self.envelope = 0.0;
        self.observations = 0;
        self.validation = Validation::default();
        self.gain = self.validated_gain();
        self.resets += 1;
        if let Some(t) = &mut self.trial {
            t.reset();
        }
    }

    /// The closed-loop trial, if any.
    pub fn trial(&self) -> Option<&Trial> {
        self.trial.as_ref()
    }

    /// Feeds the closed-loop trial the controller's cost of one step on which the correction
    /// could act (e.g. the squared tracking error); no-op without a trial or when disabled.
    pub fn score(&mut self, cost: f64) {
        if let (true, Some(t)) = (self.settings.enabled, &mut self.trial) {
            t.score(cost);
        }
    }

    /// Whether the correction is applied now: enabled, and on in the closed-loop trial.
    #[inline]
    pub fn applies(&self) -> bool {
        self.settings.enabled && self.trial.as_ref().is_none_or(Trial::applies)
    }

    /// Resets since construction (each change of condition beyond the tolerance is one).
    pub fn resets(&self) -> u64 {
        self.resets
    }

    /// The validated gain in `[0, 1]` that scales the correction (1 without the guard): the
    /// least-squares factor `sum e c / sum c^2` of the a-priori corrections `c` (made before
    /// each error `e` was learnt) against the errors, over the same forgotten window as the
    /// estimate, clamped to `[0, 1]`. Corrections that do not predict the next errors (noise,
    /// regressors that the closed loop makes collinear, a residual that moved faster than
    /// the estimate follows) get a gain near 0; ones that do, near 1. 0 before any
    /// correction could be checked.
    pub fn gain(&self) -> f64 {
        self.gain
    }

    fn validated_gain(&self) -> f64 {
        if !self.settings.guard {
            return 1.0;
        }
        let v = self.validation;
        if v.cc > 0.0 && v.ec.is_finite() {
            (v.ec / v.cc).clamp(0.0, 1.0)
        } else {
            0.0
        }
    }

    /// The fraction of the errors' energy the a-priori corrections removed over the window,
    /// `1 - sum (e - g c)^2 / sum e^2` at the gain `g` that [`AdaptiveCorrection::gain`]
    /// applies (0 when nothing was observed): a diagnostic of how much the correction helps
    /// the one-step prediction.
    pub fn explained(&self) -> f64 {
        let v = self.validation;
        if v.ee <= 0.0 {
            return 0.0;
        }
        let g = self.gain();
        let residual = v.ee - 2.0 * g * v.ec + g * g * v.cc;
        1.0 - residual / v.ee
    }

    /// The correction `theta . phi` for the features `phi`, bounded; 0 when disabled, for
    /// non-finite features, or for a slice of another length than [`dim`](Self::dim) (which
    /// [`observe`](Self::observe) reports as an error). Allocates nothing.
    #[inline]
    pub fn correction(&self, features: &[f64]) -> f64 {
        if features.len() != self.dim || !self.applies() {
            return 0.0;
        }
        self.gain * self.raw_correction(features)
    }

    /// The bounded correction before the validated gain.
    #[inline]
    fn raw_correction(&self, features: &[f64]) -> f64 {
        let c: f64 = self.theta[..self.dim]
            .iter()
            .zip(features)
            .map(|(t, f)| t * f)
            .sum();
        let bound = self.envelope.min(self.settings.max_correction);
        if c.is_finite() {
            c.clamp(-bound, bound)
        } else {
            0.0
        }
    }

    /// Learns from one observed error `error` (measured minus the prediction without this
    /// correction) at the features `features`.
    ///
    /// # Errors
    /// [`CompensationError::DimensionMismatch`] if `features.len() != dim()`.
    pub fn observe(&mut self, features: &[f64], error: f64) -> CompensationResult<ObserveStatus> {
        let n = self.dim;
        if features.len() != n {
            return Err(CompensationError::DimensionMismatch {
                field: "adaptive features",
                expected: n,
                found: features.len(),
            });
        }
        if !self.settings.enabled {
            return Ok(ObserveStatus::Disabled);
        }
        if !error.is_finite() || features.iter().any(|f| !f.is_finite()) {
            return Ok(ObserveStatus::NonFinite);
        }
        let lambda = self.settings.forgetting;
        let mut pf = [0.0; MAX_ADAPTIVE_FEATURES];
        for i in 0..n {
            pf[i] = (0..n).map(|j| self.p[i][j] * features[j]).sum();
        }
        let denom = lambda + (0..n).map(|i| features[i] * pf[i]).sum::<f64>();
        let prior: f64 = (0..n).map(|i| self.theta[i] * features[i]).sum();
        let innovation = error - prior;
        let mut next = self.clone();
        for i in 0..n {
            next.theta[i] += pf[i] / denom * innovation;
        }
        for i in 0..n {
            for j in 0..n {
                // P <- (P - P phi phi' P / denom) / lambda, kept symmetric.
                let v = (self.p[i][j] - pf[i] * pf[j] / denom) / lambda;
                next.p[i][j] = v;
            }
        }
        let trace: f64 = (0..n).map(|i| next.p[i][i]).sum();
        let cap = self.settings.initial_covariance * n as f64;
        if trace > cap {
            let s = cap / trace;
            for row in next.p.iter_mut().take(n) {
                for v in row.iter_mut().take(n) {
                    *v *= s;
                }
            }
        }
        // A step that overflows leaves the estimate as it was.
        let finite = next.theta[..n].iter().all(|t| t.is_finite())
            && next.p[..n]
                .iter()
                .all(|r| r[..n].iter().all(|v| v.is_finite()));
        if !finite {
            return Ok(ObserveStatus::NonFinite);
        }
        // The correction this observation could check was made before learning from it.
        let checked = self.raw_correction(features);
        let v = &mut next.validation;
        v.ec = lambda * v.ec + error * checked;
        v.cc = lambda * v.cc + checked * checked;
        v.ee = lambda * v.ee + error * error;
        next.gain = next.validated_gain();
        next.envelope = self.envelope.max(error.abs());
        next.observations += 1;
        *self = next;
        Ok(ObserveStatus::Updated)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::SampleRng;

    #[test]
    fn learns_a_linear_residual_exactly_without_noise() {
        let mut a = AdaptiveCorrection::new(AdaptiveSettings::default(), 2).unwrap();
        // The prior P_0 fades as lambda^t: after 2000 steps it is ~1e-9 of the data.
        for t in 0..2000 {
            let u = f64::from(t % 7) - 3.0;
            a.observe(&[1.0, u], 0.3 - 0.2 * u).unwrap();
        }
        assert!(
            (a.parameters()[0] - 0.3).abs() < 1e-6,
            "{:?}",
            a.parameters()
        );
        assert!((a.parameters()[1] + 0.2).abs() < 1e-6);
        assert!((a.correction(&[1.0, 2.0]) + 0.1).abs() < 1e-6);
    }

    #[test]
    fn disabled_is_zero_and_learns_nothing_and_reset_forgets() {
        let mut a = AdaptiveCorrection::new(AdaptiveSettings::default(), 1).unwrap();
        // The first observation cannot check a correction yet (the guard's gain is 0).
        a.observe(&[1.0], 1.0).unwrap();
        assert_eq!(a.correction(&[1.0]), 0.0);
        a.observe(&[1.0], 1.0).unwrap();
        assert!(a.correction(&[1.0]) > 0.0);
        a.set_enabled(false);
        assert_eq!(a.correction(&[1.0]), 0.0);
        assert_eq!(a.observe(&[1.0], 5.0).unwrap(), ObserveStatus::Disabled);
        a.set_enabled(true);
        assert_eq!(a.observations(), 2);
        assert_eq!(
            a.observe(&[f64::NAN], 1.0).unwrap(),
            ObserveStatus::NonFinite
        );
        a.reset();
        assert_eq!((a.correction(&[1.0]), a.observations()), (0.0, 0));
        assert!(a.observe(&[1.0, 2.0], 1.0).is_err());
    }

    #[test]
    fn the_guard_gain_follows_what_the_a_priori_corrections_predict() {
        let mut rng = SampleRng::from_seed_u64(5);
        // Zero-mean noise: what RLS learns does not predict the next errors.
        let mut noise = AdaptiveCorrection::new(AdaptiveSettings::default(), 2).unwrap();
        // A real residual 0.5 + 0.3 u under the same noise: it does.
        let mut real = noise.clone();
        for t in 0..3000 {
            let u = f64::from(t % 9) - 4.0;
            let e = rng.standard_normal();
            noise.observe(&[1.0, u], e).unwrap();
            real.observe(&[1.0, u], 0.5 + 0.3 * u + 0.2 * e).unwrap();
        }
        assert!(noise.gain() < 0.3, "noise gain {}", noise.gain());
        assert!(real.gain() > 0.9, "real gain {}", real.gain());
        assert!(real.explained() > 0.5 && noise.explained() < 0.05);
        // Without the guard the correction is applied in full.
        let unguarded = AdaptiveSettings {
            guard: false,
            ..AdaptiveSettings::default()
        };
        assert_eq!(AdaptiveCorrection::new(unguarded, 1).unwrap().gain(), 1.0);
    }

    #[test]
    fn with_a_trial_the_correction_waits_for_the_controllers_cost() {
        let settings = AdaptiveSettings {
            trial: Some(TrialSettings::default()),
            guard: false,
            ..AdaptiveSettings::default()
        };
        let mut a = AdaptiveCorrection::new(settings, 1).unwrap();
        for _ in 0..50 {
            a.observe(&[1.0], 1.0).unwrap();
        }
        assert_eq!(a.correction(&[1.0]), 0.0);
        // Warm-up, reference, candidate (cheaper), reference: then the correction is on.
        for block in 0..4 {
            for _ in 0..TrialSettings::default().block_steps {
                a.score(if block == 2 { 1.0 } else { 2.0 });
            }
        }
        assert!(
            a.applies() && a.correction(&[1.0]) > 0.9,
            "{}",
            a.correction(&[1.0])
        );
        // A reset (new condition) starts the trial over.
        a.reset();
        assert!(!a.applies());
        let invalid = AdaptiveSettings {
            trial: Some(TrialSettings {
                settle_steps: 30,
                ..TrialSettings::default()
            }),
            ..AdaptiveSettings::default()
        };
        match AdaptiveCorrection::new(invalid, 1) {
            Err(CompensationError::InvalidSetting(e)) => {
                assert_eq!(e.field(), "adaptive.trial.block_steps");
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn the_correction_is_bounded_by_the_errors_seen_and_the_cap() {
        let settings = AdaptiveSettings {
            max_correction: 0.5,
            ..AdaptiveSettings::default()
        };
        let mut a = AdaptiveCorrection::new(settings, 2).unwrap();
        for _ in 0..50 {
            a.observe(&[1.0, 1.0], 0.2).unwrap();
        }
        // Far from the features seen, theta . phi is large; the bound is the largest error.
        assert!(a.correction(&[1.0, 1e6]).abs() <= 0.2 + 1e-12);
        for _ in 0..50 {
            a.observe(&[1.0, 1.0], 3.0).unwrap();
        }
        assert_eq!(a.correction(&[1.0, 1.0]), 0.5);
    }

    #[test]
    fn covariance_stays_bounded_without_excitation() {
        let mut a = AdaptiveCorrection::new(AdaptiveSettings::default(), 2).unwrap();
        let mut rng = SampleRng::from_seed_u64(3);
        // The second feature is always 0: forgetting would inflate its variance without bound.
        for _ in 0..100_000 {
            a.observe(&[1.0, 0.0], 0.1 * rng.standard_normal()).unwrap();
        }
        let trace = a.p[0][0] + a.p[1][1];
        assert!(trace <= 2.0 + 1e-9, "trace {trace}");
    }

    #[test]
    fn invalid_settings_are_typed_errors() {
        for s in [
            AdaptiveSettings {
                forgetting: 0.0,
                ..AdaptiveSettings::default()
            },
            AdaptiveSettings {
                forgetting: 1.5,
                ..AdaptiveSettings::default()
            },
            AdaptiveSettings {
                initial_covariance: f64::NAN,
                ..AdaptiveSettings::default()
            },
            AdaptiveSettings {
                max_correction: 0.0,
                ..AdaptiveSettings::default()
            },
            AdaptiveSettings {
                reset_tolerance: -1.0,
                ..AdaptiveSettings::default()
            },
        ] {
            assert!(AdaptiveCorrection::new(s, 1).is_err(), "{s:?}");
        }
        assert!(AdaptiveCorrection::new(AdaptiveSettings::default(), 0).is_err());
        assert!(AdaptiveCorrection::new(AdaptiveSettings::default(), 7).is_err());
    }
}
