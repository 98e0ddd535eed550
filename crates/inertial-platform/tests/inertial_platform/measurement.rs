//! The one measurement per step: what `run_closed_loop` hands every controller, and the row
//! convention of its forecast (row `j` is `j` steps after the readings; `sampo_core::Forecast`).

use super::common::{SEED, simulator};
use inertial_platform::control::{
    ControlOutput, Controller, Measurement, MeasurementNeeds, MeasurementPipeline,
    MeasurementSettings, Pid, ReadingFault, ReadingFaultKind, ReadingValidation, RunSettings,
    run_closed_loop,
};
use inertial_platform::estimate::GyroEstimate;
use inertial_platform::plant::{Gyro, GyroReadings, NoiseSettings, PWM_NEUTRAL, SampleFreshness};
use inertial_platform::vibration::BaseSignal;
use sampo_core::Forecast;

/// Holds 50 and keeps a copy of every measurement it receives.
struct Recorder {
    needs: MeasurementNeeds,
    seen: Vec<Measurement>,
}

impl Controller for Recorder {
    fn name(&self) -> &str {
        "recorder"
    }
    fn reset(&mut self) {
        self.seen.clear();
    }
    fn control(&mut self, measurement: &Measurement) -> ControlOutput {
        self.seen.push(measurement.clone());
        ControlOutput::ok(PWM_NEUTRAL)
    }
    fn needs(&self) -> MeasurementNeeds {
        self.needs
    }
    fn fault_count(&self) -> usize {
        0
    }
}

fn record(needs: MeasurementNeeds) -> (Vec<Measurement>, inertial_platform::control::RunOutput) {
    record_with(needs, RunSettings::default())
}

fn record_with(
    needs: MeasurementNeeds,
    settings: RunSettings,
) -> (Vec<Measurement>, inertial_platform::control::RunOutput) {
    let mut plant = simulator(8.0, 4.8, NoiseSettings::ON, SEED);
    let mut recorder = Recorder {
        needs,
        seen: Vec::new(),
    };
    let run = run_closed_loop(&mut plant, &mut recorder, &settings).unwrap();
    (recorder.seen, run)
}

#[test]
fn the_loop_measures_once_per_step_what_the_controller_needs() {
    // Without the base check of every controller (`check_base_always`, below).
    let mut settings = RunSettings::default();
    settings.measurement.validation.check_base_always = false;
    let (seen, run) = record_with(MeasurementNeeds::default(), settings);
    assert_eq!(seen.len(), run.trajectory.len() - 1);
    for (m, previous) in seen.iter().zip(&run.trajectory) {
        // Step k's measurement is made of the readings that closed step k - 1.
        assert_eq!(m.k, previous.k + 1);
        assert_eq!(
            (m.readings.y_p, m.readings.y_b),
            (previous.y_p, previous.y_b)
        );
        let angle = match m.platform {
            GyroEstimate::Calibrating => None,
            GyroEstimate::Tracking { angle_deg, .. } => Some(angle_deg),
        };
        assert_eq!(angle, previous.gyro_angle_deg, "k {}", m.k);
        // Not asked for: no vibration analysis, no forecast rows.
        assert!(m.vibration.is_none());
        assert_eq!(m.forecast().rows(), 0);
    }
    // The default calibration: the readings of steps 0..93, tracking from step 95 on.
    assert!(matches!(seen[93].platform, GyroEstimate::Calibrating));
    assert!(matches!(seen[94].platform, GyroEstimate::Tracking { .. }));
    assert!(matches!(seen[94].base, GyroEstimate::Tracking { .. }));
    // By default the base is analysed for its check whatever the controller needs (the
    // estimate locks under the vibration), with no forecast rows asked for; the angles are
    // the same.
    let (checked, checked_run) = record(MeasurementNeeds::default());
    assert!(checked.iter().any(|m| m.locked_vibration().is_some()));
    assert!(checked.iter().all(|m| m.forecast().rows() == 0));
    assert_eq!(checked_run.trajectory, run.trajectory);
}

