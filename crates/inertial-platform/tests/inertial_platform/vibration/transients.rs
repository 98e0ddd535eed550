//! Documented behaviour while the vibration ramps in or changes.
//!
//! With the default settings: `Quiet` while the window holds the still base; `Settling` while
//! it mixes the ramp (or two different vibrations); `Locked` and accurate (f 0.5 %, A 2 %) from
//! 1.5 s + one step after the new motion is steady; and whenever `Locked` in between, the
//! estimate lies between the old and the new vibration.

use inertial_platform::vibration::{
    HorizonForecast, VibrationError, VibrationEstimate, VibrationEstimator, VibrationSettings,
    VibrationStatus,
};

use super::record::{BaseGyroRecord, both_sources};
use super::signal::{QUIET_S, RAMP_S, STEP_S, Scenario, Trace};
use super::{CONDITIONS, seed};

/// Window length plus one step: from then on the window holds only the new motion (and the
/// gyro filter's 20 ms transient has left it).
const TRACKING_TIME_S: f64 = 1.5 + STEP_S;

fn estimator() -> VibrationEstimator {
    VibrationEstimator::new(VibrationSettings::default()).expect("default settings are valid")
}

/// Every estimate from `from_s` to the end of the trace, with its time.
fn timeline(trace: &dyn BaseGyroRecord, from_s: f64) -> Vec<(f64, VibrationEstimate)> {
    let mut estimator = estimator();
    let window_len = estimator.settings().window_len;
    let first = ((from_s / STEP_S).round() as usize).max(window_len) - 1;
    (first..trace.readings_dps().len())
        .map(|k| {
            let t = Trace::time(k);
            let window = trace.window_ending_at(t, window_len);
            (t, estimator.estimate_window(window).expect("finite window"))
        })
        .collect()
}

fn relative(value: f64, reference: f64) -> f64 {
    (value - reference).abs() / reference
}

#[test]
fn still_base_is_quiet_and_forecasts_nothing() {
    let trace = Trace::generate(&Scenario::steady(8.0, 4.8, 11));
    let mut forecast = HorizonForecast::new(6);
    for (t, estimate) in timeline(&trace, 0.0) {
        if t > QUIET_S {
            break;
        }
        assert_eq!(estimate.status, VibrationStatus::Quiet, "t {t}");
        estimate.forecast_into(&mut forecast);
        assert!(forecast.rate_dps().iter().all(|&r| r == 0.0));
        assert!(forecast.angle_deg().iter().all(|&a| a == 0.0));
        // The reading forecast is the gyro bias the fit saw (sd 0.1 deg/s).
        assert!(forecast.measured_rate_dps().iter().all(|&r| r.abs() < 1.0));
    }
}

#[test]
fn too_few_pushed_samples_is_a_typed_error() {
    let mut estimator = estimator();
    let required = estimator.settings().min_window_len;
    for n in 0..required {
        assert_eq!(
            estimator.estimate(),
            Err(VibrationError::WindowTooShort {
                samples: n,
                required
            })
        );
        estimator.push(0.1);
    }
    assert_eq!(
        estimator.estimate().expect("enough samples").status,
        VibrationStatus::Quiet
    );
}

/// Ramp-in at every condition: Settling during the ramp, Locked and accurate from 4.5 s on, and
/// any earlier lock already close to the steady vibration.
#[test]
fn ramp_in_settles_then_locks() {
    for (c, &(amplitude, frequency)) in CONDITIONS.iter().enumerate() {
        for run in 0..3 {
            for trace in both_sources(amplitude, frequency, seed(c, run), true) {
                let seen = amplitude * (1.0 + trace.scale_factor_error());
                let ramp_end = QUIET_S + RAMP_S;
                let mut first_lock = None;
                for (t, e) in timeline(trace.as_ref(), QUIET_S) {
                    let source = trace.source();
                    let label = format!("{source} A {amplitude} f {frequency} run {run} t {t:.2}");
                    if t > QUIET_S + 0.3 && t <= ramp_end + 0.5 {
                        assert_eq!(e.status, VibrationStatus::Settling, "{label}");
                    }
                    if (ramp_end - 0.5..=ramp_end).contains(&t) {
                        assert!(e.quality.envelope_change > 0.5, "{label}: {:?}", e.quality);
                    }
                    if t >= ramp_end + 1.5 - 1e-9 {
                        assert!(
                            e.quality.envelope_change.abs() < 0.01,
                            "{label}: {:?}",
                            e.quality
                        );
                        assert_eq!(e.status, VibrationStatus::Locked, "{label}");
                        assert!(relative(e.frequency_hz, frequency) <= 0.005, "{label}");
                        assert!(relative(e.amplitude_deg, seen) <= 0.02, "{label}");
                    }
                    if e.status == VibrationStatus::Locked {
                        first_lock.get_or_insert(t);
                        assert!(relative(e.frequency_hz, frequency) <= 0.005, "{label}");
                        assert!(relative(e.amplitude_deg, seen) <= 0.03, "{label}");
                    }
                }
                let first_lock = first_lock.expect("locks");
                let source = trace.source();
                println!(
                    "{source} A {amplitude} f {frequency} run {run}: first Locked at {first_lock:.2} s"
                );
                assert!(first_lock <= ramp_end + 1.5 + 1e-9);
            }
        }
    }
}

