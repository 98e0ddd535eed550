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

/// The simulator with one reading replaced by NaN.
struct Glitch {
    plant: Simulator,
    at_step: usize,
}

impl Plant for Glitch {
    fn step(&mut self, pwm: f64) -> Result<GyroReadings> {
        let k = self.plant.steps_taken();
        let mut r = self.plant.step(pwm)?;
        if k == self.at_step {
            r.y_b = f64::NAN;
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
    );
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
    assert!(counts.primary_steps > 300, "{counts:?}");
    // Unlocked for a window (75 steps) after the glitch, then the primary again.
    assert!(supervised.primary_active());
    assert!(counts.fallback_steps > 100 + 75, "{counts:?}");
    assert!(run.trajectory.iter().all(|r| (40.0..=60.0).contains(&r.u)));
}

#[test]
fn a_primary_that_fails_is_replaced_and_told_where_to_resume() {
    let settings = FallbackSettings {
        require_lock: false,
    };
    let mut supervised = Fallback::new(
        Scripted::new(vec![55.0, f64::NAN, 70.0, f64::NEG_INFINITY]),
        Hold::new(45.0).unwrap(),
        settings,
    );
    let mut feed = Feed::for_controller(&supervised);
    let r = GyroReadings { y_p: 0.1, y_b: 0.0 };
    // No measurement yet: the fallback starts.
    assert_eq!(supervised.first_command(), ControlOutput::ok(45.0));
    assert_eq!(supervised.control(feed.next(r)), ControlOutput::ok(55.0));
    assert_eq!(supervised.primary().took_over_at, [45.0]);
    // NaN: the hold's 45; then 70 is clamped; then -inf: the hold again.
    assert_eq!(supervised.control(feed.next(r)), ControlOutput::ok(45.0));
    assert_eq!(supervised.control(feed.next(r)), ControlOutput::ok(60.0));
    assert_eq!(supervised.primary().took_over_at, [45.0, 45.0]);
    assert_eq!(supervised.control(feed.next(r)), ControlOutput::ok(45.0));
    let bad = GyroReadings {
        y_p: f64::NAN,
        y_b: 0.0,
    };
    assert_eq!(
        supervised.control(feed.next(bad)),
        ControlOutput::faulted(45.0, Fault::NonFiniteReading)
    );
    assert_eq!(
        supervised.counts(),
        FallbackCounts {
            primary_steps: 2,
            fallback_steps: 3,
            held_steps: 1,
            handovers: 2,
            primary_faults: 2,
        }
    );
    assert_eq!(supervised.fault_count(), 1);
    supervised.reset();
    assert_eq!(supervised.counts(), FallbackCounts::default());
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
        let mut c = Fallback::new(Scripted::new(raw), pid, FallbackSettings { require_lock });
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
