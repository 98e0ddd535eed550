//! The estimator: sample history, spectrum, sine fit, gyro correction, status.

use std::f64::consts::{SQRT_2, TAU};

use super::error::{Result, VibrationError};
use super::estimate::{VibrationEstimate, VibrationQuality, VibrationStatus};
use super::settings::{MIN_WINDOW_LEN, VibrationSettings};
use super::sinefit::{FitWindow, fit_at, refine};
use super::spectrum::SpectrumWorkspace;

/// Estimates the base vibration from the base-gyro signal (`y_p + y_b`, deg/s, one sample per
/// control step).
///
/// Feed it with [`push`](Self::push) once per control step and call
/// [`estimate`](Self::estimate), or analyse a window you hold yourself with
/// [`estimate_window`](Self::estimate_window). Every buffer (history, FFT plan, FFT buffer and
/// scratch) is allocated by [`new`](Self::new); analysing does not allocate.
///
/// Steps of one analysis:
/// 1. Hann window the mean-removed samples, zero-pad to `fft_len`, FFT, take the largest
///    magnitude in `min_frequency_hz..=max_frequency_hz`, refine it by a parabola through the
///    log magnitudes of the peak bin and its neighbours;
/// 2. least-squares fit of `a cos + b sin + c` at that frequency, then up to
///    `gauss_newton_iterations` Gauss-Newton steps on the frequency (four-parameter sine fit);
/// 3. divide the fitted amplitude by the gyro filter's gain at that frequency and add back its
///    phase lag, giving the true base rate; the angle amplitude is the rate amplitude over
///    `2 pi f`;
/// 4. status from the fitted amplitude, the residual, the cycles in the window and the share of
///    clipped readings; the envelope trend between the window's halves is reported as a
///    diagnostic.
///
/// Readings at or beyond `gyro_range_dps` (clipped by the gyro) are left out of the fit, whose
/// sinusoid still describes the others; more than half clipped prevents `Locked`. So are
/// imputed samples ([`push_imputed`](Self::push_imputed)): they fill the spectrum's time grid
/// only, and the fit, its residual and the status describe the measured samples.
///
/// The gyro's scale-factor error cannot be seen from one gyro: amplitudes are those of
/// `(1 + sf) * omega_b`.
#[derive(Debug, Clone)]
pub struct VibrationEstimator {
    settings: VibrationSettings,
    spectrum: SpectrumWorkspace,
    /// Ring buffer of the latest `window_len` samples; `next` is the slot written next.
    history: Vec<f64>,
    /// Per slot of `history`: the sample was imputed ([`push_imputed`](Self::push_imputed)).
    imputed: Vec<bool>,
    /// Imputed samples among the held ones, and the newest samples in a row that are not
    /// measured readings (imputed or gaps: the current run, 0 after a measured reading).
    imputed_held: usize,
    imputed_run: usize,
    next: usize,
    filled: usize,
    /// The history in time order, rebuilt by `estimate`.
    ordered: Vec<f64>,
    ordered_imputed: Vec<bool>,
}

impl VibrationEstimator {
    /// Validates `settings` and allocates every buffer (the FFT is planned here, once).
    ///
    /// # Errors
    /// [`VibrationError::InvalidSetting`] naming the first invalid field (see
    /// [`VibrationSettings::validate`]).
    pub fn new(settings: VibrationSettings) -> Result<Self> {
        settings.validate()?;
        Ok(Self {
            settings,
            spectrum: SpectrumWorkspace::new(settings.fft_len),
            history: vec![0.0; settings.window_len],
            imputed: vec![false; settings.window_len],
            imputed_held: 0,
            imputed_run: 0,
            next: 0,
            filled: 0,
            ordered: Vec::with_capacity(settings.window_len),
            ordered_imputed: Vec::with_capacity(settings.window_len),
        })
    }

    /// The settings in use.
    pub fn settings(&self) -> &VibrationSettings {
        &self.settings
    }

    /// Records one base-gyro sample (deg/s), dropping the oldest once `window_len` are held.
    /// A non-finite sample is kept (so the time base stays right) and makes
    /// [`estimate`](Self::estimate) return [`VibrationError::NonFiniteSample`] until it has
    /// left the window.
    pub fn push(&mut self, reading_dps: f64) {
        self.record(reading_dps, false);
    }