#[test]
fn forecast_row_j_is_j_steps_after_the_readings() {
    const ROWS: usize = 7;
    let needs = MeasurementNeeds {
        vibration: true,
        forecast_rows: ROWS,
    };
    let (seen, run) = record(needs);
    let dt = 0.02;
    let mut forecast = Forecast::zeros(ROWS, 1);
    let mut checked = 0;
    let (mut worst, mut worst_shifted) = (0.0_f64, 0.0_f64);
    for m in &seen {
        let Some(estimate) = m.locked_vibration() else {
            continue;
        };
        assert_eq!(m.forecast().rows(), ROWS);
        estimate
            .fill_exogenous(&mut forecast, &[BaseSignal::AngleDeg])
            .unwrap();
        for j in 0..ROWS {
            // Both forecasts follow the one convention ...
            let expected = estimate.angle_at(j as f64 * dt);
            assert_eq!(m.forecast().angle_deg()[j], expected);
            assert_eq!(forecast.row(j), [expected].as_slice());
            // ... which is the plant's: row j is the base angle j steps after the readings,
            // i.e. at the end of step k - 1 + j.
            if let Some(truth) = run.trajectory.get(m.k - 1 + j) {
                worst = worst.max((expected - truth.theta_base_deg.unwrap()).abs());
            }
            // The convention off by one (row j at the end of step k + j) is far worse.
            if let Some(truth) = run.trajectory.get(m.k + j) {
                worst_shifted = worst_shifted.max((expected - truth.theta_base_deg.unwrap()).abs());
            }
        }
        checked += 1;
    }
    assert!(checked > 400, "locked on {checked} steps only");
    // 8 deg amplitude: within 0.3 deg (gyro scale factor and noise, the first locked
    // windows), while one step at 4.8 Hz moves the base angle by up to 4.8 deg.
    assert!(worst < 0.3, "worst base-angle forecast error {worst} deg");
    assert!(worst_shifted > 10.0 * worst, "{worst_shifted} vs {worst}");
}

/// Runs `inner` and keeps every measurement's reading fault.
struct Watch<C> {
    inner: C,
    faults: Vec<Option<ReadingFault>>,
}

impl<C: Controller> Controller for Watch<C> {
    fn name(&self) -> &str {
        "watch"
    }
    fn reset(&mut self) {
        self.inner.reset();
        self.faults.clear();
    }
    fn control(&mut self, measurement: &Measurement) -> ControlOutput {
        self.faults.push(measurement.reading_fault);
        self.inner.control(measurement)
    }
    fn needs(&self) -> MeasurementNeeds {
        self.inner.needs()
    }
    fn fault_count(&self) -> usize {
        self.inner.fault_count()
    }
}

#[test]
fn clean_readings_are_never_flagged() {
    // The harshest condition the project runs, noisy and noise-free, open loop and under the
    // PID: the physical bounds and the stuck check leave every clean reading alone.
    for (amplitude, frequency) in [(8.0, 4.8), (10.0, 6.4), (5.0, 3.2)] {
        for noise in [NoiseSettings::ON, NoiseSettings::OFF] {
            for seed in [SEED, SEED + 1] {
                let mut plant = simulator(amplitude, frequency, noise, seed);
                let mut watch = Watch {
                    inner: Pid::default(),
                    faults: Vec::new(),
                };
                run_closed_loop(&mut plant, &mut watch, &RunSettings::default()).unwrap();
                let flagged = watch.faults.iter().filter(|f| f.is_some()).count();
                assert_eq!(
                    flagged, 0,
                    "({amplitude}, {frequency}) {noise:?} seed {seed}"
                );
            }
        }
    }
}

/// A pipeline with the default settings fed the readings of a noisy PID run, with `corrupt`
/// changing the readings of step `k` (and saying whether the sample is fresh).
fn corrupted(
    corrupt: impl Fn(usize, GyroReadings, GyroReadings) -> (GyroReadings, bool),
) -> Vec<Measurement> {
    let mut plant = simulator(8.0, 4.8, NoiseSettings::ON, SEED);
    let clean = run_closed_loop(&mut plant, &mut Pid::default(), &RunSettings::default())
        .unwrap()
        .trajectory;
    let mut pipeline = MeasurementPipeline::new(
        MeasurementSettings::default(),
        MeasurementNeeds {
            vibration: true,
            forecast_rows: 0,
        },
    )
    .unwrap();
    let mut previous = GyroReadings::default();
    let mut out = Vec::new();
    for r in &clean {
        let reading = GyroReadings {
            y_p: r.y_p,
            y_b: r.y_b,
        };
        let (given, fresh) = corrupt(r.k, reading, previous);
        let freshness = SampleFreshness {
            platform: fresh,
            base: fresh,
        };
        out.push(pipeline.update_sample(given, freshness, r.k + 1).clone());
        previous = given;
    }
    out
}

