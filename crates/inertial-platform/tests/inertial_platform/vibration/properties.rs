//! Property tests: exact recovery of clean sinusoids, finiteness on arbitrary data.

use std::f64::consts::TAU;

use inertial_platform::vibration::{
    HorizonForecast, VibrationError, VibrationEstimate, VibrationEstimator, VibrationSettings,
    VibrationStatus,
};
use proptest::prelude::*;
use proptest::test_runner::FileFailurePersistence;

fn wrapped_difference(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(TAU);
    d.min(TAU - d)
}

fn all_finite(e: &VibrationEstimate) -> bool {
    let q = &e.quality;
    [
        e.frequency_hz,
        e.amplitude_deg,
        e.rate_amplitude_dps,
        e.phase_rad,
        e.offset_dps,
        e.gyro_gain,
        e.gyro_phase_rad,
        q.spectral_frequency_hz,
        q.residual_rms_dps,
        q.residual_ratio,
        q.cycles_in_window,
        q.envelope_change,
    ]
    .iter()
    .all(|v| v.is_finite())
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 256,
        failure_persistence: Some(Box::new(FileFailurePersistence::Direct(
            "proptest-regressions/vibration.txt",
        ))),
        ..ProptestConfig::default()
    })]

    /// A noise-free reading of `A sin(2 pi f t + phi)` through the modelled gyro filter is
    /// recovered to rounding: the pipeline is consistent with its own model.
    #[test]
    fn clean_sinusoids_are_recovered(
        rate_amplitude in 1.0f64..480.0,
        frequency in 2.0f64..12.0,
        phase in 0.0f64..TAU,
        offset in -1.0f64..1.0,
    ) {
        let settings = VibrationSettings::default();
        let mut estimator = VibrationEstimator::new(settings).unwrap();
        let n = settings.window_len;
        let response = settings.gyro_filter.response(frequency);
        let omega = TAU * frequency;
        // Within the gyro's +-500 deg/s range (clipping is tested in transients.rs).
        let amplitude = rate_amplitude / omega;
        let window: Vec<f64> = (0..n)
            .map(|i| {
                let tau = (i as f64 - (n - 1) as f64) * settings.sample_period_s;
                offset + response.gain * omega * amplitude
                    * (omega * tau + phase + response.phase_rad).cos()
            })
            .collect();
        let e = estimator.estimate_window(&window).unwrap();
        prop_assert_eq!(e.status, VibrationStatus::Locked);
        prop_assert!((e.frequency_hz - frequency).abs() / frequency < 1e-8, "f {}", e.frequency_hz);
        prop_assert!((e.amplitude_deg - amplitude).abs() / amplitude < 1e-7, "A {}", e.amplitude_deg);
        prop_assert!(wrapped_difference(e.phase_rad, phase) < 1e-6, "phase {}", e.phase_rad);
        prop_assert!((e.offset_dps - offset).abs() < 1e-6);
        prop_assert!((0.0..TAU).contains(&e.phase_rad));
    }

    /// Any finite window of any allowed length gives a finite estimate and forecast.
    #[test]
    fn arbitrary_finite_windows_give_finite_results(
        window in prop::collection::vec(-1e4f64..1e4, 8..=300),
    ) {
        let settings = VibrationSettings {
            min_window_len: 8,
            window_len: 300,
            fft_len: 512,
            ..Default::default()
        };
        let mut estimator = VibrationEstimator::new(settings).unwrap();
        let e = estimator.estimate_window(&window).unwrap();
        prop_assert!(all_finite(&e), "{:?}", e);
        let mut forecast = HorizonForecast::new(10);
        e.forecast_into(&mut forecast);
        prop_assert!(forecast.angle_deg().iter().chain(forecast.rate_dps())
            .chain(forecast.measured_rate_dps()).all(|v| v.is_finite()));
    }

    /// A non-finite sample anywhere is reported at its index.
    #[test]
    fn non_finite_samples_are_located(
        len in 25usize..=75,
        position in 0usize..75,
        bad in prop::sample::select(vec![f64::NAN, f64::INFINITY, f64::NEG_INFINITY]),
    ) {
        let mut estimator = VibrationEstimator::new(VibrationSettings::default()).unwrap();
        let index = position % len;
        let mut window: Vec<f64> = (0..len).map(|i| (0.9 * i as f64).sin()).collect();
        window[index] = bad;
        match estimator.estimate_window(&window) {
            Err(VibrationError::NonFiniteSample { index: got, .. }) => prop_assert_eq!(got, index),
            other => prop_assert!(false, "unexpected {:?}", other),
        }
    }
}
