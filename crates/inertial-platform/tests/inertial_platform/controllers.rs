//! Controllers: the PID law, fault handling, the guard, the closed-loop helper, and the
//! safety property (finite output in [40, 60] whatever the readings and gains).

use super::common::{Feed, SEED, any_reading, simulator};
use inertial_platform::Result;
use inertial_platform::control::{
    ControlOutput, Controller, Fault, Hold, Measurement, Pid, PidGains, ReadingFaultKind,
    RunSettings, SafetyGuard, run_closed_loop,
};
use inertial_platform::plant::{Gyro, GyroReadings, NoiseSettings, Plant, PlantTruth};
use proptest::prelude::*;

fn reading(y_p: f64) -> GyroReadings {
    GyroReadings { y_p, y_b: -y_p }
}

#[test]
fn pid_calibrates_for_94_steps_then_regulates_the_integrated_angle() {
    let mut pid = Pid::default();
    let mut feed = Feed::for_controller(&pid);
    assert_eq!(pid.first_command(), ControlOutput::ok(50.0));
    for k in 1..=94 {
        // Readings alternate around a bias of 0.3 deg/s.
        let y = 0.3 + if k % 2 == 0 { 0.01 } else { -0.01 };
        assert_eq!(
            pid.control(feed.next(reading(y))),
            ControlOutput::ok(50.0),
            "k = {k}"
        );
    }
    // k = 95: yc = 1.3 - 0.3 = 1, th = 0.02, e = -0.02, I = 0:
    // u = 50 + 0.5 * -0.02 + 0 - 0.18 * 1 = 49.81.
    let out = pid.control(feed.next(reading(1.3)));
    assert!((out.pwm - 49.81).abs() < 1e-12, "{out:?}");
    assert!((feed.angle_deg() - 0.02).abs() < 1e-12);
    assert!((pid.integral() + 0.02 * 0.02).abs() < 1e-15);
    // A reading equal to the bias keeps th and adds e dt to the integrator.
    let out = pid.control(feed.next(reading(0.3)));
    let expected = 50.0 + 0.5 * -0.02 + 1.0 * (-0.0004);
    assert!((out.pwm - expected).abs() < 1e-12, "{out:?}");
}

#[test]
fn pid_anti_windup_stops_integrating_into_saturation() {
    let calibrated = |kp, ki, kd| {
        let mut pid = Pid::with_gains(PidGains { kp, ki, kd }).unwrap();
        let mut feed = Feed::for_controller(&pid);
        for _ in 1..=94 {
            pid.control(feed.next(reading(0.0)));
        }
        (pid, feed)
    };
    let (mut pid, mut feed) = calibrated(100.0, 1.0, 0.0);
    // th = -0.2, e = 0.2, u_raw = 70: saturated in the direction of e, no integration.
    assert_eq!(
        pid.control(feed.next(reading(-10.0))),
        ControlOutput::ok(60.0)
    );
    assert_eq!(pid.integral(), 0.0);
    // th = -0.002, e = 0.002, u_raw = 50.2: unsaturated, I = e dt.
    let out = pid.control(feed.next(reading(9.9)));
    assert!((out.pwm - 50.2).abs() < 1e-9, "{out:?}");
    assert!((pid.integral() - 0.002 * 0.02).abs() < 1e-12);

    let (mut pid, mut feed) = calibrated(1.0, 1.0, 100.0);
    // th = 0.02, e = -0.02, u_raw = 50 - 0.02 - 100: low and towards e: no integration.
    assert_eq!(
        pid.control(feed.next(reading(1.0))),
        ControlOutput::ok(40.0)
    );
    assert_eq!(pid.integral(), 0.0);
    // th = 0.01, e = -0.01, u_raw = 50 - 0.01 + 50: high while e < 0: integrates.
    assert_eq!(
        pid.control(feed.next(reading(-0.5))),
        ControlOutput::ok(60.0)
    );
    assert!(
        (pid.integral() + 0.01 * 0.02).abs() < 1e-12,
        "{}",
        pid.integral()
    );
}

