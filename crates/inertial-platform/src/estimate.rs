//! Gyro-bias calibration and integrated angles, as a real rig would measure them.
//!
//! The base is still for the first 2 s of every run, so the mean of the first readings is the
//! gyro's bias (a reading far off the others, a glitch, left out); afterwards the
//! bias-corrected rate is integrated with the control step.
//!
//! ```
//! use inertial_platform::estimate::{GyroEstimate, GyroIntegrator, GyroIntegratorSettings};
//!
//! let settings = GyroIntegratorSettings {
//!     calibration_samples: 2,
//!     sample_period_s: 0.02,
//!     ..GyroIntegratorSettings::default()
//! };
//! let mut integrator = GyroIntegrator::new(settings)?;
//! integrator.update(0.1);
//! integrator.update(0.3); // bias = 0.2
//! let estimate = integrator.update(1.2);
//! assert_eq!(estimate, GyroEstimate::Tracking { rate_dps: 1.0, angle_deg: 0.02 });
//! # Ok::<(), inertial_platform::Error>(())
//! ```

use crate::error::{Result, check};
use crate::plant::{CONTROL_STEP_S, GyroReadings};

/// Settings of a [`GyroIntegrator`].
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GyroIntegratorSettings {
    /// Number of readings averaged into the bias before integration starts. Default 94 (the
    /// readings of steps 0..93, all inside the 2 s quiet period).
    pub calibration_samples: usize,
    /// Time between readings, s. Default 0.02 (the control step).
    pub sample_period_s: f64,
    /// A calibration reading farther from the median of the calibration readings than this
    /// many times their robust spread is a glitch and left out of the bias (`> 0`; `inf`
    /// keeps every finite reading). The spread is 1.4826 times the readings' median absolute
    /// deviation from their median (the standard deviation, for Gaussian noise), at least
    /// their smallest non-zero deviation from it (a quantised gyro's step, where most
    /// readings fall on one value). Default 10: a Gaussian reading strays 10 standard
    /// deviations with chance 2e-23, so a healthy calibration keeps every reading and its bias
    /// is their mean; a single reading of 100 deg/s among 93 at rest would otherwise move the
    /// bias by 1 deg/s (1 deg of angle every second). Not seen: a glitch among readings that
    /// are all equal (a noise-free gyro), whose smallest deviation is the glitch itself.
    pub calibration_outlier_scales: f64,
}

impl Default for GyroIntegratorSettings {
    fn default() -> Self {
        Self {
            calibration_samples: 94,
            sample_period_s: CONTROL_STEP_S,
            calibration_outlier_scales: 10.0,
        }
    }
}

impl GyroIntegratorSettings {
    /// Checks: `sample_period_s` finite and > 0, `calibration_outlier_scales` > 0 (infinity
    /// allowed).
    ///
    /// # Errors
    /// [`Error::InvalidSetting`](crate::Error::InvalidSetting) naming the field.
    pub fn validate(&self) -> Result<()> {
        check::positive("sample_period_s", self.sample_period_s)?;
        check::require(
            self.calibration_outlier_scales > 0.0,
            "calibration_outlier_scales",
            self.calibration_outlier_scales,
            "must be > 0 (inf: keep every reading)",
        )
    }
}

/// The calibration readings kept in the bias: those within `scales` robust spreads of the
/// readings' median (see [`GyroIntegratorSettings::calibration_outlier_scales`]), as the
/// closed band `(low, high)`; `None` when the band holds every reading (or there are none).
/// `scratch` is overwritten (its capacity reused).
fn calibration_band(readings: &[f64], scales: f64, scratch: &mut Vec<f64>) -> Option<(f64, f64)> {
    if readings.len() < 3 || scales.is_infinite() {
        return None;
    }
    scratch.clear();
    scratch.extend_from_slice(readings);
    let centre = median(scratch)?;
    scratch.clear();
    scratch.extend(readings.iter().map(|r| (r - centre).abs()));
    let smallest = scratch
        .iter()
        .copied()
        .filter(|&d| d > 0.0)
        .fold(f64::INFINITY, f64::min);
    if smallest.is_infinite() {
        return None; // every reading the same
    }
    let spread = (1.4826 * median(scratch)?).max(smallest);
    let bound = scales * spread;
    let band = (centre - bound, centre + bound);
    readings
        .iter()
        .any(|&r| r < band.0 || r > band.1)
        .then_some(band)
}

