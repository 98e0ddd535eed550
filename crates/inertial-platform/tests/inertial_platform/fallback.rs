//! The supervisor of an untrusted controller: it acts only while the vibration is locked and
//! gives usable commands; otherwise the PID (or the last safe command) takes over, and the
//! command is always a finite PWM in [40, 60].

use super::common::{Feed, SEED, any_reading, simulator};
use inertial_platform::Result;
use inertial_platform::control::{
    ControlOutput, Controller, Fallback, FallbackCounts, FallbackSettings, Fault, Hold,
    Measurement, Pid, PidGains, RunSettings, run_closed_loop,
};
use inertial_platform::plant::{GyroReadings, NoiseSettings, Plant, PlantTruth, Simulator};
use proptest::prelude::*;

/// A controller that returns a scripted sequence of arbitrary values and remembers hand-overs.
struct Scripted {
    outputs: Vec<f64>,
    calls: usize,
    took_over_at: Vec<f64>,
}

impl Scripted {
    fn new(outputs: Vec<f64>) -> Self {
        Self {
            outputs,
            calls: 0,
            took_over_at: Vec::new(),
        }
    }
}

impl Controller for Scripted {
    fn name(&self) -> &str {
        "scripted"
    }
    fn reset(&mut self) {
        self.calls = 0;
        self.took_over_at.clear();
    }
    fn control(&mut self, _measurement: &Measurement) -> ControlOutput {
        let out = self.outputs[self.calls % self.outputs.len()];
        self.calls += 1;
        ControlOutput::ok(out)
    }
    fn take_over(&mut self, previous_pwm: f64) {
        self.took_over_at.push(previous_pwm);
    }
    fn fault_count(&self) -> usize {
        0
    }
}

/// The simulator with one reading replaced by NaN: `y_p` (both gyros' readings bad) or,
/// with `base_only`, `y_b` (the base reading only).
struct Glitch {
    plant: Simulator,
    at_step: usize,
    base_only: bool,
}

impl Plant for Glitch {
    fn step(&mut self, pwm: f64) -> Result<GyroReadings> {
        let k = self.plant.steps_taken();
        let mut r = self.plant.step(pwm)?;
        if k == self.at_step {
            if self.base_only {
                r.y_b = f64::NAN;
            } else {
                r.y_p = f64::NAN;
            }
        }
        Ok(r)
    }
    fn steps_taken(&self) -> usize {
        self.plant.steps_taken()
    }
    fn reset(&mut self, seed: u64) {
        self.plant.reset(seed);
    }
    fn truth(&self) -> Option<PlantTruth<'_>> {
        self.plant.truth()
    }
}

#[test]
fn the_pid_takes_over_while_the_vibration_is_not_locked() {
    let glitch_step = 400;
    let mut plant = Glitch {
        plant: simulator(8.0, 4.8, NoiseSettings::ON, SEED),
        at_step: glitch_step,
        base_only: false,
    };
    let tuned = PidGains {
        kp: 1.0,
        ki: 0.5,
        kd: 0.3,
    };
    let mut supervised = Fallback::new(
        Pid::with_gains(tuned).unwrap(),
        Pid::default(),
        FallbackSettings::default(),
    )
    .unwrap();
    let run = run_closed_loop(&mut plant, &mut supervised, &RunSettings::default()).unwrap();
    let counts = run
        .metrics
        .fallback
        .expect("a supervised run reports its counts");
    let steps = run.trajectory.len();
    assert_eq!(
        counts.primary_steps + counts.fallback_steps + counts.held_steps,
        steps
    );
    // The NaN reading is held over, counted once as a fault.
    assert_eq!(counts.held_steps, 1);
    assert_eq!(run.metrics.faults, 1);
    assert_eq!(counts.primary_faults, 0);
    // The lock comes after the quiet 2 s and the ramp; the glitch breaks it once.
    assert_eq!(counts.handovers, 1, "{counts:?}");
    assert_eq!(counts.returns_to_primary, 1, "{counts:?}");
    assert!(counts.primary_steps > 300, "{counts:?}");
    // Unlocked for a window (75 steps) after the glitch, then the primary again.
    assert!(supervised.primary_active());
    assert!(counts.fallback_steps > 100 + 75, "{counts:?}");
    assert!(run.trajectory.iter().all(|r| (40.0..=60.0).contains(&r.u)));

    // A NaN base reading alone enters the vibration window as the bridge's prediction: the
    // lock holds, the bad reading is held over, and the primary goes on after it.
    let mut plant = Glitch {
        plant: simulator(8.0, 4.8, NoiseSettings::ON, SEED),
        at_step: glitch_step,
        base_only: true,
    };
    supervised.reset();
    let run = run_closed_loop(&mut plant, &mut supervised, &RunSettings::default()).unwrap();
    let base_only = run.metrics.fallback.expect("counts");
    assert_eq!(base_only.held_steps, 1, "{base_only:?}");
    assert_eq!(base_only.handovers, 0, "{base_only:?}");
    // The PID only before the first lock: about a window's worth (75 steps) fewer than
    // above, where the lock was lost until the NaN had left the window.
    assert_eq!(base_only.returns_to_primary, 0, "{base_only:?}");
    assert!(
        base_only.fallback_steps + 50 < counts.fallback_steps,
        "{base_only:?} vs {counts:?}"
    );
    assert!(supervised.primary_active());
}

