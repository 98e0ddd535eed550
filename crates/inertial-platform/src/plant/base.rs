//! Motion of the vibrating base: quiet period, smooth ramp, sinusoid.

use std::f64::consts::TAU;

use crate::error::{Result, check};

/// The base is still for this long so controllers can calibrate gyro bias, s.
pub const QUIET_PERIOD_S: f64 = 2.0;
/// Duration of the smooth amplitude ramp after the quiet period, s.
pub const RAMP_S: f64 = 1.0;
/// Largest accepted vibration amplitude, deg: a quarter turn; beyond it the small-angle
/// cable and unbalance models of the plant stop meaning anything.
pub const MAX_AMPLITUDE_DEG: f64 = 90.0;
/// Largest accepted vibration frequency, Hz: far below the 500 Hz Nyquist frequency of the
/// 1 kHz gyro sampling and near the 42 Hz gyro filter cut-off, beyond which the gyros hardly
/// see the motion; the paper's conditions go up to 6.4 Hz.
pub const MAX_FREQUENCY_HZ: f64 = 50.0;

/// The base vibration of one run: `theta_b(t) = A e(t - 2) sin(2 pi f (t - 2) + phi)`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct VibrationCondition {
    /// Amplitude `A`, degrees, in [0, [`MAX_AMPLITUDE_DEG`] = 90]. Default 8.
    pub amplitude_deg: f64,
    /// Frequency `f`, Hz, in [0, [`MAX_FREQUENCY_HZ`] = 50]. Default 4.8.
    pub frequency_hz: f64,
    /// Phase `phi`, rad; `None` draws it uniformly in [0, 2 pi) from the run's seed.
    /// Default `None`.
    pub phase_rad: Option<f64>,
}

impl Default for VibrationCondition {
    fn default() -> Self {
        Self {
            amplitude_deg: 8.0,
            frequency_hz: 4.8,
            phase_rad: None,
        }
    }
}

impl VibrationCondition {
    /// A condition with a random phase.
    pub fn new(amplitude_deg: f64, frequency_hz: f64) -> Self {
        Self {
            amplitude_deg,
            frequency_hz,
            phase_rad: None,
        }
    }

    /// The same condition with a fixed phase.
    pub fn with_phase(self, phase_rad: f64) -> Self {
        Self {
            phase_rad: Some(phase_rad),
            ..self
        }
    }

    /// Checks: amplitude finite in [0, [`MAX_AMPLITUDE_DEG`]], frequency finite in
    /// [0, [`MAX_FREQUENCY_HZ`]], a given phase finite.
    ///
    /// # Errors
    /// [`Error::InvalidSetting`](crate::Error::InvalidSetting) naming the field.
    pub fn validate(&self) -> Result<()> {
        check::non_negative("condition.amplitude_deg", self.amplitude_deg)?;
        check::require(
            self.amplitude_deg <= MAX_AMPLITUDE_DEG,
            "condition.amplitude_deg",
            self.amplitude_deg,
            "must be <= 90 deg",
        )?;
        check::non_negative("condition.frequency_hz", self.frequency_hz)?;
        check::require(
            self.frequency_hz <= MAX_FREQUENCY_HZ,
            "condition.frequency_hz",
            self.frequency_hz,
            "must be <= 50 Hz",
        )?;
        if let Some(phase) = self.phase_rad {
            check::finite("condition.phase_rad", phase)?;
        }
        Ok(())
    }

    /// An upper bound of the base's angular acceleration over a run, deg/s^2: the sine's
    /// `A w^2` plus the terms of the start's ramp `e` (`|e'| <= 1.5 / T`, `|e''| <= 6 / T^2`,
    /// `T` = [`RAMP_S`]; [`BaseMotion::at`] is `A (e'' sin + 2 e' w cos - e w^2 sin)`).
    pub fn peak_acceleration_dps2(&self) -> f64 {
        let w = TAU * self.frequency_hz;
        self.amplitude_deg * (w * w + 3.0 * w / RAMP_S + 6.0 / (RAMP_S * RAMP_S))
    }
}

/// Base angle, rate and acceleration at one instant (rad, rad/s, rad/s^2).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BaseKinematics {
    /// Base angle `theta_b`, rad.
    pub angle: f64,
    /// Base rate `omega_b`, rad/s.
    pub rate: f64,
    /// Base acceleration `alpha_b`, rad/s^2.
    pub acceleration: f64,
}

/// The base motion of one run with its phase fixed; evaluates the exact analytic derivatives.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BaseMotion {
    amplitude_rad: f64,
    angular_frequency: f64,
    phase_rad: f64,
}

impl BaseMotion {
    /// The motion for `condition` with the phase `phase_rad` (the condition's own phase, if
    /// given, is ignored here: the simulator resolves it).
    pub fn new(condition: &VibrationCondition, phase_rad: f64) -> Self {
        Self {
            amplitude_rad: condition.amplitude_deg.to_radians(),
            angular_frequency: TAU * condition.frequency_hz,
            phase_rad,
        }
    }

    /// The phase `phi` in use, rad.
    pub fn phase_rad(&self) -> f64 {
        self.phase_rad
    }

