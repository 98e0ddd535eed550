//! The constraint sets and their composition: projections land exactly in the set `evaluate`
//! accepts, the box's midpoint cannot overflow, an intersection evaluates and projects both
//! parts, and the dual's rules.

use proptest::prelude::*;
use sampo_core::{
    BoxRate, Constraint, Dual, DualSettings, DualUpdate, Error, InputBounds, Intersection,
    RateLimit, StepSchedule,
};

/// All components of `C(u)` are `<= 0`, exactly.
fn feasible(c: &impl Constraint, u: &[f64], previous: Option<&[f64]>, n_u: usize) -> bool {
    let mut out = vec![f64::NAN; c.components(u.len() / n_u)];
    c.evaluate(u, previous, &mut out);
    out.iter().all(|v| *v <= 0.0)
}

#[test]
fn box_rate_projection_passes_evaluate_exactly() {
    // The case of the issue: 0.1 + 0.2 rounds up to 0.30000000000000004, and `evaluate` then
    // reports a violation of 2.8e-17.
    let c = BoxRate::with_rate(InputBounds::uniform(1, -1.0, 1.0).unwrap(), vec![0.2]).unwrap();
    let mut u = [0.9];
    c.project(&mut u, Some(&[0.1]));
    assert!(u[0] <= 0.3 && u[0] > 0.29999999999999);
    let mut out = [f64::NAN; 4];
    c.evaluate(&u, Some(&[0.1]), &mut out);
    assert!(out.iter().all(|v| *v <= 0.0), "{out:?}");
    // The rate part alone, too.
    let rate = RateLimit::new(vec![0.2]).unwrap();
    let mut u = [0.9, -0.9];
    rate.project(&mut u, Some(&[0.1]));
    assert!(feasible(&rate, &u, Some(&[0.1]), 1), "{u:?}");
}

#[test]
fn projection_leaves_feasible_inputs_unchanged() {
    let c =
        BoxRate::with_rate(InputBounds::uniform(2, -1.0, 1.0).unwrap(), vec![0.5, 0.25]).unwrap();
    let u = [0.1, 0.2, 0.5, 0.4, 0.9, 0.6];
    let mut v = u;
    c.project(&mut v, Some(&[0.0, 0.0]));
    assert_eq!(u, v);
}

#[test]
fn midpoint_cannot_overflow() {
    let b = InputBounds::new(
        vec![1e308, -f64::MAX, 5e-324],
        vec![1.7e308, f64::MAX, 5e-324],
    )
    .unwrap();
    let mid = b.midpoint();
    assert!(b.contains(&mid), "{mid:?}");
    assert_eq!(mid[0], 1.35e308);
    assert_eq!(mid[1], 0.0);
    // A safety net on it is accepted.
    assert!(sampo_core::SafetyNet::new(b, mid).is_ok());
}

/// `||u_k - center|| <= radius` for every step (two inputs), with its exact radial projection.
#[derive(Clone, Debug)]
pub struct Disk {
    pub center: [f64; 2],
    pub radius: f64,
}

impl Constraint for Disk {
    fn components(&self, horizon: usize) -> usize {
        horizon
    }
    fn evaluate(&self, u: &[f64], _previous: Option<&[f64]>, out: &mut [f64]) {
        for (c, step) in out.iter_mut().zip(u.chunks_exact(2)) {
            *c = (step[0] - self.center[0]).hypot(step[1] - self.center[1]) - self.radius;
        }
    }
    fn project(&self, u: &mut [f64], previous: Option<&[f64]>) {
        let _ = previous;
        for step in u.chunks_exact_mut(2) {
            let (dx, dy) = (step[0] - self.center[0], step[1] - self.center[1]);
            let norm = dx.hypot(dy);
            if norm > self.radius {
                // A hair inside, so that the rounding of `hypot` cannot leave it outside.
                let s = self.radius * (1.0 - 1e-12) / norm;
                step[0] = self.center[0] + dx * s;
                step[1] = self.center[1] + dy * s;
            }
        }
    }
}

