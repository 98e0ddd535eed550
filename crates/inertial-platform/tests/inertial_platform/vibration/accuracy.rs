//! Accuracy with noise and sensor errors on, at the paper's conditions.

use std::f64::consts::TAU;

use inertial_platform::vibration::{
    HorizonForecast, VibrationEstimator, VibrationSettings, VibrationStatus,
};

use super::signal::{Scenario, Trace};
use super::{CONDITIONS, SEEDS_PER_CONDITION, seed};

/// The ramp ends at 3 s; at 4.5 s the default 1.5 s window holds only full-amplitude motion.
const ANALYSIS_TIME_S: f64 = 4.5;

fn estimator() -> VibrationEstimator {
    VibrationEstimator::new(VibrationSettings::default()).expect("default settings are valid")
}

/// Frequency within 0.5 %, amplitude within 2 %. The base gyro's scale-factor error sf (sd 1 %)
/// is invisible from the base gyro alone, so the amplitude reference is the amplitude the gyro
/// reports, `(1 + sf) A`; `sensor_errors_off` checks against `A` itself.
#[test]
fn frequency_and_amplitude_from_the_last_one_and_a_half_seconds() {
    let mut estimator = estimator();
    let window_len = estimator.settings().window_len;
    let (mut worst_f, mut worst_a, mut worst_spectral) = (0.0f64, 0.0f64, 0.0f64);
    for (c, &(amplitude, frequency)) in CONDITIONS.iter().enumerate() {
        for run in 0..SEEDS_PER_CONDITION {
            let trace = Trace::generate(&Scenario::steady(amplitude, frequency, seed(c, run)));
            let estimate = estimator
                .estimate_window(trace.window_ending_at(ANALYSIS_TIME_S, window_len))
                .expect("finite window");
            let seen_amplitude = amplitude * (1.0 + trace.scale_factor_error);
            let f_err = (estimate.frequency_hz - frequency).abs() / frequency;
            let a_err = (estimate.amplitude_deg - seen_amplitude).abs() / seen_amplitude;
            assert_eq!(
                estimate.status,
                VibrationStatus::Locked,
                "A {amplitude} f {frequency}"
            );
            assert!(
                f_err <= 0.005,
                "A {amplitude} f {frequency} run {run}: f error {f_err}"
            );
            assert!(
                a_err <= 0.02,
                "A {amplitude} f {frequency} run {run}: A error {a_err}"
            );
            // The offset is the turn-on bias (sd 0.1) plus drift (sd 0.005) plus noise.
            let offset_err = (estimate.offset_dps - trace.bias_dps).abs();
            assert!(
                offset_err < 0.05,
                "offset {} bias {}",
                estimate.offset_dps,
                trace.bias_dps
            );
            let spectral = estimate.quality.spectral_frequency_hz;
            worst_spectral = worst_spectral.max((spectral - frequency).abs() / frequency);
            worst_f = worst_f.max(f_err);
            worst_a = worst_a.max(a_err);
        }
    }
    println!(
        "noise + sensor errors: worst relative error f {worst_f:.2e} (FFT peak alone \
         {worst_spectral:.2e}), A vs (1+sf)A {worst_a:.2e}"
    );
}

#[test]
fn sensor_errors_off_amplitude_against_the_true_amplitude() {
    let mut estimator = estimator();
    let window_len = estimator.settings().window_len;
    let mut worst_a = 0.0f64;
    for (c, &(amplitude, frequency)) in CONDITIONS.iter().enumerate() {
        for run in 0..SEEDS_PER_CONDITION {
            let mut scenario = Scenario::steady(amplitude, frequency, seed(c, run));
            scenario.sensor_errors = false;
            let trace = Trace::generate(&scenario);
            let estimate = estimator
                .estimate_window(trace.window_ending_at(ANALYSIS_TIME_S, window_len))
                .expect("finite window");
            let a_err = (estimate.amplitude_deg - amplitude).abs() / amplitude;
            let f_err = (estimate.frequency_hz - frequency).abs() / frequency;
            assert!(f_err <= 0.005, "f error {f_err}");
            assert!(
                a_err <= 0.02,
                "A {amplitude} f {frequency} run {run}: A error {a_err}"
            );
            worst_a = worst_a.max(a_err);
        }
    }
    println!("noise only: worst relative amplitude error {worst_a:.2e}");
}