/// The median of `values` (the mean of the middle two for an even count, in `total_cmp`
/// order), reordering them; `None` when empty.
pub(crate) fn median(values: &mut [f64]) -> Option<f64> {
    let n = values.len();
    if n == 0 {
        return None;
    }
    let (below, &mut upper, _) = values.select_nth_unstable_by(n / 2, f64::total_cmp);
    if n % 2 == 1 {
        return Some(upper);
    }
    let lower = below.iter().copied().max_by(f64::total_cmp)?;
    Some(0.5 * (lower + upper))
}

/// The most calibration readings a [`GyroIntegrator`] reserves room for at construction (more
/// grow the buffer during the calibration).
pub(crate) const RESERVED_CALIBRATION_READINGS: usize = 4096;

/// What a [`GyroIntegrator`] knows after a reading.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum GyroEstimate {
    /// Still averaging the bias.
    Calibrating,
    /// Bias known: the bias-corrected rate (deg/s) and the integrated angle (deg).
    Tracking {
        /// `y - bias`, deg/s.
        rate_dps: f64,
        /// The integrated angle after this reading, deg.
        angle_deg: f64,
    },
}

/// Bias calibration followed by rectangular integration of one gyro channel.
///
/// The first `calibration_samples` readings form the bias (their running mean, and at the
/// end of the calibration the mean of those within the outlier band, see
/// [`GyroIntegratorSettings::calibration_outlier_scales`]); each later reading `y` gives
/// `rate = y - bias` and `angle += rate * sample_period_s`. A non-finite reading counts as a
/// missing sample: it uses up a calibration slot without entering the mean (if every slot was
/// missing the bias is 0), and while tracking it leaves the angle unchanged.
#[derive(Debug, Clone, PartialEq)]
pub struct GyroIntegrator {
    settings: GyroIntegratorSettings,
    seen: usize,
    bias_sum: f64,
    bias_count: usize,
    bias: f64,
    angle_deg: f64,
    /// The finite calibration readings, in order, and room to find their median.
    calibration: Vec<f64>,
    scratch: Vec<f64>,
    /// The band of the calibration readings kept in the bias, when it left some out.
    outlier_band: Option<(f64, f64)>,
    calibration_outliers: usize,
}

impl GyroIntegrator {
    /// A fresh integrator.
    ///
    /// # Errors
    /// From [`GyroIntegratorSettings::validate`].
    pub fn new(settings: GyroIntegratorSettings) -> Result<Self> {
        settings.validate()?;
        Ok(Self::new_unchecked(settings))
    }

    /// The settings in use.
    pub fn settings(&self) -> &GyroIntegratorSettings {
        &self.settings
    }

    /// Forgets everything (bias, angle, count; keeps the buffers).
    pub fn reset(&mut self) {
        self.seen = 0;
        self.bias_sum = 0.0;
        self.bias_count = 0;
        self.bias = 0.0;
        self.angle_deg = 0.0;
        self.calibration.clear();
        self.outlier_band = None;
        self.calibration_outliers = 0;
    }

    fn new_unchecked(settings: GyroIntegratorSettings) -> Self {
        let reserved = settings
            .calibration_samples
            .min(RESERVED_CALIBRATION_READINGS);
        Self {
            settings,
            seen: 0,
            bias_sum: 0.0,
            bias_count: 0,
            bias: 0.0,
            angle_deg: 0.0,
            calibration: Vec::with_capacity(reserved),
            scratch: Vec::with_capacity(reserved),
            outlier_band: None,
            calibration_outliers: 0,
        }
    }

    /// Feeds one reading (deg/s).
    pub fn update(&mut self, reading_dps: f64) -> GyroEstimate {
        let finite = reading_dps.is_finite();
        if self.seen < self.settings.calibration_samples {
            self.seen += 1;
            if finite {
                self.bias_sum += reading_dps;
                self.bias_count += 1;
                self.bias = self.bias_sum / self.bias_count as f64;
                self.calibration.push(reading_dps);
            }
            if self.seen == self.settings.calibration_samples {
                self.leave_out_outliers();
            }
            return GyroEstimate::Calibrating;
        }
        self.seen = self.seen.saturating_add(1);
        if !finite {
            return GyroEstimate::Tracking {
                rate_dps: 0.0,
                angle_deg: self.angle_deg,
            };
        }
        let rate_dps = reading_dps - self.bias;
        self.angle_deg += rate_dps * self.settings.sample_period_s;
        GyroEstimate::Tracking {
            rate_dps,
            angle_deg: self.angle_deg,
        }
    }