#[test]
fn intersection_evaluates_both_parts_and_keeps_the_common_box() {
    let bounds = InputBounds::uniform(2, -1.0, 1.0).unwrap();
    let disk = Disk {
        center: [1.3, 1.3],
        radius: 0.6,
    };
    let both = Intersection::new(disk.clone(), BoxRate::new(bounds.clone())).unwrap();
    assert_eq!(both.components(3), 3 + 12);
    assert_eq!(both.control_dim(), Some(2));
    assert_eq!(Constraint::bounds(&both), Some(&bounds));
    let u = [2.0, -2.0, 0.9, 0.9, 0.0, 0.0];
    let mut out = [f64::NAN; 15];
    both.evaluate(&u, None, &mut out);
    let mut disk_part = [0.0; 3];
    disk.evaluate(&u, None, &mut disk_part);
    assert_eq!(&out[..3], &disk_part);
    assert_eq!(&out[3..5], &[1.0, -3.0]);
    // The projection ends inside the common box and close to the disk.
    let mut v = u;
    both.project(&mut v, None);
    assert!(bounds.contains(&v));
    disk.evaluate(&v, None, &mut disk_part);
    assert!(disk_part.iter().all(|c| *c < 0.05), "{disk_part:?}");
    // Two boxes intersect; disjoint ones are rejected, as are mismatched dimensions.
    let narrow = InputBounds::new(vec![0.0, -2.0], vec![2.0, 0.5]).unwrap();
    let both = Intersection::new(bounds.clone(), narrow).unwrap();
    assert_eq!(
        Constraint::bounds(&both),
        Some(&InputBounds::new(vec![0.0, -1.0], vec![1.0, 0.5]).unwrap())
    );
    let far = InputBounds::uniform(2, 5.0, 6.0).unwrap();
    assert!(matches!(
        Intersection::new(bounds.clone(), far),
        Err(Error::InvalidSetting(ref setting)) if setting.field() == "lower[0]"
    ));
    assert!(matches!(
        Intersection::new(bounds.clone(), InputBounds::uniform(3, -1.0, 1.0).unwrap()),
        Err(Error::DimensionMismatch { .. })
    ));
    assert_eq!(
        Intersection::new(disk.clone(), disk.clone()).err(),
        Some(Error::UnknownControlDim)
    );
    assert_eq!(
        Intersection::new(disk, bounds)
            .unwrap()
            .with_rounds(0)
            .err(),
        Some(sampo_core::InvalidSetting::new("rounds", 0usize, "must be at least 1").into())
    );
}

#[test]
fn mean_dual_rises_and_falls_with_a_step_independent_of_the_sample_count() {
    let settings = DualSettings {
        update: DualUpdate::ProjectedMean,
        schedule: StepSchedule::Constant { beta: 0.5 },
        max_multiplier: 100.0,
    };
    let mut few = Dual::new(settings, 2).unwrap();
    let mut many = Dual::new(settings, 2).unwrap();
    // The same per-sample values, 2 samples against 200: the same step.
    let row = [1.0, -1.0];
    few.update(0, &row.repeat(2), &[true; 2]);
    many.update(0, &row.repeat(200), &[true; 200]);
    assert_eq!(few.multipliers(), &[0.5, 0.0]);
    assert_eq!(many.multipliers(), few.multipliers());
    // Satisfied on average: the multiplier decreases, and stops at 0.
    few.update(1, &[-0.4, -1.0, -0.6, -1.0], &[true, true]);
    assert_eq!(few.multipliers(), &[0.25, 0.0]);
    few.update(2, &[-3.0, 0.0], &[true]);
    assert_eq!(few.multipliers(), &[0.0, 0.0]);
    assert_eq!(few.penalty(&[1.0, 1.0]), 0.0);
    // Invalid rows and non-finite components are ignored; no valid row, no step.
    few.update(3, &[2.0, f64::NAN, 1e300, 1e300], &[true, false]);
    assert_eq!(few.multipliers(), &[1.0, 0.0]);
    few.update(4, &[5.0, 5.0], &[false]);
    assert_eq!(few.multipliers(), &[1.0, 0.0]);
    // The cap holds.
    few.update(5, &[f64::MAX, f64::MAX], &[true]);
    assert_eq!(few.multipliers(), &[100.0, 100.0]);
}

#[test]
fn paper_dual_step_grows_with_the_sample_count() {
    let mut few = Dual::new(DualSettings::paper(), 1).unwrap();
    let mut many = Dual::new(DualSettings::paper(), 1).unwrap();
    few.update(0, &[1.0; 2], &[true; 2]);
    many.update(0, &[1.0; 200], &[true; 200]);
    assert_eq!(few.multipliers(), &[0.2]);
    assert_eq!(many.multipliers(), &[20.0]);
    // Satisfied samples never bring it down.
    many.update(1, &[-5.0; 200], &[true; 200]);
    assert_eq!(many.multipliers(), &[20.0]);
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 512, ..ProptestConfig::default() })]

    /// For random boxes, rates, previous inputs and inputs (in range or far out), the projection
    /// lands where `evaluate` accepts it, exactly, unless the previous input lies outside the
    /// box by more than the rate (then only the box is guaranteed).
    #[test]
    fn box_rate_projection_is_feasible(
        lower in -10.0..10.0f64,
        width in 1e-3..10.0f64,
        rate in 1e-3..5.0f64,
        previous in -30.0..30.0f64,
        inputs in prop::collection::vec(-40.0..40.0f64, 1..8),
    ) {
        let bounds = InputBounds::uniform(1, lower, lower + width).unwrap();
        let c = BoxRate::with_rate(bounds.clone(), vec![rate]).unwrap();
        let mut u = inputs;
        c.project(&mut u, Some(&[previous]));
        prop_assert!(bounds.contains(&u));
        let reachable = previous >= lower - rate && previous <= lower + width + rate;
        if reachable {
            prop_assert!(feasible(&c, &u, Some(&[previous]), 1), "{u:?}");
        }
        // Projecting again changes nothing.
        let mut again = u.clone();
        c.project(&mut again, Some(&[previous]));
        prop_assert_eq!(again, u);
    }
}
