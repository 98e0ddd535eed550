//! Accuracy with noise (and sensor errors) on, at the paper's conditions, on the simulator's
//! base gyro and on the spec-derived generator.

use std::f64::consts::TAU;

use inertial_platform::vibration::{
    HorizonForecast, VibrationEstimator, VibrationSettings, VibrationStatus,
};

use super::super::common::SEED;
use super::record::both_sources;
use super::signal::{Scenario, Trace};
use super::{CONDITIONS, SEEDS_PER_CONDITION, seed};

/// The ramp ends at 3 s; at 4.5 s the default 1.5 s window holds only full-amplitude motion.
const ANALYSIS_TIME_S: f64 = 4.5;

fn estimator() -> VibrationEstimator {
    VibrationEstimator::new(VibrationSettings::default()).expect("default settings are valid")
}

/// Worst errors over the runs of one test, per source.
#[derive(Default)]
struct Worst(Vec<(&'static str, [f64; 4])>);

impl Worst {
    fn update(&mut self, source: &'static str, errors: [f64; 4]) {
        match self.0.iter_mut().find(|(s, _)| *s == source) {
            Some((_, worst)) => {
                for (w, e) in worst.iter_mut().zip(errors) {
                    *w = w.max(e);
                }
            }
            None => self.0.push((source, errors)),
        }
    }
}

/// Frequency within 0.5 %, amplitude within 2 %. The base gyro's scale-factor error sf (sd 1 %)
/// is invisible from the base gyro alone, so the amplitude reference is the amplitude the gyro
/// reports, `(1 + sf) A`; `sensor_errors_off_amplitude_against_the_true_amplitude` checks
/// against `A` itself.
#[test]
fn frequency_and_amplitude_from_the_last_one_and_a_half_seconds() {
    let mut estimator = estimator();
    let window_len = estimator.settings().window_len;
    let mut worst = Worst::default();
    for (c, &(amplitude, frequency)) in CONDITIONS.iter().enumerate() {
        for run in 0..SEEDS_PER_CONDITION {
            for record in both_sources(amplitude, frequency, seed(c, run), true) {
                let label = format!("{} A {amplitude} f {frequency} run {run}", record.source());
                let estimate = estimator
                    .estimate_window(record.window_ending_at(ANALYSIS_TIME_S, window_len))
                    .expect("finite window");
                let seen_amplitude = amplitude * (1.0 + record.scale_factor_error());
                let f_err = (estimate.frequency_hz - frequency).abs() / frequency;
                let a_err = (estimate.amplitude_deg - seen_amplitude).abs() / seen_amplitude;
                let spectral = estimate.quality.spectral_frequency_hz;
                let spectral_err = (spectral - frequency).abs() / frequency;
                assert_eq!(estimate.status, VibrationStatus::Locked, "{label}");
                assert!(f_err <= 0.005, "{label}: f error {f_err}");
                assert!(a_err <= 0.02, "{label}: A error {a_err}");
                // The offset is the turn-on bias (sd 0.1) plus drift (sd 0.005) plus noise.
                let offset_err = (estimate.offset_dps - record.bias_dps()).abs();
                assert!(offset_err < 0.05, "{label}: offset error {offset_err}");
                worst.update(record.source(), [f_err, spectral_err, a_err, offset_err]);
            }
        }
    }
    for (source, [f, spectral, a, offset]) in worst.0 {
        println!(
            "{source}, noise + sensor errors: worst relative error f {f:.2e} (FFT peak alone \
             {spectral:.2e}), A vs (1+sf)A {a:.2e}; offset vs bias {offset:.2e} deg/s"
        );
    }
}

#[test]
fn sensor_errors_off_amplitude_against_the_true_amplitude() {
    let mut estimator = estimator();
    let window_len = estimator.settings().window_len;
    let mut worst = Worst::default();
    for (c, &(amplitude, frequency)) in CONDITIONS.iter().enumerate() {
        for run in 0..SEEDS_PER_CONDITION {
            for record in both_sources(amplitude, frequency, seed(c, run), false) {
                let label = format!("{} A {amplitude} f {frequency} run {run}", record.source());
                let estimate = estimator
                    .estimate_window(record.window_ending_at(ANALYSIS_TIME_S, window_len))
                    .expect("finite window");
                let a_err = (estimate.amplitude_deg - amplitude).abs() / amplitude;
                let f_err = (estimate.frequency_hz - frequency).abs() / frequency;
                assert!(f_err <= 0.005, "{label}: f error {f_err}");
                assert!(a_err <= 0.02, "{label}: A error {a_err}");
                worst.update(record.source(), [f_err, a_err, 0.0, 0.0]);
            }
        }
    }
    for (source, [f, a, ..]) in worst.0 {
        println!("{source}, noise only: worst relative error f {f:.2e}, A {a:.2e}");
    }
}

/// Forecasts made every control step from 4.5 s to 13.86 s, compared one horizon (6 steps,
/// 0.12 s) ahead with the true base rate and angle (sensor errors included, so the unobservable
/// scale factor counts against the forecast), with `(1 + sf)` times the true rate, and with the
/// gyro reading there.
#[test]
fn forecast_one_horizon_ahead() {
    const HORIZON: usize = 6;
    let mut estimator = estimator();
    let window_len = estimator.settings().window_len;
    let mut forecast = HorizonForecast::new(HORIZON + 1);
    let mut worst = Worst::default();
    for (c, &(amplitude, frequency)) in CONDITIONS.iter().enumerate() {
        for run in 0..SEEDS_PER_CONDITION {
            for record in both_sources(amplitude, frequency, seed(c, run), true) {
                let label = format!("{} A {amplitude} f {frequency} run {run}", record.source());
                let gain = 1.0 + record.scale_factor_error();
                let readings = record.readings_dps();
                let mut sums = [0.0; 4];
                let mut count = 0.0;
                let first = (ANALYSIS_TIME_S / 0.02).round() as usize - 1;
                for k in first..readings.len() - HORIZON {
                    let t = Trace::time(k);
                    let estimate = estimator
                        .estimate_window(record.window_ending_at(t, window_len))
                        .expect("finite window");
                    estimate.forecast_into(&mut forecast);
                    let ahead = t + HORIZON as f64 * 0.02;
                    let rate = forecast.rate_dps()[HORIZON];
                    let errors = [
                        rate - record.rate(ahead),
                        forecast.angle_deg()[HORIZON] - record.angle(ahead),
                        rate - gain * record.rate(ahead),
                        forecast.measured_rate_dps()[HORIZON] - readings[k + HORIZON],
                    ];
                    for (sum, e) in sums.iter_mut().zip(errors) {
                        *sum += e * e;
                    }
                    count += 1.0;
                }
                let rate_amplitude = TAU * frequency * amplitude;
                let scale = [rate_amplitude, amplitude, rate_amplitude, rate_amplitude];
                let rms: Vec<f64> = sums
                    .iter()
                    .zip(scale)
                    .map(|(s, a)| (s / count).sqrt() / a)
                    .collect();
                assert!(rms[0] <= 0.03, "{label}: rate RMS {}", rms[0]);
                assert!(rms[1] <= 0.03, "{label}: angle RMS {}", rms[1]);
                // Against what the gyro can see, only the estimator's own error is left.
                assert!(
                    rms[2] <= 0.005,
                    "{label}: rate vs (1 + sf) rate RMS {}",
                    rms[2]
                );
                assert!(rms[3] <= 0.005, "{label}: reading RMS {}", rms[3]);
                worst.update(record.source(), [rms[0], rms[1], rms[2], rms[3]]);
            }
        }
    }
    for (source, [rate, angle, seen, reading]) in worst.0 {
        println!(
            "{source}, forecast 6 steps ahead, worst RMS / amplitude: rate {rate:.2e}, angle \
             {angle:.2e}, rate vs (1+sf) rate {seen:.2e}, reading {reading:.2e}"
        );
    }
}

/// The push/estimate path analyses the same window as estimate_window.
#[test]
fn pushed_history_matches_an_explicit_window() {
    let mut pushed = estimator();
    let mut explicit = estimator();
    let window_len = pushed.settings().window_len;
    let trace = Trace::generate(&Scenario::steady(8.0, 4.8, SEED));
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

    let trace = Trace::generate(&Scenario::steady(6.0, 4.8, SEED + 1));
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
