//! `Constraint::project_batch`: the provided constraints' one-pass projection of a batch of
//! samples gives, bit for bit, what a straightforward per-element reference gives (random and
//! hostile values: NaN, infinities, signed zeros, subnormals, bounds near `f64::MAX`), and the
//! optimizer's results with it equal those of the per-sample `project` (the trait's provided
//! default, which a user constraint keeps).

use proptest::prelude::*;
use proptest::test_runner::FileFailurePersistence;
use sampo_core::{
    BoxRate, Constraint, ControllerSettings, Forecast, FullGaussian, GaussianSettings, InputBounds,
    Intersection, McEmSettings, Problem, QuadraticTracking, RateLimit, RecedingHorizon, SafetyNet,
    SampleHandling, SigmoidRankElites,
};

use super::common::{Linear, SEED};

/// `x.clamp(lower[j % n_u], upper[j % n_u])` for every element `j`, written the plain way.
fn reference_box(bounds: &InputBounds, x: &mut [f64]) {
    let n_u = bounds.dim();
    for j in 0..x.len() {
        x[j] = x[j].clamp(bounds.lower()[j % n_u], bounds.upper()[j % n_u]);
    }
}

/// The documented projection of `BoxRate::with_rate` step by step: the rate window of each
/// input around the projected step before it (read off `RateLimit::project`, which clamps
/// `-inf` and `+inf` onto the window's ends), intersected with the box, the box winning when
/// they do not meet; no window where the input before is unknown or not finite.
fn reference_box_rate(
    bounds: &InputBounds,
    rate: &RateLimit,
    x: &mut [f64],
    previous: Option<&[f64]>,
) {
    let n_u = bounds.dim();
    for start in (0..x.len()).step_by(n_u) {
        let before: Vec<f64> = (0..n_u)
            .map(|i| {
                let b = if start == 0 {
                    previous.and_then(|p| p.get(i).copied())
                } else {
                    Some(x[start - n_u + i])
                };
                b.unwrap_or(f64::NAN)
            })
            .collect();
        let mut w_lo = vec![f64::NEG_INFINITY; n_u];
        let mut w_hi = vec![f64::INFINITY; n_u];
        rate.project(&mut w_lo, Some(&before));
        rate.project(&mut w_hi, Some(&before));
        for i in 0..n_u.min(x.len() - start) {
            let (lower, upper) = (bounds.lower()[i], bounds.upper()[i]);
            let v = &mut x[start + i];
            *v = if !before[i].is_finite() {
                v.clamp(lower, upper)
            } else if w_hi[i] < lower {
                v.clamp(lower, lower)
            } else if w_lo[i] > upper {
                v.clamp(upper, upper)
            } else {
                v.clamp(lower.max(w_lo[i]), upper.min(w_hi[i]))
            };
        }
    }
}

fn bits(x: &[f64]) -> Vec<u64> {
    x.iter().map(|v| v.to_bits()).collect()
}

/// Any value, hostile ones often.
fn value() -> impl Strategy<Value = f64> {
    prop_oneof![
        4 => -100.0..100.0f64,
        1 => any::<f64>(),
        1 => prop_oneof![
            Just(f64::NAN),
            Just(-f64::NAN),
            Just(f64::INFINITY),
            Just(f64::NEG_INFINITY),
            Just(0.0),
            Just(-0.0),
            Just(f64::MAX),
            Just(f64::MIN),
            Just(f64::MIN_POSITIVE),
            Just(-5e-324),
            Just(5e-324),
            Just(-1.0),
            Just(1.0),
        ],
    ]
}

/// Finite `lower <= upper`: ordinary, degenerate, near `f64::MAX` or subnormal.
fn interval() -> impl Strategy<Value = (f64, f64)> {
    prop_oneof![
        (-50.0..50.0f64, 0.0..50.0f64).prop_map(|(l, w)| (l, l + w)),
        (-50.0..50.0f64).prop_map(|l| (l, l)),
        Just((f64::MIN, f64::MAX)),
        Just((f64::MAX / 2.0, f64::MAX)),
        Just((-5e-324, 5e-324)),
        Just((-0.0, 0.0)),
    ]
}

fn rate_value() -> impl Strategy<Value = f64> {
    prop_oneof![0.01..20.0f64, Just(5e-324), Just(f64::MAX), Just(1e300),]
}

#[derive(Clone, Debug)]
struct Case {
    lower: Vec<f64>,
    upper: Vec<f64>,
    rate: Vec<f64>,
    dim: usize,
    samples: Vec<f64>,
    previous: Option<Vec<f64>>,
}