    /// Whether the base is at rest at time `t` (quiet period or zero amplitude).
    #[inline]
    pub fn is_still(&self, t: f64) -> bool {
        t - QUIET_PERIOD_S <= 0.0 || self.amplitude_rad == 0.0
    }

    /// Angle, rate and acceleration at time `t` (s).
    #[inline]
    pub fn at(&self, t: f64) -> BaseKinematics {
        let tau = t - QUIET_PERIOD_S;
        if tau <= 0.0 || self.amplitude_rad == 0.0 {
            return BaseKinematics::default();
        }
        let (sin, cos) = self.argument(t).sin_cos();
        self.combine(tau, sin, cos)
    }

    /// The sine's argument `2 pi f (t - 2) + phi` at time `t`.
    #[inline]
    fn argument(&self, t: f64) -> f64 {
        self.angular_frequency * (t - QUIET_PERIOD_S) + self.phase_rad
    }

    /// Product rule over the ramp `e` and the sine, given `sin`/`cos` of the sine's argument at
    /// `tau = t - 2 > 0`.
    #[inline]
    pub(crate) fn combine(&self, tau: f64, sin: f64, cos: f64) -> BaseKinematics {
        let (e, de, dde) = ramp(tau);
        let a = self.amplitude_rad;
        let w = self.angular_frequency;
        BaseKinematics {
            angle: a * e * sin,
            rate: a * (de * sin + e * w * cos),
            acceleration: a * (dde * sin + 2.0 * de * w * cos - e * w * w * sin),
        }
    }
}

/// Walks the base motion forward in equal time steps, advancing the sine's argument by the
/// angle-addition formulas instead of a fresh `sin_cos` per instant.
#[derive(Debug, Clone, Copy)]
pub(crate) struct BaseCursor {
    motion: BaseMotion,
    t0: f64,
    step_s: f64,
    index: usize,
    rotation: Option<super::trig::Rotation>,
    sin: f64,
    cos: f64,
}

impl BaseCursor {
    /// A cursor at `t0` moving `step_s` per [`BaseCursor::advance`].
    #[inline]
    pub fn new(motion: BaseMotion, t0: f64, step_s: f64) -> Self {
        let (sin, cos) = motion.argument(t0).sin_cos();
        let rotation = super::trig::Rotation::new(motion.angular_frequency * step_s);
        Self {
            motion,
            t0,
            step_s,
            index: 0,
            rotation,
            sin,
            cos,
        }
    }

    /// Moves one step forward.
    #[inline]
    pub fn advance(&mut self) {
        self.index += 1;
        (self.sin, self.cos) = match &self.rotation {
            Some(rotation) => rotation.apply(self.sin, self.cos),
            None => self.motion.argument(self.time()).sin_cos(),
        };
    }

    /// The current time, s.
    #[inline]
    pub fn time(&self) -> f64 {
        self.t0 + self.index as f64 * self.step_s
    }

    /// The kinematics at the current time.
    #[inline]
    pub fn kinematics(&self) -> BaseKinematics {
        let tau = self.time() - QUIET_PERIOD_S;
        if tau <= 0.0 || self.motion.amplitude_rad == 0.0 {
            BaseKinematics::default()
        } else {
            self.motion.combine(tau, self.sin, self.cos)
        }
    }
}

/// The ramp `e(tau) = 3 r^2 - 2 r^3`, `r = tau / T_ramp`, with its first two derivatives.
#[inline]
fn ramp(tau: f64) -> (f64, f64, f64) {
    if tau <= 0.0 {
        (0.0, 0.0, 0.0)
    } else if tau < RAMP_S {
        let r = tau / RAMP_S;
        (
            3.0 * r * r - 2.0 * r * r * r,
            (6.0 * r - 6.0 * r * r) / RAMP_S,
            (6.0 - 12.0 * r) / (RAMP_S * RAMP_S),
        )
    } else {
        (1.0, 0.0, 0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn derivatives_match_finite_differences() {
        let motion = BaseMotion::new(&VibrationCondition::new(8.0, 4.8), 0.7);
        let h = 1e-6;
        for &t in &[2.3, 2.9, 3.5, 7.0] {
            let k = motion.at(t);
            let rate = (motion.at(t + h).angle - motion.at(t - h).angle) / (2.0 * h);
            let acc = (motion.at(t + h).rate - motion.at(t - h).rate) / (2.0 * h);
            assert!(
                (rate - k.rate).abs() < 1e-6 * (1.0 + k.rate.abs()),
                "rate at {t}"
            );
            assert!(
                (acc - k.acceleration).abs() < 1e-4 * (1.0 + k.acceleration.abs()),
                "acc at {t}"
            );
        }
        assert_eq!(motion.at(1.5), BaseKinematics::default());
    }

    #[test]
    fn cursor_matches_direct_evaluation() {
        let motion = BaseMotion::new(&VibrationCondition::new(10.0, 6.4), 1.3);
        let mut cursor = BaseCursor::new(motion, 1.98, 5e-5);
        for _ in 0..4000 {
            let (a, b) = (cursor.kinematics(), motion.at(cursor.time()));
            assert!((a.angle - b.angle).abs() < 1e-14);
            assert!((a.rate - b.rate).abs() < 1e-12);
            assert!((a.acceleration - b.acceleration).abs() < 1e-10);
            cursor.advance();
        }
    }
}
