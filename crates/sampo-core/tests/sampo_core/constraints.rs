//! Box and rate constraints, their projection, and the dual update.

use sampo_core::dual::total_violation;
use sampo_core::{BoxRate, Constraint, Dual, DualSettings, DualUpdate, InputBounds, StepSchedule};

fn pwm_box_rate() -> BoxRate {
    BoxRate::with_rate(InputBounds::uniform(1, 40.0, 60.0).unwrap(), vec![2.0]).unwrap()
}

#[test]
fn box_and_rate_components() {
    let c = pwm_box_rate();
    assert_eq!(c.components(3), 12);
    let mut out = [f64::NAN; 12];
    c.evaluate(&[61.0, 58.0, 39.0], Some(&[50.0]), &mut out);
    // Box: (u - 60, 40 - u) per step.
    assert_eq!(&out[..6], &[1.0, -21.0, -2.0, -18.0, -21.0, 1.0]);
    // Rate: (du - 2, -du - 2) with du = 11, -3, -19.
    assert_eq!(&out[6..], &[9.0, -13.0, -5.0, 1.0, -21.0, 17.0]);
    assert_eq!(total_violation(&out), 1.0 + 1.0 + 9.0 + 1.0 + 17.0);
    // Without a previous input the first rate components are inactive.
    c.evaluate(&[61.0, 58.0, 39.0], None, &mut out);
    assert_eq!(&out[6..8], &[0.0, 0.0]);
}

#[test]
fn projection_respects_rate_then_box() {
    let c = pwm_box_rate();
    let mut u = [61.0, 58.0, 39.0];
    c.project(&mut u, Some(&[50.0]));
    assert_eq!(u, [52.0, 54.0, 52.0]);
    let mut zero = [0.0; 12];
    c.evaluate(&u, Some(&[50.0]), &mut zero);
    assert_eq!(total_violation(&zero), 0.0);
    // A previous input outside the box: the box wins.
    let mut u = [30.0];
    c.project(&mut u, Some(&[10.0]));
    assert_eq!(u, [40.0]);
}

#[test]
fn bounds_clamp_replaces_non_finite_values() {
    let b = InputBounds::new(vec![-1.0, 0.0], vec![1.0, 5.0]).unwrap();
    let mut u = [f64::NAN, 7.0, -3.0, f64::NEG_INFINITY];
    b.clamp(&mut u, &[0.5, 2.0]);
    assert_eq!(u, [0.5, 5.0, -1.0, 2.0]);
    assert!(b.contains(&u));
    assert!(!b.contains(&[0.0, f64::NAN]));
}

#[test]
fn paper_dual_ascends_on_violations_only() {
    let settings = DualSettings {
        update: DualUpdate::PaperSum,
        schedule: StepSchedule::Harmonic { beta0: 0.5 },
        max_multiplier: 100.0,
    };
    let mut dual = Dual::new(settings, 2).unwrap();
    // Two samples: violations (1, -1) and (3, 2); iteration 0 uses beta = 0.5.
    dual.update(0, &[1.0, -1.0, 3.0, 2.0], &[true, true]);
    assert_eq!(dual.multipliers(), &[2.0, 1.0]);
    // Iteration 1 uses beta = 0.25; invalid samples and non-finite components are skipped.
    dual.update(
        1,
        &[4.0, 4.0, f64::NAN, 8.0, 100.0, 100.0, f64::INFINITY, 0.0],
        &[true, true, false, true],
    );
    assert_eq!(dual.multipliers(), &[3.0, 4.0]);
    assert_eq!(dual.penalty(&[1.0, -5.0]), 3.0);
    assert_eq!(dual.penalty(&[1.0, 0.5]), 5.0);
    assert!(dual.penalty(&[f64::NAN, 0.0]).is_nan());
    // The cap keeps the multipliers finite.
    dual.update(0, &[f64::MAX, f64::MAX], &[true]);
    assert_eq!(dual.multipliers(), &[100.0, 100.0]);
    dual.reset();
    assert_eq!(dual.multipliers(), &[0.0, 0.0]);
}

#[test]
fn step_schedules() {
    assert_eq!(StepSchedule::Constant { beta: 0.3 }.beta(7), 0.3);
    assert_eq!(StepSchedule::Harmonic { beta0: 1.0 }.beta(3), 0.25);
    assert_eq!(
        StepSchedule::Geometric {
            beta0: 2.0,
            ratio: 0.5
        }
        .beta(2),
        0.5
    );
}