fn angle(m: &Measurement) -> f64 {
    match m.platform {
        GyroEstimate::Tracking { angle_deg, .. } => angle_deg,
        GyroEstimate::Calibrating => f64::NAN,
    }
}

#[test]
fn bad_readings_are_reported_at_once_and_kept_out_of_the_angles() {
    const AT: usize = 400;
    let kind_at = |ms: &[Measurement], k: usize| ms[k].reading_fault.map(|f| (f.gyro, f.kind));
    let clean = corrupted(|_, r, _| (r, true));
    assert!(clean.iter().all(Measurement::reading_ok));

    // Non-finite: both gyros, the very reading.
    let nan = corrupted(|k, mut r, _| {
        if k == AT {
            r.y_p = f64::NAN;
        }
        (r, true)
    });
    assert_eq!(
        kind_at(&nan, AT),
        Some((Gyro::Platform, ReadingFaultKind::NonFinite))
    );
    assert_eq!(
        nan[AT].gyro_fault(Gyro::Base),
        Some(ReadingFaultKind::NonFinite)
    );
    assert_eq!(angle(&nan[AT]), angle(&nan[AT - 1]));

    // A non-finite relative channel spoils the base reading only: the platform gyro is read
    // directly, so its angle goes on exactly as without the fault.
    let nan_base = corrupted(|k, mut r, _| {
        if k == AT {
            r.y_b = f64::NAN;
        }
        (r, true)
    });
    assert_eq!(
        kind_at(&nan_base, AT),
        Some((Gyro::Base, ReadingFaultKind::NonFinite))
    );
    assert_eq!(nan_base[AT].gyro_fault(Gyro::Platform), None);
    assert!(!nan_base[AT].reading_ok());
    assert_eq!(angle(&nan_base[AT]), angle(&clean[AT]));
    assert_ne!(angle(&nan_base[AT]), angle(&nan_base[AT - 1]));

    // Through a 0.5 s base-gyro gap the base angle goes on with the locked vibration
    // estimate's prediction: it ends near the clean run's, where a held angle would have lost
    // the base's motion over the gap.
    let base_angle = |m: &Measurement| match m.base {
        GyroEstimate::Tracking { angle_deg, .. } => angle_deg,
        GyroEstimate::Calibrating => f64::NAN,
    };
    let gap = corrupted(|k, mut r, _| {
        if (AT..AT + 25).contains(&k) {
            r.y_b = f64::NAN;
        }
        (r, true)
    });
    assert!(clean[AT - 1].locked_vibration().is_some());
    let end = AT + 24;
    assert!(gap[AT..=end].iter().all(|m| !m.reading_ok()));
    let lost_if_held = (base_angle(&clean[end]) - base_angle(&clean[AT - 1])).abs();
    let bridged_error = (base_angle(&gap[end]) - base_angle(&clean[end])).abs();
    assert!(lost_if_held > 2.0, "{lost_if_held}");
    assert!(
        bridged_error < 0.1 * lost_if_held,
        "{bridged_error} vs {lost_if_held}"
    );

    // Missing: the reading repeats and the plant says so.
    let missing = corrupted(|k, r, previous| {
        if k == AT {
            (previous, false)
        } else {
            (r, true)
        }
    });
    assert_eq!(
        kind_at(&missing, AT),
        Some((Gyro::Platform, ReadingFaultKind::Missing))
    );
    assert_eq!(angle(&missing[AT]), angle(&missing[AT - 1]));
    assert!(missing[AT + 1].reading_ok());

    // A spike on the platform gyro only (the relative channel keeps the base reading), above
    // the default bound of 25000 deg/s^2 x 0.02 s = 500 deg/s: at rest beyond the gyro's
    // range (500 deg/s) too, so out of range (handled as a jump after that).
    let spike = corrupted(|k, mut r, _| {
        if k == AT {
            r.y_p += 700.0;
            r.y_b -= 700.0;
        }
        (r, true)
    });
    assert_eq!(
        kind_at(&spike, AT),
        Some((Gyro::Platform, ReadingFaultKind::OutOfRange))
    );
    assert_eq!(spike[AT].gyro_fault(Gyro::Base), None);
    assert_eq!(angle(&spike[AT]), angle(&spike[AT - 1]));
    assert!(spike[AT + 1].reading_ok(), "the spike's end is no jump");
    // Held for one step, then integrated on as before: the angle differs only by the one
    // skipped reading's increment.
    let skipped = clean[AT].readings.y_p * 0.02;
    let drift = (angle(&spike[AT + 5]) - angle(&clean[AT + 5])).abs();
    assert!(drift < skipped.abs() + 1e-9, "{drift} vs {skipped}");

    // Stuck on the base gyro: the locked vibration estimate says the reading should have
    // moved, so the first frozen reading (it equals the last good one) is reported, or the
    // next one at a turning point of the rate; the platform stays good.
    let frozen = clean[AT - 1].readings.base_rate();
    let stuck = corrupted(|k, mut r, _| {
        if (AT..AT + 30).contains(&k) {
            r.y_b = frozen - r.y_p;
        }
        (r, true)
    });
    let first = (AT..AT + 30)
        .find(|&k| !stuck[k].reading_ok())
        .expect("stuck is reported");
    assert!(first <= AT + 1, "{first}");
    assert_eq!(
        kind_at(&stuck, first),
        Some((Gyro::Base, ReadingFaultKind::Stuck))
    );
    assert_eq!(stuck[first].gyro_fault(Gyro::Platform), None);
    assert!((first..AT + 30).all(|k| !stuck[k].reading_ok()));
    // A bad base reading the bridge covers enters the vibration window as the bridge's
    // prediction, up to `max_imputed_share` of the window (7 of 75): the estimate stays
    // locked (fitted to the measured samples); the next one is a gap: no estimate while it
    // is in it.
    let vibration = MeasurementSettings::default().vibration;
    let bound = (vibration.max_imputed_share * vibration.window_len as f64).floor() as usize;
    let imputed = |k: usize| {
        stuck[k]
            .locked_vibration()
            .map(|e| e.quality.imputed_samples)
    };
    assert_eq!(imputed(first), Some(1));
    assert_eq!(imputed(first + bound - 1), Some(bound));
    assert!(stuck[first + bound].vibration.is_none());
    assert!(clean[first + bound].vibration.is_some());
    let base_angle = |m: &Measurement| match m.base {
        GyroEstimate::Tracking { angle_deg, .. } => angle_deg,
        GyroEstimate::Calibrating => f64::NAN,
    };
    // Frozen readings integrated before the report are taken back and, like the gap after
    // it, bridged with the estimate from before the freeze: the base angle follows the
    // clean run's, where the frozen rate (or a held angle) would have lost the motion.
    let end = AT + 29;
    let lost_if_held = (base_angle(&clean[end]) - base_angle(&clean[AT - 1])).abs();
    let bridged_error = (base_angle(&stuck[end]) - base_angle(&clean[end])).abs();
    assert!(lost_if_held > 2.0, "{lost_if_held}");
    assert!(
        bridged_error < 0.1 * lost_if_held,
        "{bridged_error} vs {lost_if_held}"
    );

    // Stuck on the platform gyro (the base reading kept): its angle is taken back too.
    let frozen_p = clean[AT - 1].readings.y_p;
    let stuck_p = corrupted(|k, mut r, _| {
        if (AT..AT + 30).contains(&k) {
            r.y_b += r.y_p - frozen_p;
            r.y_p = frozen_p;
        }
        (r, true)
    });
    let first_p = (AT..AT + 30)
        .find(|&k| !stuck_p[k].reading_ok())
        .expect("stuck is reported");
    // The platform was moving (each of its last changes far above its calibration noise):
    // the second frozen reading is reported.
    assert_eq!(first_p, AT + 1);
    assert_eq!(
        kind_at(&stuck_p, first_p),
        Some((Gyro::Platform, ReadingFaultKind::Stuck))
    );
    // Before the report the frozen rate was integrated (the angle moved) ...
    assert!((angle(&stuck_p[first_p - 1]) - angle(&stuck_p[AT - 1])).abs() > 1e-6);
    // ... and at the report it is taken back, then held.
    assert!((angle(&stuck_p[first_p]) - angle(&stuck_p[AT - 1])).abs() < 1e-9);
    assert_eq!(angle(&stuck_p[first_p + 5]), angle(&stuck_p[first_p]));
}

