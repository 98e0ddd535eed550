//! The gyro-filter correction: response against the closed form, and phase recovery end to end.

use std::f64::consts::{PI, SQRT_2, TAU};

use inertial_platform::vibration::{GyroFilterModel, VibrationEstimator, VibrationSettings};

use super::signal::{Scenario, Trace};

/// The bilinear transform maps digital frequency f to the analogue prototype frequency
/// `x = tan(pi f / fs) / tan(pi fc / fs)`, where `H(jx) = 1 / (1 - x^2 + j sqrt(2) x)`.
fn closed_form(model: &GyroFilterModel, f: f64) -> (f64, f64) {
    let x =
        (PI * f / model.sample_rate_hz).tan() / (PI * model.cutoff_hz / model.sample_rate_hz).tan();
    let gain = 1.0 / (1.0 + x.powi(4)).sqrt();
    let phase = -(SQRT_2 * x).atan2(1.0 - x * x);
    (gain, phase)
}

#[test]
fn response_matches_the_butterworth_closed_form() {
    let model = GyroFilterModel::default();
    for f in [0.5, 2.4, 3.2, 4.8, 6.4, 10.0, 20.0, 42.0, 100.0] {
        let response = model.response(f);
        let (gain, phase) = closed_form(&model, f);
        assert!(
            (response.gain - gain).abs() < 1e-12,
            "f {f}: {} vs {gain}",
            response.gain
        );
        assert!((response.phase_rad - phase).abs() < 1e-12, "f {f}");
    }
    // -3 dB and -90 degrees at the cut-off.
    let at_cutoff = model.response(42.0);
    assert!((at_cutoff.gain - 0.5f64.sqrt()).abs() < 1e-12);
    assert!((at_cutoff.phase_rad + PI / 2.0).abs() < 1e-12);
}

#[test]
fn coefficients_have_unit_dc_gain() {
    let (c0, c1, c2, a1, a2) = GyroFilterModel::default().coefficients();
    assert!(((c0 + c1 + c2) / (1.0 + a1 + a2) - 1.0).abs() < 1e-12);
}

/// Noise and sensor errors off: the time-domain gyro of the test signal lags the rate by about
/// 9 degrees at 4.8 Hz; the estimate undoes it, recovering the true rate at the last sample.
#[test]
fn lag_correction_recovers_the_true_rate_and_angle() {
    let mut estimator =
        VibrationEstimator::new(VibrationSettings::default()).expect("default settings");
    let window_len = estimator.settings().window_len;
    for (amplitude, frequency) in [(8.0, 4.8), (5.0, 3.2), (10.0, 6.4)] {
        let mut scenario = Scenario::steady(amplitude, frequency, 3);
        scenario.noise = false;
        scenario.sensor_errors = false;
        let trace = Trace::generate(&scenario);
        let t = 6.0;
        let e = estimator
            .estimate_window(trace.window_ending_at(t, window_len))
            .expect("finite");
        let rate_amplitude = TAU * frequency * amplitude;
        // Quantisation (1/65.5 deg/s) is the only error left.
        let rate_err = (e.rate_at(0.0) - trace.rate(t)).abs() / rate_amplitude;
        let angle_err = (e.angle_at(0.0) - trace.angle(t)).abs() / amplitude;
        assert!(rate_err < 1e-4, "f {frequency}: rate error {rate_err}");
        assert!(angle_err < 1e-4, "f {frequency}: angle error {angle_err}");
        // Without the correction the error would be about the lag itself.
        let lag = -e.gyro_phase_rad;
        assert!(lag > 0.1 && lag < 0.3, "lag {lag}");
        let uncorrected = e.measured_rate_at(0.0) - e.offset_dps;
        assert!((uncorrected - trace.rate(t)).abs() / rate_amplitude > 0.3 * lag.sin());
    }
}