    /// The end of the calibration: the readings outside the outlier band leave the bias (a
    /// healthy calibration keeps its running mean, bit for bit).
    fn leave_out_outliers(&mut self) {
        let scales = self.settings.calibration_outlier_scales;
        let Some((low, high)) = calibration_band(&self.calibration, scales, &mut self.scratch)
        else {
            return;
        };
        let kept = || self.calibration.iter().filter(|&&r| r >= low && r <= high);
        let (sum, count) = kept().fold((0.0, 0usize), |(s, n), r| (s + r, n + 1));
        self.calibration_outliers = self.calibration.len() - count;
        self.outlier_band = Some((low, high));
        self.bias_sum = sum;
        self.bias_count = count;
        self.bias = if count > 0 { sum / count as f64 } else { 0.0 };
    }

    /// The calibration readings left out of the bias as glitches (0 before the calibration
    /// ends).
    pub fn calibration_outliers(&self) -> usize {
        self.calibration_outliers
    }

    /// The band `(low, high)` of the calibration readings kept in the bias, deg/s, when the
    /// calibration left some out (`None` otherwise, and before it ends).
    pub fn calibration_band(&self) -> Option<(f64, f64)> {
        self.outlier_band
    }

    /// Integrates a predicted reading (deg/s) in place of a missing one: as
    /// [`update`](Self::update) while tracking; during the calibration, or for a non-finite
    /// prediction, the estimate stays as it is (a prediction never enters the bias).
    pub fn bridge(&mut self, predicted_reading_dps: f64) -> GyroEstimate {
        if !self.is_tracking() || !predicted_reading_dps.is_finite() {
            return self.held();
        }
        self.update(predicted_reading_dps)
    }

    /// Takes back the integration of the last `steps` readings, each `reading_dps` (readings
    /// found bad after they were integrated, e.g. a gyro found frozen at that value); at most
    /// the readings integrated since the calibration.
    pub fn retract(&mut self, reading_dps: f64, steps: usize) -> GyroEstimate {
        let tracked = self.seen.saturating_sub(self.settings.calibration_samples);
        let steps = steps.min(tracked);
        if steps > 0 && reading_dps.is_finite() {
            let rate_dps = reading_dps - self.bias;
            self.angle_deg -= rate_dps * self.settings.sample_period_s * steps as f64;
        }
        self.held()
    }

    /// The estimate without a new reading: the angle held, no rate (`Calibrating` before the
    /// first tracked reading).
    fn held(&self) -> GyroEstimate {
        if self.is_tracking() {
            GyroEstimate::Tracking {
                rate_dps: 0.0,
                angle_deg: self.angle_deg,
            }
        } else {
            GyroEstimate::Calibrating
        }
    }

    /// The bias estimate so far, deg/s.
    pub fn bias_dps(&self) -> f64 {
        self.bias
    }

    /// Whether calibration is over (at least one reading has been integrated).
    pub fn is_tracking(&self) -> bool {
        self.seen > self.settings.calibration_samples
    }

    /// The integrated angle, deg (0 during calibration).
    pub fn angle_deg(&self) -> f64 {
        self.angle_deg
    }
}

/// Integrated platform and base angles from the two gyro channels (the base channel is
/// `y_p + y_b`), each with its own bias calibration.
#[derive(Debug, Clone, PartialEq)]
pub struct IntegratedAngles {
    /// The platform gyro `y_p`.
    pub platform: GyroIntegrator,
    /// The base gyro `y_p + y_b`.
    pub base: GyroIntegrator,
}

impl IntegratedAngles {
    /// Both channels with the same settings.
    ///
    /// # Errors
    /// From [`GyroIntegratorSettings::validate`].
    pub fn new(settings: GyroIntegratorSettings) -> Result<Self> {
        Ok(Self {
            platform: GyroIntegrator::new(settings)?,
            base: GyroIntegrator::new(settings)?,
        })
    }

    /// Feeds one pair of readings; returns the (platform, base) estimates.
    pub fn update(&mut self, readings: GyroReadings) -> (GyroEstimate, GyroEstimate) {
        (
            self.platform.update(readings.y_p),
            self.base.update(readings.base_rate()),
        )
    }

