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

/// `Dual::update` on each kind of non-finite component, under both rules: the multipliers stay
/// finite and in `[0, cap]`; `-inf` (satisfied by an unbounded amount) never raises one and
/// under the mean rule lowers it to 0, as a huge finite margin does; `+inf` and `NaN` count 0.
#[test]
fn dual_update_with_infinite_and_nan_components() {
    let inf = f64::INFINITY;
    let settings = |update| DualSettings {
        update,
        schedule: StepSchedule::Constant { beta: 0.5 },
        max_multiplier: 100.0,
    };
    // Two components, started at (4, 4) by one row of violations 8.
    let started = |update| {
        let mut dual = Dual::new(settings(update), 2).unwrap();
        dual.update(0, &[8.0, 8.0], &[true]);
        assert_eq!(dual.multipliers(), &[4.0, 4.0]);
        dual
    };
    let after = |update, rows: &[f64]| {
        let mut dual = started(update);
        dual.update(0, rows, &vec![true; rows.len() / 2]);
        let nu = dual.multipliers().to_vec();
        assert!(
            nu.iter()
                .all(|v| v.is_finite() && (0.0..=100.0).contains(v)),
            "{nu:?}"
        );
        nu
    };
    use DualUpdate::{PaperSum, ProjectedMean};

    // -inf: the mean rule drops the multiplier to 0 (a margin of -1e300 does the same), the
    // paper's adds its positive part, 0; the other component moves as without it.
    assert_eq!(after(ProjectedMean, &[-inf, 2.0, 6.0, 2.0]), [0.0, 5.0]);
    assert_eq!(after(ProjectedMean, &[-1e300, 2.0, 6.0, 2.0]), [0.0, 5.0]);
    assert_eq!(after(PaperSum, &[-inf, 2.0, 6.0, 2.0]), [7.0, 6.0]);
    // +inf and NaN count 0 under both rules (the mean still divides by the two rows).
    for bad in [inf, f64::NAN] {
        assert_eq!(after(ProjectedMean, &[bad, 2.0, 6.0, 2.0]), [5.5, 5.0]);
        assert_eq!(after(PaperSum, &[bad, 2.0, 6.0, 2.0]), [7.0, 6.0]);
        assert_eq!(after(ProjectedMean, &[bad, bad]), [4.0, 4.0]);
    }
    // +inf and -inf in one component: the -inf decides under the mean rule; no NaN either way.
    assert_eq!(after(ProjectedMean, &[inf, 0.0, -inf, 0.0]), [0.0, 4.0]);
    assert_eq!(after(PaperSum, &[inf, 0.0, -inf, 0.0]), [4.0, 4.0]);
    // Finite sums that overflow: to the cap, or to 0 when the overflow meets a -inf (in either
    // order of the rows).
    let max = f64::MAX;
    assert_eq!(after(ProjectedMean, &[max, 0.0, max, 0.0]), [100.0, 4.0]);
    assert_eq!(after(PaperSum, &[max, 0.0, max, 0.0]), [100.0, 4.0]);
    assert_eq!(
        after(ProjectedMean, &[max, 0.0, max, 0.0, -inf, 0.0]),
        [0.0, 4.0]
    );
    assert_eq!(
        after(ProjectedMean, &[-inf, 0.0, max, 0.0, max, 0.0]),
        [0.0, 4.0]
    );
    // A multiplier at 0 and a -inf: it stays 0, and the penalty stays finite.
    let mut dual = Dual::new(settings(ProjectedMean), 2).unwrap();
    dual.update(0, &[-inf, -inf], &[true]);
    assert_eq!(dual.multipliers(), &[0.0, 0.0]);
    assert_eq!(dual.penalty(&[-inf, 1.0]), 0.0);
}