#[test]
fn pid_holds_its_last_output_on_a_non_finite_reading() {
    let readings: Vec<f64> = (0..200)
        .map(|k| 0.1 + 0.5 * (k as f64 * 0.3).sin())
        .collect();
    let mut clean = Pid::default();
    let mut faulty = Pid::default();
    let (mut clean_feed, mut faulty_feed) =
        (Feed::for_controller(&clean), Feed::for_controller(&faulty));
    let mut last = clean.first_command().pwm;
    faulty.first_command();
    for (i, &y) in readings.iter().enumerate() {
        let k = i + 1;
        // After the calibration: during it a bad reading uses up a slot (the calibration is
        // the quiet start's readings), so the extra readings would end it sooner
        // (`measurement.rs`, `a_gap_in_the_calibration_...`).
        if k == 100 || k == 120 {
            for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
                let held = faulty.control(faulty_feed.next(GyroReadings { y_p: bad, y_b: 0.0 }));
                assert_eq!(held, ControlOutput::faulted(last, Fault::NonFiniteReading));
                let held = faulty.control(faulty_feed.next(reading(bad)));
                assert_eq!(held, ControlOutput::faulted(last, Fault::NonFiniteReading));
            }
        }
        // The bad readings entered neither the angles nor the PID: same state, same outputs.
        let out = clean.control(clean_feed.next(reading(y)));
        assert_eq!(faulty.control(faulty_feed.next(reading(y))), out);
        last = out.pwm;
    }
    assert_ne!(last, 50.0, "the test must reach the regulating phase");
    // A non-finite y_b alone spoils the base reading only: the PID, which reads the platform
    // gyro only, acts on it as the clean one does (the platform reading enters the angle).
    let before = faulty_feed.angle_deg();
    let m = faulty_feed.next(GyroReadings {
        y_p: 5.0,
        y_b: f64::NAN,
    });
    assert_eq!(m.gyro_fault(Gyro::Platform), None);
    assert_eq!(m.gyro_fault(Gyro::Base), Some(ReadingFaultKind::NonFinite));
    let out = faulty.control(m);
    assert_eq!(
        out,
        clean.control(clean_feed.next(GyroReadings { y_p: 5.0, y_b: 0.0 }))
    );
    assert_eq!(out.fault, None);
    assert!(faulty_feed.angle_deg() > before);
    assert_eq!(faulty.fault_count(), 12);
    assert_eq!(clean.fault_count(), 0);
    faulty.reset();
    assert_eq!(faulty.fault_count(), 0);
}

#[test]
fn hold_reports_faults_and_keeps_its_value() {
    let mut hold = Hold::new(47.5).unwrap();
    let mut feed = Feed::for_controller(&hold);
    assert_eq!(hold.first_command().pwm, 47.5);
    assert_eq!(
        hold.control(feed.next(reading(1.0))),
        ControlOutput::ok(47.5)
    );
    assert_eq!(
        hold.control(feed.next(reading(f64::NAN))),
        ControlOutput::faulted(47.5, Fault::NonFiniteReading)
    );
    assert_eq!(hold.fault_count(), 1);
    assert_eq!(hold.name(), "hold");
}

/// A controller that returns a scripted sequence of arbitrary values.
struct Scripted {
    outputs: Vec<f64>,
    calls: usize,
}

impl Controller for Scripted {
    fn name(&self) -> &str {
        "scripted"
    }
    fn reset(&mut self) {
        self.calls = 0;
    }
    fn control(&mut self, _measurement: &Measurement) -> ControlOutput {
        let out = self.outputs[self.calls % self.outputs.len()];
        self.calls += 1;
        ControlOutput::ok(out)
    }
    fn fault_count(&self) -> usize {
        0
    }
}

#[test]
fn guard_screens_readings_and_outputs() {
    let inner = Scripted {
        outputs: vec![55.0, f64::NAN, 70.0, f64::NEG_INFINITY, 41.0],
        calls: 0,
    };
    let mut guard = SafetyGuard::new(inner);
    let mut feed = Feed::for_controller(&guard);
    assert_eq!(
        guard.control(feed.next(reading(0.0))),
        ControlOutput::ok(55.0)
    );
    assert_eq!(
        guard.control(feed.next(reading(0.0))),
        ControlOutput::faulted(55.0, Fault::NonFiniteOutput)
    );
    assert_eq!(
        guard.control(feed.next(reading(0.0))),
        ControlOutput::ok(60.0)
    );
    assert_eq!(guard.clamp_count(), 1);
    assert_eq!(
        guard.control(feed.next(reading(0.0))),
        ControlOutput::faulted(60.0, Fault::NonFiniteOutput)
    );
    // A bad reading is not passed on: the inner controller is not called.
    let calls = guard.inner().calls;
    assert_eq!(
        guard.control(feed.next(reading(f64::INFINITY))),
        ControlOutput::faulted(60.0, Fault::NonFiniteReading)
    );
    assert_eq!(guard.inner().calls, calls);
    assert_eq!(
        guard.control(feed.next(reading(0.0))),
        ControlOutput::ok(41.0)
    );
    assert_eq!(guard.fault_count(), 3);
    assert_eq!(guard.name(), "scripted");
    guard.reset();
    assert_eq!((guard.fault_count(), guard.clamp_count()), (0, 0));
}

/// A plant that hides its truth (as a real rig would).
struct Blind(inertial_platform::plant::Simulator);

impl Plant for Blind {
    fn step(&mut self, pwm: f64) -> Result<GyroReadings> {
        self.0.step(pwm)
    }
    fn steps_taken(&self) -> usize {
        self.0.steps_taken()
    }
    fn reset(&mut self, seed: u64) {
        self.0.reset(seed);
    }
    fn truth(&self) -> Option<PlantTruth<'_>> {
        None
    }
}