#[test]
fn invalid_validation_settings_name_their_field() {
    let bad = |change: fn(&mut ReadingValidation), field: &str| {
        let mut settings = MeasurementSettings::default();
        change(&mut settings.validation);
        let err = MeasurementPipeline::new(settings, MeasurementNeeds::default()).unwrap_err();
        assert!(err.to_string().contains(field), "{err}");
    };
    bad(|v| v.stuck_steps = 1, "validation.stuck_steps");
    bad(
        |v| v.max_platform_acceleration_dps2 = 0.0,
        "validation.max_platform_acceleration_dps2",
    );
    bad(
        |v| v.max_base_acceleration_dps2 = f64::NAN,
        "validation.max_base_acceleration_dps2",
    );
    bad(
        |v| v.moving_stuck_steps = 1,
        "validation.moving_stuck_steps",
    );
    bad(
        |v| v.moving_stuck_steps = 11,
        "validation.moving_stuck_steps",
    );
    bad(
        |v| v.moving_change_factor = f64::INFINITY,
        "validation.moving_change_factor",
    );
    bad(
        |v| v.forecast_stuck_sigmas = 0.0,
        "validation.forecast_stuck_sigmas",
    );
    bad(|v| v.replay_window = 1, "validation.replay_window");
    bad(|v| v.replay_window = 501, "validation.replay_window");
    bad(
        |v| v.replay_coincidence = 0.0,
        "validation.replay_coincidence",
    );
    bad(
        |v| v.replay_coincidence = 1.0,
        "validation.replay_coincidence",
    );
    bad(
        |v| v.replay_coincidence = f64::NAN,
        "validation.replay_coincidence",
    );
    bad(
        |v| v.replay_predicted_coincidence = 0.0,
        "validation.replay_predicted_coincidence",
    );
    bad(
        |v| v.replay_predicted_coincidence = 1.0,
        "validation.replay_predicted_coincidence",
    );
    bad(
        |v| v.replay_predicted_coincidence = f64::NAN,
        "validation.replay_predicted_coincidence",
    );
    bad(|v| v.residual_sigmas = 0.0, "validation.residual_sigmas");
    bad(
        |v| v.residual_sigmas = f64::NAN,
        "validation.residual_sigmas",
    );
    bad(
        |v| v.cusum_drift_sigmas = f64::INFINITY,
        "validation.cusum_drift_sigmas",
    );
    bad(
        |v| v.cusum_threshold_sigmas = -1.0,
        "validation.cusum_threshold_sigmas",
    );
}