    /// Forgets both channels.
    pub fn reset(&mut self) {
        self.platform.reset();
        self.base.reset();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn calibrated(readings: &[f64], scales: f64) -> GyroIntegrator {
        let settings = GyroIntegratorSettings {
            calibration_samples: readings.len(),
            calibration_outlier_scales: scales,
            ..GyroIntegratorSettings::default()
        };
        let mut g = GyroIntegrator::new(settings).unwrap();
        for &r in readings {
            assert_eq!(g.update(r), GyroEstimate::Calibrating);
        }
        g
    }

    /// Readings of a noisy gyro at rest (a deterministic spread, bias 0.3).
    fn at_rest(n: usize) -> Vec<f64> {
        (0..n)
            .map(|i| 0.3 + 0.05 * ((i * 37 % 23) as f64 - 11.0) / 11.0)
            .collect()
    }

    #[test]
    fn a_healthy_calibration_keeps_its_running_mean_bit_for_bit() {
        let readings = at_rest(94);
        let mut sum = 0.0;
        for r in &readings {
            sum += r;
        }
        let g = calibrated(&readings, 10.0);
        assert_eq!(g.bias_dps().to_bits(), (sum / 94.0).to_bits());
        assert_eq!(g.calibration_outliers(), 0);
        assert_eq!(g.calibration_band(), None);
    }

    #[test]
    fn a_glitch_in_the_calibration_is_left_out_of_the_bias() {
        for glitch in [450.0, -3.0, 1.0] {
            let mut readings = at_rest(94);
            readings[0] = glitch;
            let g = calibrated(&readings, 10.0);
            let rest = &readings[1..];
            let mean = rest.iter().sum::<f64>() / rest.len() as f64;
            assert!(
                (g.bias_dps() - mean).abs() < 1e-12,
                "{glitch}: {}",
                g.bias_dps()
            );
            assert_eq!(g.calibration_outliers(), 1);
            let (low, high) = g.calibration_band().unwrap();
            assert!(low < 0.25 && high > 0.35 && high < 1.0, "{low} {high}");
            // Switched off, the glitch stays in the mean.
            let kept = calibrated(&readings, f64::INFINITY);
            assert_eq!(kept.calibration_outliers(), 0);
            assert!((kept.bias_dps() - mean).abs() > 1e-3);
        }
    }

    #[test]
    fn a_quantised_gyro_keeps_its_readings_one_step_off_the_usual_one() {
        // Most readings on one value, some a quantum away: the spread is the quantum.
        let q = 0.061;
        let mut readings: Vec<f64> = (0..94)
            .map(|i| if i % 7 == 0 { 0.2 + q } else { 0.2 })
            .collect();
        readings[3] = 0.2 - q;
        let g = calibrated(&readings, 10.0);
        assert_eq!(g.calibration_outliers(), 0);
        readings[50] = 0.2 + 11.0 * q;
        let g = calibrated(&readings, 10.0);
        assert_eq!(g.calibration_outliers(), 1);
        // Every reading the same: nothing to leave out.
        let g = calibrated(&[0.5; 20], 10.0);
        assert_eq!((g.calibration_outliers(), g.bias_dps()), (0, 0.5));
    }

    #[test]
    fn the_outlier_factor_must_be_positive() {
        for scales in [0.0, -1.0, f64::NAN] {
            let settings = GyroIntegratorSettings {
                calibration_outlier_scales: scales,
                ..GyroIntegratorSettings::default()
            };
            let err = GyroIntegrator::new(settings).unwrap_err().to_string();
            assert!(err.contains("calibration_outlier_scales"), "{err}");
        }
    }

    #[test]
    fn missing_readings_do_not_enter_the_bias() {
        let settings = GyroIntegratorSettings {
            calibration_samples: 3,
            sample_period_s: 0.5,
            ..GyroIntegratorSettings::default()
        };
        let mut g = GyroIntegrator::new(settings).unwrap();
        assert_eq!(g.update(1.0), GyroEstimate::Calibrating);
        assert_eq!(g.update(f64::NAN), GyroEstimate::Calibrating);
        assert_eq!(g.update(3.0), GyroEstimate::Calibrating);
        assert_eq!(g.bias_dps(), 2.0);
        assert!(!g.is_tracking());
        assert_eq!(
            g.update(4.0),
            GyroEstimate::Tracking {
                rate_dps: 2.0,
                angle_deg: 1.0
            }
        );
        assert_eq!(
            g.update(f64::INFINITY),
            GyroEstimate::Tracking {
                rate_dps: 0.0,
                angle_deg: 1.0
            }
        );
        assert!(g.is_tracking());
        g.reset();
        assert_eq!(g.angle_deg(), 0.0);
        assert_eq!(g.update(5.0), GyroEstimate::Calibrating);
    }
}