    /// Records a prediction (deg/s, e.g. an earlier locked estimate's
    /// [`measured_rate_at`](super::VibrationEstimate::measured_rate_at)) in place of a bad
    /// reading, if it is finite, the run of samples in a row that are not measured readings
    /// (imputed or gaps) it extends stays within
    /// `max_imputed_share` of the window, and the imputed samples held stay at most half of
    /// the held samples; otherwise records a gap (a non-finite sample, as
    /// [`push`](Self::push) of NaN). Returns whether the prediction was recorded.
    ///
    /// An imputed sample keeps the spectrum's time grid whole and is left out of the fit, its
    /// residual and the status ([`VibrationQuality::imputed_samples`] counts them): the
    /// estimate describes the measured samples only. A run bounds how far the fit is
    /// extrapolated over a gap; the half keeps the measured samples the majority of the
    /// spectrum that starts the fit and of the fit's samples (isolated bad readings, a spike
    /// train, scattered through the window between measured ones, are such imputations).
    ///
    /// [`VibrationQuality::imputed_samples`]: super::VibrationQuality::imputed_samples
    pub fn push_imputed(&mut self, predicted_dps: f64) -> bool {
        let capacity = self.history.len();
        let held = (self.filled + 1).min(capacity);
        let evicted = self.filled == capacity && self.imputed[self.next];
        let imputed = self.imputed_held + 1 - usize::from(evicted);
        let run = self.imputed_run + 1;
        let fits =
            run as f64 <= self.settings.max_imputed_share * capacity as f64 && 2 * imputed <= held;
        if predicted_dps.is_finite() && fits {
            self.record(predicted_dps, true);
            true
        } else {
            self.record(f64::NAN, false);
            false
        }
    }

    fn record(&mut self, value: f64, imputed: bool) {
        let capacity = self.history.len();
        if self.filled == capacity && self.imputed[self.next] {
            self.imputed_held -= 1;
        }
        self.history[self.next] = value;
        self.imputed[self.next] = imputed;
        self.imputed_held += usize::from(imputed);
        // A gap (a non-finite sample) continues the run: a run of bad readings longer than
        // the bound is a gap to its end, not imputed again after its first gap sample.
        self.imputed_run = if imputed || !value.is_finite() {
            self.imputed_run.saturating_add(1)
        } else {
            0
        };
        self.next = (self.next + 1) % capacity;
        self.filled = (self.filled + 1).min(capacity);
    }

    /// Samples currently held (at most `window_len`).
    pub fn len(&self) -> usize {
        self.filled
    }

    /// Imputed samples among the held ones ([`push_imputed`](Self::push_imputed)).
    pub fn imputed_len(&self) -> usize {
        self.imputed_held
    }

    /// True when no sample is held.
    pub fn is_empty(&self) -> bool {
        self.filled == 0
    }

    /// Forgets every sample (e.g. after a gyro fault or a reset of the plant).
    pub fn clear(&mut self) {
        self.next = 0;
        self.filled = 0;
        self.imputed.fill(false);
        self.imputed_held = 0;
        self.imputed_run = 0;
    }

    /// Analyses the pushed samples (all of them once `min_window_len` are held; the last
    /// `window_len` once full).
    ///
    /// # Errors
    /// [`VibrationError::WindowTooShort`] before `min_window_len` samples were pushed,
    /// [`VibrationError::NonFiniteSample`] while a non-finite sample is in the window,
    /// [`VibrationError::NumericalFailure`] if finite samples overflow the fit.
    pub fn estimate(&mut self) -> Result<VibrationEstimate> {
        let capacity = self.history.len();
        let start = (self.next + capacity - self.filled) % capacity;
        self.ordered.clear();
        self.ordered_imputed.clear();
        for i in 0..self.filled {
            self.ordered.push(self.history[(start + i) % capacity]);
        }
        if self.imputed_held > 0 {
            for i in 0..self.filled {
                self.ordered_imputed
                    .push(self.imputed[(start + i) % capacity]);
            }
        }
        analyse(
            &self.settings,
            &mut self.spectrum,
            &self.ordered,
            &self.ordered_imputed,
        )
    }

    /// Analyses `window` (oldest sample first, spaced `sample_period_s`), ignoring the pushed
    /// history.
    ///
    /// # Errors
    /// [`VibrationError::WindowTooShort`] below `min_window_len` samples,
    /// [`VibrationError::WindowTooLong`] above `fft_len`,
    /// [`VibrationError::NonFiniteSample`] naming the first non-finite sample,
    /// [`VibrationError::NumericalFailure`] if finite samples overflow the fit.
    pub fn estimate_window(&mut self, window: &[f64]) -> Result<VibrationEstimate> {
        analyse(&self.settings, &mut self.spectrum, window, &[])
    }
}