#[test]
fn a_bad_platform_reading_is_bridged_with_the_controllers_prediction() {
    let mut plant = simulator(8.0, 4.8, NoiseSettings::ON, SEED);
    let clean = run_closed_loop(&mut plant, &mut Pid::default(), &RunSettings::default())
        .unwrap()
        .trajectory;
    let mut pipeline =
        MeasurementPipeline::new(MeasurementSettings::default(), MeasurementNeeds::default())
            .unwrap();
    const AT: usize = 400;
    let mut angles = Vec::new();
    for r in &clean {
        let bad = r.k >= AT;
        let readings = GyroReadings {
            y_p: if bad { f64::NAN } else { r.y_p },
            y_b: r.y_b,
        };
        // A prediction of 10 deg/s every step: ignored while the readings are good.
        let m = pipeline.update_predicted(readings, SampleFreshness::BOTH, r.k + 1, Some(10.0));
        let bridged = bad && r.k < AT + 100;
        assert_eq!(m.bridged(Gyro::Platform), bridged, "step {}", r.k);
        // The base reading (`y_p + y_b`) is bad too: bridged with the locked vibration
        // estimate (analysed for the base check with any controller), also for 2 s.
        assert_eq!(m.bridged(Gyro::Base), bridged, "step {}", r.k);
        angles.push(angle(m));
        if bridged {
            assert_eq!(
                m.platform,
                GyroEstimate::Tracking {
                    rate_dps: 10.0,
                    angle_deg: angles[r.k],
                }
            );
        }
    }
    // Integrated in place of the reading, 0.2 deg a step, for at most 2 s; then held.
    assert!((angles[AT] - angles[AT - 1] - 0.2).abs() < 1e-9);
    assert!((angles[AT + 99] - angles[AT - 1] - 20.0).abs() < 1e-9);
    assert_eq!(angles[AT + 100], angles[AT + 99]);
    assert_eq!(angles[AT + 150], angles[AT + 99]);
}