/// Forecasts made every control step from 4.5 s to 13.8 s, compared one horizon (6 steps,
/// 0.12 s) ahead with the true base rate and angle (sensor errors included, so the unobservable
/// scale factor counts against the forecast) and with the gyro reading there.
#[test]
fn forecast_one_horizon_ahead() {
    const HORIZON: usize = 6;
    let mut estimator = estimator();
    let window_len = estimator.settings().window_len;
    let mut forecast = HorizonForecast::new(HORIZON);
    let mut worst = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for (c, &(amplitude, frequency)) in CONDITIONS.iter().enumerate() {
        for run in 0..SEEDS_PER_CONDITION {
            let trace = Trace::generate(&Scenario::steady(amplitude, frequency, seed(c, run)));
            let (mut rate_sq, mut angle_sq, mut reading_sq, mut count) = (0.0, 0.0, 0.0, 0.0);
            let mut seen_rate_sq = 0.0;
            let gain = 1.0 + trace.scale_factor_error;
            let first = (ANALYSIS_TIME_S / 0.02).round() as usize - 1;
            let last = trace.readings_dps.len() - 1 - HORIZON;
            for k in first..=last {
                let t = Trace::time(k);
                let estimate = estimator
                    .estimate_window(trace.window_ending_at(t, window_len))
                    .expect("finite window");
                estimate.forecast_into(&mut forecast);
                let ahead = t + HORIZON as f64 * 0.02;
                let rate = forecast.rate_dps()[HORIZON - 1];
                rate_sq += (rate - trace.rate(ahead)).powi(2);
                seen_rate_sq += (rate - gain * trace.rate(ahead)).powi(2);
                angle_sq += (forecast.angle_deg()[HORIZON - 1] - trace.angle(ahead)).powi(2);
                reading_sq += (forecast.measured_rate_dps()[HORIZON - 1]
                    - trace.readings_dps[k + HORIZON])
                    .powi(2);
                count += 1.0;
            }
            let rate_amplitude = TAU * frequency * amplitude;
            let rate_rms = (rate_sq / count).sqrt() / rate_amplitude;
            let angle_rms = (angle_sq / count).sqrt() / amplitude;
            let reading_rms = (reading_sq / count).sqrt() / rate_amplitude;
            let seen_rate_rms = (seen_rate_sq / count).sqrt() / rate_amplitude;
            assert!(
                rate_rms <= 0.03,
                "A {amplitude} f {frequency} run {run}: rate {rate_rms}"
            );
            assert!(
                angle_rms <= 0.03,
                "A {amplitude} f {frequency} run {run}: angle {angle_rms}"
            );
            // Against the rate the gyro can see, (1 + sf) omega_b, and against the reading
            // itself, only the estimator's own error is left.
            assert!(
                seen_rate_rms <= 0.005,
                "A {amplitude} f {frequency}: {seen_rate_rms}"
            );
            assert!(
                reading_rms <= 0.005,
                "A {amplitude} f {frequency}: reading {reading_rms}"
            );
            worst = (
                worst.0.max(rate_rms),
                worst.1.max(angle_rms),
                worst.2.max(reading_rms),
                worst.3.max(seen_rate_rms),
            );
        }
    }
    println!(
        "forecast 6 steps ahead, worst RMS / amplitude: rate {:.2e}, angle {:.2e}, \
         reading {:.2e}, rate vs (1+sf) rate {:.2e}",
        worst.0, worst.1, worst.2, worst.3
    );
}

/// The push/estimate path analyses the same window as estimate_window.
#[test]
fn pushed_history_matches_an_explicit_window() {
    let mut pushed = estimator();
    let mut explicit = estimator();
    let window_len = pushed.settings().window_len;
    let trace = Trace::generate(&Scenario::steady(8.0, 4.8, 7));
    for (k, &reading) in trace.readings_dps.iter().enumerate().take(300) {
        pushed.push(reading);
        if k + 1 >= window_len && k % 37 == 0 {
            let a = pushed.estimate().expect("finite");
            let b = explicit
                .estimate_window(trace.window_ending_at(Trace::time(k), window_len))
                .expect("finite");
            assert_eq!(a, b, "k {k}");
        }
    }
    assert_eq!(pushed.len(), window_len);
}

/// No state leaks between analyses: the same window gives bitwise the same estimate from a
/// fresh estimator, a clone, and one that analysed other windows before.
#[test]
fn analyses_are_deterministic_and_independent() {
    fn assert_send_sync<T: Send + Sync>() {}
    assert_send_sync::<VibrationEstimator>();

    let trace = Trace::generate(&Scenario::steady(6.0, 4.8, 9));
    let window_len = VibrationSettings::default().window_len;
    let window = trace.window_ending_at(6.0, window_len);
    let mut fresh = estimator();
    let reference = fresh.estimate_window(window).expect("finite");
    let mut used = estimator();
    for t in [3.0, 9.0, 12.5] {
        used.estimate_window(trace.window_ending_at(t, window_len))
            .expect("finite");
    }
    let mut cloned = used.clone();
    assert_eq!(used.estimate_window(window).expect("finite"), reference);
    assert_eq!(cloned.estimate_window(window).expect("finite"), reference);
}