fn case() -> impl Strategy<Value = Case> {
    (1usize..=3, 0usize..=7, 0usize..=4, 0usize..=2).prop_flat_map(|(n_u, dim, whole, partial)| {
        let len = whole * dim + partial.min(dim.saturating_sub(1));
        (
            prop::collection::vec(interval(), n_u),
            prop::collection::vec(rate_value(), n_u),
            prop::collection::vec(value(), len),
            // Sometimes shorter than n_u (a caller's mistake the projection must survive).
            prop::option::of(prop::collection::vec(value(), 0..=n_u)),
        )
            .prop_map(move |(intervals, rate, samples, previous)| Case {
                lower: intervals.iter().map(|i| i.0).collect(),
                upper: intervals.iter().map(|i| i.1).collect(),
                rate,
                dim,
                samples,
                previous,
            })
    })
}

/// Each sample of `case` projected by `reference`, sample by sample.
fn per_sample(case: &Case, reference: impl Fn(&mut [f64])) -> Vec<f64> {
    let mut x = case.samples.clone();
    if case.dim > 0 {
        for sample in x.chunks_mut(case.dim) {
            reference(sample);
        }
    }
    x
}

fn batch_of<K: Constraint>(constraint: &K, case: &Case) -> Vec<f64> {
    let mut x = case.samples.clone();
    constraint.project_batch(&mut x, case.dim, case.previous.as_deref());
    x
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 2000,
        failure_persistence: Some(Box::new(FileFailurePersistence::Direct(
            "proptest-regressions/sampo_core.txt",
        ))),
        ..ProptestConfig::default()
    })]

    #[test]
    fn batch_projection_equals_the_reference(case in case()) {
        let bounds = InputBounds::new(case.lower.clone(), case.upper.clone()).unwrap();
        let rate = RateLimit::new(case.rate.clone()).unwrap();
        let rated = BoxRate::with_rate(bounds.clone(), case.rate.clone()).unwrap();
        let previous = case.previous.as_deref();

        let expected_box = per_sample(&case, |s| reference_box(&bounds, s));
        let expected_rated = per_sample(&case, |s| reference_box_rate(&bounds, &rate, s, previous));
        prop_assert_eq!(bits(&batch_of(&bounds, &case)), bits(&expected_box));
        prop_assert_eq!(bits(&batch_of(&BoxRate::new(bounds.clone()), &case)), bits(&expected_box));
        prop_assert_eq!(bits(&batch_of(&rated, &case)), bits(&expected_rated));

        // `project` of one sample, the same.
        let single = |c: &dyn Fn(&mut [f64])| per_sample(&case, c);
        prop_assert_eq!(bits(&single(&|s| bounds.project(s, previous))), bits(&expected_box));
        prop_assert_eq!(bits(&single(&|s| rated.project(s, previous))), bits(&expected_rated));

        // An intersection alternates its parts on the batch as on each sample.
        let both = Intersection::new(rated.clone(), RateLimit::new(case.rate.clone()).unwrap())
            .unwrap()
            .with_rounds(2)
            .unwrap();
        let expected_both = per_sample(&case, |s| both.project(s, previous));
        prop_assert_eq!(bits(&batch_of(&both, &case)), bits(&expected_both));
    }
}

#[test]
fn hostile_values_in_a_batch() {
    let bounds = InputBounds::new(vec![-1.0, f64::MIN], vec![1.0, f64::MAX]).unwrap();
    let mut x = [
        f64::NAN,
        f64::NAN,
        f64::INFINITY,
        f64::NEG_INFINITY,
        -0.0,
        -0.0,
        f64::NEG_INFINITY,
        f64::INFINITY,
    ];
    bounds.project_batch(&mut x, 4, None);
    assert!(x[0].is_nan() && x[1].is_nan());
    assert_eq!(&x[2..], &[1.0, f64::MIN, -0.0, -0.0, -1.0, f64::MAX]);
    assert!(x[4].is_sign_negative(), "a feasible -0 is left unchanged");
    // A dimension that is not a multiple of n_u: each sample starts again at input 0.
    let mut x = [5.0, 5.0, 5.0, 5.0, 5.0, 5.0];
    bounds.project_batch(&mut x, 3, None);
    assert_eq!(x, [1.0, 5.0, 1.0, 1.0, 5.0, 1.0]);
    // Dimension 0 leaves everything as it is.
    bounds.project_batch(&mut x, 0, None);
    assert_eq!(x, [1.0, 5.0, 1.0, 1.0, 5.0, 1.0]);
}

#[test]
fn a_short_previous_input_does_not_panic() {
    // A previous input with fewer than n_u values: the missing ones are unknown (no rate
    // window at the first step), as `None` would be.
    let rated = BoxRate::with_rate(
        InputBounds::uniform(2, -10.0, 10.0).unwrap(),
        vec![1.0, 1.0],
    )
    .unwrap();
    let mut x = [5.0, 5.0, 7.0, 7.0];
    rated.project(&mut x, Some(&[0.0]));
    assert_eq!(x, [1.0, 5.0, 2.0, 6.0]);
    let mut out = [f64::NAN; 16];
    rated.evaluate(&x, Some(&[]), &mut out);
    assert!(out.iter().all(|c| *c <= 0.0));
    let mut y = [5.0, 5.0];
    RateLimit::new(vec![1.0, 1.0])
        .unwrap()
        .project(&mut y, Some(&[]));
    assert_eq!(y, [5.0, 5.0]);
}