/// Changes the readings of step `k` given the clean ones and the last given (see [`corrupted`]).
type Corruption = dyn Fn(usize, GyroReadings, GyroReadings) -> (GyroReadings, bool);

#[test]
fn a_gap_in_the_calibration_uses_up_its_slots_and_the_bias_is_the_good_readings_mean() {
    // The bias calibration is the quiet start's readings (steps 0..93): a gap in it must not
    // push the calibration into the vibration after the quiet start (then the bias takes in
    // the platform's motion and the angle drifts for the rest of the run).
    const GAP: std::ops::Range<usize> = 40..70;
    let calibration =
        inertial_platform::estimate::GyroIntegratorSettings::default().calibration_samples;
    let first_tracking = |ms: &[Measurement], gyro: Gyro| {
        ms.iter().position(|m| {
            matches!(
                if gyro == Gyro::Platform {
                    m.platform
                } else {
                    m.base
                },
                GyroEstimate::Tracking { .. }
            )
        })
    };
    let clean = corrupted(|_, r, _| (r, true));
    assert_eq!(first_tracking(&clean, Gyro::Platform), Some(calibration));
    let nan_platform = |k: usize, mut r: GyroReadings, _| {
        if GAP.contains(&k) {
            r.y_p = f64::NAN;
        }
        (r, true)
    };
    let nan_base = |k: usize, mut r: GyroReadings, _| {
        if GAP.contains(&k) {
            r.y_b = f64::NAN;
        }
        (r, true)
    };
    let dropout = |k: usize, r: GyroReadings, previous| {
        if GAP.contains(&k) {
            (previous, false)
        } else {
            (r, true)
        }
    };
    let cases: [(&str, &Corruption); 3] = [
        ("platform NaN", &nan_platform),
        ("base NaN", &nan_base),
        ("dropout", &dropout),
    ];
    for (name, corrupt) in cases {
        let ms = corrupted(corrupt);
        for gyro in Gyro::BOTH {
            assert_eq!(
                first_tracking(&ms, gyro),
                Some(calibration),
                "{name}, {gyro:?}"
            );
            // The bias: the mean of the calibration's good readings, the gap's left out.
            let reading = |m: &Measurement| match gyro {
                Gyro::Platform => m.readings.y_p,
                Gyro::Base => m.readings.base_rate(),
            };
            let good: Vec<f64> = ms[..calibration]
                .iter()
                .filter(|m| m.gyro_fault(gyro).is_none())
                .map(reading)
                .collect();
            // A NaN platform reading spoils the base reading (`y_p + y_b`) too.
            let spoiled = name != "base NaN" || gyro == Gyro::Base;
            let expected = calibration - if spoiled { GAP.len() } else { 0 };
            assert_eq!(good.len(), expected, "{name}, {gyro:?}");
            let bias = good.iter().sum::<f64>() / good.len() as f64;
            let m = &ms[calibration];
            let rate = match if gyro == Gyro::Platform {
                m.platform
            } else {
                m.base
            } {
                GyroEstimate::Tracking { rate_dps, .. } => rate_dps,
                GyroEstimate::Calibrating => f64::NAN,
            };
            assert!(
                (reading(m) - bias - rate).abs() < 1e-9,
                "{name}, {gyro:?}: bias {} against the good readings' mean {bias}",
                reading(m) - rate
            );
        }
    }
}
