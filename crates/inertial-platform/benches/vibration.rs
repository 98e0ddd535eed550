//! Cost of one vibration analysis per control step.
//!
//! `cargo bench -p inertial-platform --bench vibration`
// criterion_group! generates an undocumented public function.
#![allow(missing_docs)]

use std::f64::consts::TAU;
use std::hint::black_box;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use inertial_platform::vibration::{HorizonForecast, VibrationEstimator, VibrationSettings};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

const SEED: u64 = 20;

/// 300 readings of a 6 deg, 4.8 Hz vibration with 0.05 deg/s noise and a 0.1 deg/s bias.
fn readings() -> Vec<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(SEED);
    let noise = Normal::new(0.0, 0.05).expect("valid sd");
    let rate_amplitude = TAU * 4.8 * 6.0;
    (0..300)
        .map(|k| {
            let t = 0.02 * k as f64;
            0.1 + rate_amplitude * (TAU * 4.8 * t + 0.3).cos() + noise.sample(&mut rng)
        })
        .collect()
}

fn estimate_window(c: &mut Criterion) {
    let readings = readings();
    let mut group = c.benchmark_group("vibration/estimate_window");
    let variants = [
        ("fft256_gn5_default", 256, 5),
        ("fft256_gn0", 256, 0),
        ("fft1024_gn5", 1024, 5),
    ];
    for (name, fft_len, iterations) in variants {
        let settings = VibrationSettings {
            fft_len,
            gauss_newton_iterations: iterations,
            ..VibrationSettings::default()
        };
        let mut estimator = VibrationEstimator::new(settings).expect("valid settings");
        let window = &readings[readings.len() - settings.window_len..];
        group.bench_with_input(BenchmarkId::from_parameter(name), window, |b, window| {
            b.iter(|| {
                estimator
                    .estimate_window(black_box(window))
                    .expect("finite")
            });
        });
    }
    group.finish();
}

/// What a controller does every step: push the reading, analyse, fill a 6-step forecast (rows
/// 0..=6: now and the next 6 steps).
fn control_step(c: &mut Criterion) {
    let readings = readings();
    let mut estimator = VibrationEstimator::new(VibrationSettings::default()).expect("valid");
    let mut forecast = HorizonForecast::new(7);
    for &y in &readings[..100] {
        estimator.push(y);
    }
    let mut k = 100;
    c.bench_function("vibration/push_estimate_forecast", |b| {
        b.iter(|| {
            estimator.push(black_box(readings[k]));
            k = if k + 1 == readings.len() { 100 } else { k + 1 };
            let estimate = estimator.estimate().expect("finite");
            estimate.forecast_into(&mut forecast);
            black_box(forecast.rate_dps()[6])
        });
    });
}

criterion_group!(benches, estimate_window, control_step);
criterion_main!(benches);