/// A constraint that forwards everything but `project_batch`: the trait's provided default
/// (`project` on each sample), what every user constraint has and what the optimizer did
/// before the batch projection.
struct PerSample<K>(K);

impl<K: Constraint> Constraint for PerSample<K> {
    fn components(&self, horizon: usize) -> usize {
        self.0.components(horizon)
    }
    fn evaluate(&self, inputs: &[f64], previous: Option<&[f64]>, out: &mut [f64]) {
        self.0.evaluate(inputs, previous, out);
    }
    fn project(&self, inputs: &mut [f64], previous: Option<&[f64]>) {
        self.0.project(inputs, previous);
    }
    fn control_dim(&self) -> Option<usize> {
        self.0.control_dim()
    }
    fn bounds(&self) -> Option<&InputBounds> {
        self.0.bounds()
    }
}

/// Bits of every applied input, cost and multiplier over a short closed loop of a two-state
/// linear system with `n_u` inputs (batches of 7 samples).
fn closed_loop<K: Constraint>(constraint: K, n_u: usize, handling: SampleHandling) -> Vec<u64> {
    let horizon = 5;
    let sys = Linear {
        n: 2,
        m: n_u,
        a: vec![1.0, 0.1, -0.2, 0.95],
        b: [0.0, 0.1, 0.05, 0.02][..2 * n_u].to_vec(),
    };
    let bounds = constraint.bounds().unwrap().clone();
    let cost = QuadraticTracking::new(
        |x: &Vec<f64>, y: &mut [f64]| y[0] = x[0],
        vec![1.0],
        // P = 0.05 I (n_u x n_u).
        (0..n_u * n_u)
            .map(|j| if j % (n_u + 1) == 0 { 0.05 } else { 0.0 })
            .collect(),
        vec![0.0; n_u],
        horizon,
    )
    .unwrap();
    let settings = ControllerSettings {
        optimizer: McEmSettings {
            samples: 60,
            seed: SEED,
            batch_size: 7,
            sample_handling: handling,
            ..McEmSettings::default()
        },
        ..ControllerSettings::default()
    };
    let mut controller = RecedingHorizon::new(
        Problem {
            dynamics: sys.clone(),
            cost,
            constraint,
        },
        FullGaussian::new(GaussianSettings {
            horizon,
            initial_mean: vec![0.0; n_u],
            initial_variance: vec![1.0; n_u],
            ..GaussianSettings::default()
        })
        .unwrap(),
        SigmoidRankElites::default(),
        SafetyNet::new(bounds, vec![0.0; n_u]).unwrap(),
        settings,
    )
    .unwrap();
    let mut x = vec![2.0, 0.0];
    let mut out = Vec::new();
    let forecast = Forecast::none();
    for _ in 0..6 {
        let report = controller.step(&x, &forecast);
        out.extend(report.input.iter().map(|u| u.to_bits()));
        out.push(report.outcome.best_cost.to_bits());
        out.push(report.outcome.mean_cost.to_bits());
        out.extend(report.multipliers.iter().map(|m| m.to_bits()));
        sys_step(&sys, &mut x, report.input);
    }
    out
}

fn sys_step(sys: &Linear, x: &mut Vec<f64>, u: &[f64]) {
    use sampo_core::Dynamics;
    sys.step(x, u, 0, &Forecast::none());
}

#[test]
fn the_optimizer_gives_the_same_results_as_with_per_sample_projection() {
    let one = InputBounds::uniform(1, -0.5, 0.5).unwrap();
    let two = InputBounds::new(vec![-0.5, -1.0], vec![0.5, 0.3]).unwrap();
    for handling in [
        SampleHandling::Project,
        SampleHandling::ProjectAndFitProjected,
    ] {
        let boxed = || BoxRate::new(one.clone());
        let rated = || BoxRate::with_rate(two.clone(), vec![0.2, 0.1]).unwrap();
        let both = || Intersection::new(rated(), two.clone()).unwrap();
        let runs = [
            (
                closed_loop(boxed(), 1, handling),
                closed_loop(PerSample(boxed()), 1, handling),
            ),
            (
                closed_loop(one.clone(), 1, handling),
                closed_loop(PerSample(one.clone()), 1, handling),
            ),
            (
                closed_loop(rated(), 2, handling),
                closed_loop(PerSample(rated()), 2, handling),
            ),
            (
                closed_loop(both(), 2, handling),
                closed_loop(PerSample(both()), 2, handling),
            ),
        ];
        for (i, (batch, per_sample)) in runs.iter().enumerate() {
            assert_eq!(batch, per_sample, "{handling:?}, constraint {i}");
        }
        // The box is active: the projection matters to these runs.
        assert_ne!(runs[0].0, closed_loop(boxed(), 1, SampleHandling::AsDrawn));
    }
}
