//! Imputed samples (`VibrationEstimator::push_imputed`): bounded in share, left out of the fit.

use std::f64::consts::TAU;

use inertial_platform::vibration::{
    VibrationError, VibrationEstimate, VibrationEstimator, VibrationSettings, VibrationStatus,
};

/// The readings of `theta_b = 6 sin(2 pi 4.8 t + 1)` (no noise), as the base gyro reports
/// them, plus a bias of 0.1 deg/s.
fn reading(settings: &VibrationSettings, k: usize) -> f64 {
    let (amplitude, frequency, phase) = (6.0, 4.8, 1.0);
    let filter = settings.gyro_filter.response(frequency);
    let omega = TAU * frequency;
    let t = settings.sample_period_s * k as f64;
    0.1 + filter.gain * omega * amplitude * (omega * t + phase + filter.phase_rad).cos()
}

fn close(a: &VibrationEstimate, b: &VibrationEstimate) -> bool {
    (a.frequency_hz - b.frequency_hz).abs() < 1e-9
        && (a.amplitude_deg - b.amplitude_deg).abs() < 1e-9
        && (a.phase_rad - b.phase_rad).abs() < 1e-9
        && (a.offset_dps - b.offset_dps).abs() < 1e-9
}

#[test]
fn an_imputed_sample_is_left_out_of_the_fit_and_its_residual() {
    let settings = VibrationSettings::default();
    let n = settings.window_len;
    let mut clean = VibrationEstimator::new(settings).unwrap();
    let mut imputed = VibrationEstimator::new(settings).unwrap();
    for k in 0..n {
        clean.push(reading(&settings, k));
        // Three wrong predictions 50 deg/s off: counted in the fit they would bend it and
        // leave a residual far above the lock's.
        if [10, 40, 70].contains(&k) {
            assert!(imputed.push_imputed(reading(&settings, k) + 50.0));
        } else {
            imputed.push(reading(&settings, k));
        }
    }
    assert_eq!(imputed.imputed_len(), 3);
    let (clean, imputed) = (clean.estimate().unwrap(), imputed.estimate().unwrap());
    assert_eq!(imputed.status, VibrationStatus::Locked);
    assert_eq!(imputed.quality.imputed_samples, 3);
    assert_eq!(clean.quality.imputed_samples, 0);
    assert_eq!(imputed.quality.window_samples, n);
    assert!(close(&clean, &imputed), "{clean:?}\n{imputed:?}");
    // The residual is the measured samples' (here rounding only).
    assert!(imputed.quality.residual_rms_dps < 1e-9, "{imputed:?}");
}

#[test]
fn imputed_samples_stay_within_their_share_and_a_gap_beyond_it_loses_the_estimate() {
    let settings = VibrationSettings::default();
    let n = settings.window_len;
    let bound = (settings.max_imputed_share * n as f64).floor() as usize;
    assert_eq!(bound, 7);
    let mut estimator = VibrationEstimator::new(settings).unwrap();
    for k in 0..n {
        estimator.push(reading(&settings, k));
    }
    // A gap of `bound` predictions is imputed; the estimate stays locked.
    for k in n..n + bound {
        assert!(estimator.push_imputed(reading(&settings, k)), "step {k}");
        let estimate = estimator.estimate().unwrap();
        assert_eq!(estimate.status, VibrationStatus::Locked);
    }
    // One more is a gap: no estimate until it has left the window.
    let gap = n + bound;
    assert!(!estimator.push_imputed(reading(&settings, gap)));
    assert_eq!(estimator.imputed_len(), bound);
    for k in gap + 1..gap + n {
        assert!(
            matches!(
                estimator.estimate(),
                Err(VibrationError::NonFiniteSample { .. })
            ),
            "step {k}"
        );
        estimator.push(reading(&settings, k));
    }
    estimator.push(reading(&settings, gap + n));
    assert_eq!(
        estimator.estimate().unwrap().status,
        VibrationStatus::Locked
    );
    // The imputed samples left the window before it: the share is free again.
    assert_eq!(estimator.imputed_len(), 0);
    assert!(estimator.push_imputed(reading(&settings, gap + n + 1)));
    // A non-finite prediction is a gap, whatever the share; 0 imputes nothing.
    assert!(!estimator.push_imputed(f64::NAN));
    let mut never = VibrationEstimator::new(VibrationSettings {
        max_imputed_share: 0.0,
        ..settings
    })
    .unwrap();
    for k in 0..n {
        never.push(reading(&settings, k));
    }
    assert!(!never.push_imputed(reading(&settings, n)));
    assert!(never.estimate().is_err());
    // `clear` forgets the imputed samples too.
    estimator.clear();
    assert_eq!(estimator.imputed_len(), 0);
}

#[test]
fn scattered_imputations_keep_the_estimate_up_to_half_the_window_and_a_long_run_is_a_gap() {
    let settings = VibrationSettings::default();
    let n = settings.window_len;
    let mut estimator = VibrationEstimator::new(settings).unwrap();
    let mut clean = VibrationEstimator::new(settings).unwrap();
    for k in 0..n {
        estimator.push(reading(&settings, k));
        clean.push(reading(&settings, k));
    }
    // Every third sample imputed (a spike train), 50 deg/s off: 25 of 75, far beyond the run
    // bound of 7 in all but never more than one in a row; the fit reads the others.
    for k in n..2 * n {
        clean.push(reading(&settings, k));
        if k % 3 == 0 {
            assert!(
                estimator.push_imputed(reading(&settings, k) + 50.0),
                "step {k}"
            );
        } else {
            estimator.push(reading(&settings, k));
        }
    }
    assert_eq!(estimator.imputed_len(), 25);
    let estimate = estimator.estimate().unwrap();
    assert_eq!(estimate.status, VibrationStatus::Locked);
    assert!(close(&estimate, &clean.estimate().unwrap()), "{estimate:?}");
    // Imputed samples beyond half of the held ones are a gap.
    let mut half = VibrationEstimator::new(settings).unwrap();
    for k in 0..n {
        half.push(reading(&settings, k));
    }
    let mut recorded = 0;
    for k in n..3 * n {
        if k % 2 == 0 {
            if !half.push_imputed(reading(&settings, k)) {
                break;
            }
            recorded += 1;
        } else {
            half.push(reading(&settings, k));
        }
        assert!(2 * half.imputed_len() <= half.len(), "step {k}");
    }
    assert!(recorded >= 37, "{recorded}");
    assert!(half.estimate().is_err());
    // A run of bad samples longer than the bound stays a gap to its end (a gap sample does
    // not start a new run of imputations).
    let mut run = VibrationEstimator::new(settings).unwrap();
    for k in 0..n {
        run.push(reading(&settings, k));
    }
    for k in n..n + 7 {
        assert!(run.push_imputed(reading(&settings, k)));
    }
    for k in n + 7..n + 20 {
        assert!(!run.push_imputed(reading(&settings, k)), "step {k}");
    }
}