#[test]
fn a_failing_primary_is_held_then_replaced_and_told_where_to_resume() {
    // Hold for at most 2 steps, return after 2 good readings.
    let settings = FallbackSettings {
        require_lock: false,
        hold_time_s: 0.04,
        return_steps: 2,
    };
    let mut supervised = Fallback::new(
        Scripted::new(vec![55.0, f64::NAN, f64::INFINITY, f64::NAN, 70.0, 55.0]),
        Hold::new(45.0).unwrap(),
        settings,
    )
    .unwrap();
    let mut feed = Feed::for_controller(&supervised);
    let r = GyroReadings { y_p: 0.1, y_b: 0.0 };
    let held = |pwm, fault| ControlOutput::faulted(pwm, fault);
    // No measurement yet: the fallback starts; the primary takes over at once from 45.
    // Each output says which controller made it (held ones: `faulted`).
    assert_eq!(
        supervised.first_command(),
        ControlOutput::from_fallback(45.0)
    );
    assert_eq!(supervised.control(feed.next(r)), ControlOutput::ok(55.0));
    assert_eq!(supervised.primary().took_over_at, [45.0]);
    // Two failures are held (0.04 s), the third hands over to the fallback.
    assert_eq!(
        supervised.control(feed.next(r)),
        held(55.0, Fault::NonFiniteOutput)
    );
    assert_eq!(
        supervised.control(feed.next(r)),
        held(55.0, Fault::NonFiniteOutput)
    );
    assert_eq!(
        supervised.control(feed.next(r)),
        ControlOutput::from_fallback(45.0)
    );
    // The readings have been good for long enough: the primary returns, told 45; 70 is
    // clamped.
    assert_eq!(supervised.control(feed.next(r)), ControlOutput::ok(60.0));
    assert_eq!(supervised.primary().took_over_at, [45.0, 45.0]);
    // A bad reading holds; the primary goes on at the next good one.
    let bad = GyroReadings {
        y_p: f64::NAN,
        y_b: 0.0,
    };
    assert_eq!(
        supervised.control(feed.next(bad)),
        held(60.0, Fault::NonFiniteReading)
    );
    assert_eq!(supervised.control(feed.next(r)), ControlOutput::ok(55.0));
    assert_eq!(
        supervised.counts(),
        FallbackCounts {
            primary_steps: 3,
            fallback_steps: 2,
            held_steps: 3,
            held_late: 0,
            handovers: 1,
            returns_to_primary: 1,
            primary_faults: 3,
            overruns: 0,
        }
    );
    assert_eq!(supervised.fault_count(), 3);
    supervised.reset();
    assert_eq!(supervised.counts(), FallbackCounts::default());
}

#[test]
fn fallback_settings_are_validated() {
    for (settings, field) in [
        (
            FallbackSettings {
                hold_time_s: -0.1,
                ..FallbackSettings::default()
            },
            "hold_time_s",
        ),
        (
            FallbackSettings {
                hold_time_s: f64::NAN,
                ..FallbackSettings::default()
            },
            "hold_time_s",
        ),
        (
            FallbackSettings {
                hold_time_s: 2.0,
                ..FallbackSettings::default()
            },
            "hold_time_s",
        ),
        (
            FallbackSettings {
                return_steps: 0,
                ..FallbackSettings::default()
            },
            "return_steps",
        ),
    ] {
        match settings.validate() {
            Err(inertial_platform::Error::InvalidSetting(e)) => assert_eq!(e.field(), field),
            other => panic!("{settings:?}: {other:?}"),
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// Whatever the readings and whatever the primary returns, the command is a finite PWM in
    /// [40, 60] and every fault is counted.
    #[test]
    fn supervised_commands_are_always_safe(
        readings in prop::collection::vec((any_reading(), any_reading()), 1..200),
        raw in prop::collection::vec(any::<f64>(), 1..20),
        require_lock in any::<bool>(),
        kp in 0.0..1e6_f64,
    ) {
        let pid = Pid::with_gains(PidGains { kp, ki: 1.0, kd: 0.18 }).unwrap();
        let settings = FallbackSettings { require_lock, ..FallbackSettings::default() };
        let mut c = Fallback::new(Scripted::new(raw), pid, settings).unwrap();
        let mut feed = Feed::for_controller(&c);
        let mut faults = 0;
        let first = c.first_command();
        prop_assert!(first.pwm.is_finite() && (40.0..=60.0).contains(&first.pwm));
        for &(y_p, y_b) in &readings {
            let out = c.control(feed.next(GyroReadings { y_p, y_b }));
            prop_assert!(out.pwm.is_finite() && (40.0..=60.0).contains(&out.pwm), "{:?}", out);
            faults += usize::from(out.fault.is_some());
        }
        prop_assert_eq!(c.fault_count(), faults);
        let counts = c.counts();
        prop_assert_eq!(
            counts.primary_steps + counts.fallback_steps + counts.held_steps,
            readings.len() + 1
        );
    }
}