/// `imputed`: per sample of `window`, whether it was imputed (left out of the fit); empty
/// when none was.
fn analyse(
    settings: &VibrationSettings,
    spectrum: &mut SpectrumWorkspace,
    window: &[f64],
    imputed: &[bool],
) -> Result<VibrationEstimate> {
    let n = window.len();
    if n < settings.min_window_len {
        return Err(VibrationError::WindowTooShort {
            samples: n,
            required: settings.min_window_len,
        });
    }
    if n > settings.fft_len {
        return Err(VibrationError::WindowTooLong {
            samples: n,
            max: settings.fft_len,
        });
    }
    if let Some((index, &value)) = window.iter().enumerate().find(|(_, y)| !y.is_finite()) {
        return Err(VibrationError::NonFiniteSample { index, value });
    }
    let ts = settings.sample_period_s;
    let mean = window.iter().sum::<f64>() / n as f64;
    if !mean.is_finite() {
        return Err(VibrationError::NumericalFailure { quantity: "mean" });
    }

    let peak = spectrum.peak(
        window,
        mean,
        ts,
        settings.min_frequency_hz,
        settings.max_frequency_hz,
    );
    // Clipped readings are left out of the fit, unless too few others remain.
    let is_imputed = |i: usize| imputed.get(i).copied().unwrap_or(false);
    let imputed_samples = imputed.iter().filter(|&&b| b).count();
    let clipped_samples = window
        .iter()
        .enumerate()
        .filter(|&(i, y)| y.abs() >= settings.gyro_range_dps && !is_imputed(i))
        .count();
    let clip_level = if n - imputed_samples - clipped_samples >= MIN_WINDOW_LEN {
        settings.gyro_range_dps
    } else {
        f64::INFINITY
    };
    let fit_window = FitWindow {
        values: window,
        sample_period_s: ts,
        clip_level,
        imputed,
    };
    let omega_band = (
        TAU * settings.min_frequency_hz,
        TAU * settings.max_frequency_hz,
    );
    let omega_start = (TAU * peak.frequency_hz).clamp(omega_band.0, omega_band.1);
    let start = fit_at(&fit_window, omega_start).ok_or(VibrationError::NumericalFailure {
        quantity: "sine fit",
    })?;
    // Half a bin of the unpadded window: Gauss-Newton's basin is about one bin wide.
    let max_step = 0.5 * TAU / (n as f64 * ts);
    let (fit, gauss_newton_steps) = refine(
        &fit_window,
        start,
        settings.gauss_newton_iterations,
        max_step,
        omega_band,
    );

    let frequency_hz = fit.omega / TAU;
    let reading_amplitude = fit.amplitude();
    // The readings are R cos(w s - beta); at the last sample s = (n - 1) ts / 2.
    let beta = fit.sin_coef.atan2(fit.cos_coef);
    let reading_phase_last = fit.omega * 0.5 * (n - 1) as f64 * ts - beta;
    let filter = settings.gyro_filter.response(frequency_hz);
    let rate_amplitude_dps = reading_amplitude / filter.gain;
    // omega_b = W cos(.) and theta_b = A sin(.) share the phase.
    let phase_rad = (reading_phase_last - filter.phase_rad).rem_euclid(TAU);
    let amplitude_deg = rate_amplitude_dps / fit.omega;

    // Envelope trend: amplitude fitted to the newer half minus the older half, at the same
    // frequency. Near 0 for a steady vibration; large while it ramps in or changes.
    let half = n / 2;
    let half_amplitude = |range| {
        fit_at(&fit_window.part(range), fit.omega).map_or(reading_amplitude, |f| f.amplitude())
    };
    let envelope_change = (half_amplitude(half..n) - half_amplitude(0..half))
        / reading_amplitude.max(f64::MIN_POSITIVE);

    let residual_rms_dps = (fit.sse / fit_window.used() as f64).sqrt();
    let fitted_rms = reading_amplitude / SQRT_2;
    let residual_ratio = residual_rms_dps / fitted_rms.max(f64::MIN_POSITIVE);
    let cycles_in_window = frequency_hz * n as f64 * ts;

    let steady = residual_rms_dps
        <= (settings.lock_residual_ratio * fitted_rms).max(settings.noise_allowance_dps);
    let status = if rate_amplitude_dps < settings.quiet_rate_amplitude_dps {
        VibrationStatus::Quiet
    } else if steady
        && cycles_in_window >= settings.min_cycles
        && !peak.at_band_edge
        && 2 * clipped_samples <= n
    {
        VibrationStatus::Locked
    } else {
        VibrationStatus::Settling
    };

    let estimate = VibrationEstimate {
        status,
        frequency_hz,
        amplitude_deg,
        rate_amplitude_dps,
        phase_rad,
        offset_dps: fit.offset,
        gyro_gain: filter.gain,
        gyro_phase_rad: filter.phase_rad,
        sample_period_s: ts,
        quality: VibrationQuality {
            spectral_frequency_hz: peak.frequency_hz,
            gauss_newton_steps,
            residual_rms_dps,
            residual_ratio: residual_ratio.min(f64::MAX),
            envelope_change: envelope_change.clamp(-f64::MAX, f64::MAX),
            cycles_in_window,
            peak_at_band_edge: peak.at_band_edge,
            window_samples: n,
            clipped_samples,
            imputed_samples,
        },
    };
    let values = [
        ("amplitude", amplitude_deg),
        ("rate amplitude", rate_amplitude_dps),
        ("phase", phase_rad),
        ("offset", fit.offset),
        ("residual", residual_rms_dps),
    ];
    match values.iter().find(|(_, v)| !v.is_finite()) {
        Some(&(quantity, _)) => Err(VibrationError::NumericalFailure { quantity }),
        None => Ok(estimate),
    }
}