#[test]
fn closed_loop_metrics_are_consistent_with_the_trajectory() {
    let mut plant = simulator(8.0, 4.8, NoiseSettings::ON, SEED);
    let mut pid = Pid::with_gains(PidGains {
        kp: 1.0,
        ki: 0.5,
        kd: 0.3,
    })
    .unwrap();
    let run = run_closed_loop(&mut plant, &mut pid, &RunSettings::default()).unwrap();
    let m = run.metrics;
    let window: Vec<_> = run.trajectory.iter().filter(|r| r.k >= 250).collect();
    assert_eq!(m.window_steps, 450);
    assert_eq!(window.len(), 450);
    let min = window.iter().map(|r| r.u).fold(f64::INFINITY, f64::min);
    let max = window.iter().map(|r| r.u).fold(f64::NEG_INFINITY, f64::max);
    assert_eq!((m.pwm_min, m.pwm_max), (min, max));
    let saturated = window.iter().filter(|r| r.u == 40.0 || r.u == 60.0).count();
    assert_eq!(m.saturated_fraction, saturated as f64 / 450.0);
    assert!(
        m.saturated_fraction > 0.05,
        "these gains saturate: {}",
        m.saturated_fraction
    );
    let gyro_mean = window
        .iter()
        .map(|r| r.gyro_angle_deg.unwrap().abs())
        .sum::<f64>()
        / 450.0;
    assert!((m.mean_abs_angle_gyro_deg - gyro_mean).abs() < 1e-12);
    // The gyro-integrated angle tracks the true one (bias error times time).
    let true_mean = m.mean_abs_angle_deg.unwrap();
    assert!(
        (m.mean_abs_angle_gyro_deg - true_mean).abs() < 0.5 * true_mean,
        "{m:?}"
    );
    let max_end = window
        .iter()
        .map(|r| r.theta_deg.unwrap().abs())
        .fold(0.0, f64::max);
    assert!(m.max_abs_angle_deg.unwrap() >= max_end && max_end > true_mean);
    let (median, p99) = (m.step_time_us_median.unwrap(), m.step_time_us_p99.unwrap());
    assert!(median > 0.0 && p99 >= median);
    assert_eq!(m.faults, 0);
    assert!(run.trajectory.iter().enumerate().all(|(i, r)| r.k == i));
    assert!((run.trajectory[699].t_s - 14.0).abs() < 1e-12);
}

#[test]
fn closed_loop_runs_without_truth_and_without_recording() {
    let mut plant = Blind(simulator(6.0, 4.8, NoiseSettings::ON, SEED));
    let mut pid = Pid::default();
    let settings = RunSettings {
        record_trajectory: false,
        ..RunSettings::default()
    };
    let blind = run_closed_loop(&mut plant, &mut pid, &settings).unwrap();
    assert!(blind.trajectory.is_empty());
    assert_eq!(blind.metrics.mean_abs_angle_deg, None);
    assert_eq!(blind.metrics.max_abs_angle_deg, None);
    plant.reset(SEED);
    let mut seen = simulator(6.0, 4.8, NoiseSettings::ON, SEED);
    let full = run_closed_loop(&mut seen, &mut pid, &settings).unwrap();
    assert_eq!(
        full.metrics.mean_abs_angle_gyro_deg,
        blind.metrics.mean_abs_angle_gyro_deg
    );
    assert!(full.metrics.mean_abs_angle_deg.is_some());
}

fn any_gain() -> impl Strategy<Value = f64> {
    prop_oneof![4 => 0.0..10.0_f64, 1 => 0.0..1e300_f64, 1 => Just(f64::MAX), 1 => Just(0.0)]
}

fn assert_safe(out: ControlOutput) -> std::result::Result<(), TestCaseError> {
    prop_assert!(
        out.pwm.is_finite() && (40.0..=60.0).contains(&out.pwm),
        "unsafe {:?}",
        out
    );
    Ok(())
}

proptest! {
    #[test]
    fn shipped_controllers_always_return_a_safe_pwm(
        kp in any_gain(),
        ki in any_gain(),
        kd in any_gain(),
        hold in 40.0..=60.0_f64,
        readings in prop::collection::vec((any_reading(), any_reading()), 1..300),
        raw in prop::collection::vec(any::<f64>(), 1..20),
    ) {
        let pid = Pid::with_gains(PidGains { kp, ki, kd }).unwrap();
        let mut controllers: Vec<Box<dyn Controller>> = vec![
            Box::new(pid.clone()),
            Box::new(SafetyGuard::new(pid)),
            Box::new(Hold::new(hold).unwrap()),
            Box::new(SafetyGuard::new(Scripted { outputs: raw, calls: 0 })),
        ];
        for c in &mut controllers {
            assert_safe(c.first_command())?;
            let mut feed = Feed::for_controller(c);
            let mut faults = 0;
            for &(y_p, y_b) in &readings {
                let r = GyroReadings { y_p, y_b };
                let out = c.control(feed.next(r));
                assert_safe(out)?;
                // Every shipped controller regulates the platform: a non-finite platform
                // reading is held (Hold holds on a non-finite base reading too; the PID does
                // not read the base).
                if !r.y_p.is_finite() {
                    prop_assert_eq!(out.fault, Some(Fault::NonFiniteReading));
                }
                faults += usize::from(out.fault.is_some());
            }
            prop_assert_eq!(c.fault_count(), faults);
        }
    }
}