/// Step changes at 7 s. Large ones go Settling while the window mixes both motions; a small
/// amplitude step may stay Locked, its estimate sliding from the old to the new amplitude.
#[test]
fn changes_are_tracked_within_one_window() {
    const CHANGE_S: f64 = 7.0;
    let cases = [
        ((8.0, 4.8), (5.0, 3.2), true),
        ((6.0, 4.8), (10.0, 6.4), true),
        ((8.0, 4.8), (6.0, 4.8), true),
        ((5.0, 3.2), (5.0, 4.8), true),
        ((8.0, 4.8), (7.5, 4.8), false),
    ];
    for (case, &(old, new, large)) in cases.iter().enumerate() {
        for run in 0..2 {
            let scenario = Scenario::step_change(old, new, CHANGE_S, seed(case, run + 50));
            let trace = Trace::generate(&scenario);
            let gain = 1.0 + trace.scale_factor_error;
            let (low, high) = (old.0.min(new.0) * gain, old.0.max(new.0) * gain);
            let mut settled = false;
            for (t, e) in timeline(&trace, CHANGE_S - 1.0) {
                let label = format!("{old:?} -> {new:?} run {run} t {t:.2}");
                if large && (CHANGE_S + 0.2..=CHANGE_S + 1.3).contains(&t) {
                    assert_eq!(e.status, VibrationStatus::Settling, "{label}");
                }
                settled |= e.status == VibrationStatus::Settling;
                if e.status == VibrationStatus::Locked {
                    let near_old = relative(e.frequency_hz, old.1) <= 0.005;
                    let near_new = relative(e.frequency_hz, new.1) <= 0.005;
                    assert!(near_old || near_new, "{label}: f {}", e.frequency_hz);
                    let a = e.amplitude_deg;
                    assert!(a >= low * 0.98 && a <= high * 1.02, "{label}: A {a}");
                }
                if t >= CHANGE_S + TRACKING_TIME_S - 1e-9 {
                    assert_eq!(e.status, VibrationStatus::Locked, "{label}");
                    assert!(relative(e.frequency_hz, new.1) <= 0.005, "{label}");
                    assert!(relative(e.amplitude_deg, new.0 * gain) <= 0.02, "{label}");
                }
            }
            assert_eq!(settled, large, "{old:?} -> {new:?}: went Settling");
            // Mid-change, the newer half of the window holds the new amplitude.
            let (_, mid) = timeline(&trace, CHANGE_S + 0.75)[0];
            let expected_sign = (new.0 * new.1 - old.0 * old.1).signum();
            assert!(
                mid.quality.envelope_change * expected_sign > 0.02,
                "{:?}",
                mid.quality
            );
        }
    }
}

/// A vibration outside the searched band is never reported as Locked.
#[test]
fn out_of_band_vibration_is_not_locked() {
    let settings = VibrationSettings::default();
    for frequency in [0.8, 22.0] {
        let trace = Trace::generate(&Scenario::steady(1.0, frequency, 21));
        for (t, e) in timeline(&trace, 5.0) {
            assert_ne!(
                e.status,
                VibrationStatus::Locked,
                "f {frequency} t {t:.2}: {e:?}"
            );
            assert!(e.frequency_hz >= settings.min_frequency_hz);
            assert!(e.frequency_hz <= settings.max_frequency_hz);
        }
    }
}

/// A small vibration (0.05 deg at 4.8 Hz: 1.5 deg/s, 30 x the gyro noise) still locks: the
/// noise allowance keeps the residual test from rejecting it.
#[test]
fn small_vibrations_lock() {
    let trace = Trace::generate(&Scenario::steady(0.05, 4.8, 31));
    let seen = 0.05 * (1.0 + trace.scale_factor_error);
    for (t, e) in timeline(&trace, 4.5) {
        assert_eq!(e.status, VibrationStatus::Locked, "t {t:.2}: {e:?}");
        assert!(relative(e.frequency_hz, 4.8) < 0.005, "t {t:.2}: {e:?}");
        assert!(relative(e.amplitude_deg, seen) < 0.03, "t {t:.2}: {e:?}");
    }
}

/// Readings clipped at the gyro's +-500 deg/s range are left out of the fit, so the estimate
/// stays accurate; with more than half the window clipped it is not `Locked`.
#[test]
fn clipped_readings_are_left_out_of_the_fit() {
    for (amplitude, frequency) in [(14.0, 6.4), (20.0, 6.4), (30.0, 4.8)] {
        let trace = Trace::generate(&Scenario::steady(amplitude, frequency, 41));
        let seen = amplitude * (1.0 + trace.scale_factor_error);
        for (t, e) in timeline(&trace, 4.5) {
            let label = format!("A {amplitude} f {frequency} t {t:.2}: {e:?}");
            assert!(e.quality.clipped_samples > 0, "{label}");
            assert!(relative(e.frequency_hz, frequency) <= 0.005, "{label}");
            assert!(relative(e.amplitude_deg, seen) <= 0.02, "{label}");
            let mostly_clipped = 2 * e.quality.clipped_samples > e.quality.window_samples;
            assert_eq!(
                e.status == VibrationStatus::Locked,
                !mostly_clipped,
                "{label}"
            );
        }
    }
}
