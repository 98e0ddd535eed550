//! Dimension, forecast and phi checks: a mismatch is a typed error naming the field, never a
//! panic or a silently accepted step.

use sampo_core::weighting::max_phi;
use sampo_core::{
    BoxRate, Constraint, ControllerSettings, CovarianceReset, Dynamics, Error, Exponential,
    FitReport, Forecast, FullGaussian, GaussianSettings, InputBounds, McEmSettings, Policy,
    Problem, QuadraticTracking, RecedingHorizon, SafetyNet, SampleRng, SigmoidRankElites, Status,
    TailFill, WarmStartTail, Weighting,
};

use super::common::{Integrator, seeded};

const HORIZON: usize = 4;

type Tracking = QuadraticTracking<fn(&f64, &mut [f64])>;

fn y(x: &f64, out: &mut [f64]) {
    out[0] = *x;
}

fn tracking(u_ref: Vec<f64>, horizon: usize) -> Tracking {
    let n_u = u_ref.len();
    let mut p = vec![0.0; n_u * n_u];
    for i in 0..n_u {
        p[i * n_u + i] = 0.01;
    }
    QuadraticTracking::new(y as fn(&f64, &mut [f64]), vec![1.0], p, u_ref, horizon).unwrap()
}

fn gaussian(horizon: usize) -> FullGaussian {
    FullGaussian::new(GaussianSettings {
        horizon,
        ..GaussianSettings::default()
    })
    .unwrap()
}

fn build<D, P>(
    dynamics: D,
    cost: Tracking,
    constraint: BoxRate,
    policy: P,
    settings: ControllerSettings,
) -> sampo_core::Result<RecedingHorizon<D, Tracking, BoxRate, P, SigmoidRankElites>>
where
    D: Dynamics<State = f64>,
    P: Policy,
{
    let bounds = InputBounds::uniform(1, -1.0, 1.0)?;
    RecedingHorizon::new(
        Problem {
            dynamics,
            cost,
            constraint,
        },
        policy,
        SigmoidRankElites::default(),
        SafetyNet::new(bounds, vec![0.0])?,
        settings,
    )
}

fn box_of(n_u: usize) -> BoxRate {
    BoxRate::new(InputBounds::uniform(n_u, -1.0, 1.0).unwrap())
}

fn field_of(result: sampo_core::Result<impl Sized>) -> &'static str {
    match result.err() {
        Some(Error::DimensionMismatch { field, .. }) => field,
        other => panic!("expected a DimensionMismatch, got {other:?}"),
    }
}

#[test]
fn constraint_for_two_inputs_on_a_one_input_model_is_rejected() {
    let made = build(
        Integrator { dt: 0.5 },
        tracking(vec![0.0], HORIZON),
        box_of(2),
        gaussian(HORIZON),
        seeded(),
    );
    assert_eq!(field_of(made), "constraint control_dim");
}

#[test]
fn cost_input_dimension_must_match_the_model() {
    let made = build(
        Integrator { dt: 0.5 },
        tracking(vec![0.0, 0.0], HORIZON),
        box_of(1),
        gaussian(HORIZON),
        seeded(),
    );
    assert_eq!(field_of(made), "cost control_dim");
}

#[test]
fn cost_horizon_must_match_the_policy() {
    let made = build(
        Integrator { dt: 0.5 },
        tracking(vec![0.0], HORIZON + 2),
        box_of(1),
        gaussian(HORIZON),
        seeded(),
    );
    assert_eq!(field_of(made), "cost horizon");
}

#[test]
fn problem_validate_names_the_field() {
    let problem = Problem {
        dynamics: Integrator { dt: 0.5 },
        cost: tracking(vec![0.0], HORIZON),
        constraint: box_of(3),
    };
    assert_eq!(
        field_of(problem.validate(HORIZON)),
        "constraint control_dim"
    );
    assert_eq!(problem.validate(0), Err(Error::ZeroHorizon));
}

fn controller() -> RecedingHorizon<Integrator, Tracking, BoxRate, FullGaussian, SigmoidRankElites> {
    build(
        Integrator { dt: 0.5 },
        tracking(vec![0.0], HORIZON),
        box_of(1),
        gaussian(HORIZON),
        seeded(),
    )
    .unwrap()
}

#[test]
fn a_short_forecast_is_a_typed_error_and_changes_nothing() {
    let mut c = controller();
    let report = c.step(&1.0, &Forecast::zeros(HORIZON - 1, 1));
    assert_eq!(report.outcome.status, Status::InvalidInput);
    assert_eq!(
        report.error,
        Some(&Error::ForecastTooShort {
            rows: HORIZON - 1,
            needed: HORIZON,
        })
    );
    assert_eq!(
        report.error.map(ToString::to_string).as_deref(),
        Some("the forecast has 3 rows, the horizon needs at least 4"),
        "rows, not elements, and a lower limit, not an exact count"
    );
    assert_eq!(report.input, &[0.0], "the neutral input");
    assert_eq!(report.outcome.iterations, 0);
    assert_eq!(c.control_step(), 0, "a rejected step is not a control step");
    // A full forecast (and a longer one) is accepted.
    for rows in [HORIZON, HORIZON + 3] {
        let report = c.step(&1.0, &Forecast::zeros(rows, 1));
        assert_eq!(report.error, None);
        assert_ne!(report.outcome.status, Status::InvalidInput);
    }
    // A rejected step after a good one applies the previous input.
    let previous = c.previous_input().unwrap().to_vec();
    let report = c.step(&1.0, &Forecast::zeros(1, 1));
    assert_eq!(report.outcome.status, Status::InvalidInput);
    assert_eq!(report.input, previous.as_slice());
}

/// The integrator, declaring two exogenous inputs.
struct TwoExogenous;

impl Dynamics for TwoExogenous {
    type State = f64;
    fn control_dim(&self) -> usize {
        1
    }
    fn exogenous_dim(&self) -> Option<usize> {
        Some(2)
    }
    fn step(&self, x: &mut f64, u: &[f64], k: usize, w: &Forecast) {
        let row = w.row(k);
        *x += 0.5 * u[0] + row[0] - row[1];
    }
}

#[test]
fn a_declared_forecast_width_is_checked() {
    let mut c = build(
        TwoExogenous,
        tracking(vec![0.0], HORIZON),
        box_of(1),
        gaussian(HORIZON),
        seeded(),
    )
    .unwrap();
    for wrong in [Forecast::none(), Forecast::zeros(HORIZON, 1)] {
        let report = c.step(&1.0, &wrong);
        assert_eq!(report.outcome.status, Status::InvalidInput);
        assert!(matches!(
            report.error,
            Some(Error::DimensionMismatch {
                field: "forecast n_exo",
                expected: 2,
                ..
            })
        ));
    }
    let report = c.step(&1.0, &Forecast::zeros(HORIZON, 2));
    assert_eq!(report.error, None);
    assert!(report.input[0].is_finite());
}

/// The integrator driven by the forecast at the end of each step: step `k` reads rows `k`
/// and `k + 1`, and says so.
struct ReadsAhead;

impl Dynamics for ReadsAhead {
    type State = f64;
    fn control_dim(&self) -> usize {
        1
    }
    fn exogenous_dim(&self) -> Option<usize> {
        Some(1)
    }
    fn forecast_rows_needed(&self, horizon: usize) -> usize {
        horizon + 1
    }
    fn step(&self, x: &mut f64, u: &[f64], k: usize, w: &Forecast) {
        // Indexes row k + 1: past a forecast's end this would panic.
        *x += 0.5 * u[0] + 0.5 * (w.row(k)[0] + w.row(k + 1)[0]);
    }
}

#[test]
fn a_model_reading_ahead_gets_a_typed_error_not_a_panic() {
    // Through a reference and the fault wrappers, which forward the count.
    let slowed = sampo_core::faults::Slowed::new(&ReadsAhead, Default::default()).unwrap();
    let nan = sampo_core::faults::NanModel::new(
        &ReadsAhead,
        sampo_core::faults::NanSettings {
            probability: 0.0,
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(
        Dynamics::forecast_rows_needed(&&ReadsAhead, HORIZON),
        HORIZON + 1
    );
    assert_eq!(slowed.forecast_rows_needed(HORIZON), HORIZON + 1);
    assert_eq!(nan.forecast_rows_needed(HORIZON), HORIZON + 1);
    assert_eq!(
        Integrator { dt: 0.5 }.forecast_rows_needed(HORIZON),
        HORIZON
    );

    let mut c = build(
        nan,
        tracking(vec![0.0], HORIZON),
        box_of(1),
        gaussian(HORIZON),
        seeded(),
    )
    .unwrap();
    // The horizon's rows are one short of what the last step reads.
    let report = c.step(&1.0, &Forecast::zeros(HORIZON, 1));
    assert_eq!(report.outcome.status, Status::InvalidInput);
    assert_eq!(
        report.error,
        Some(&Error::ForecastTooShort {
            rows: HORIZON,
            needed: HORIZON + 1,
        })
    );
    assert_eq!(report.input, &[0.0], "the neutral input");
    assert_eq!(c.control_step(), 0);
    let report = c.step(&1.0, &Forecast::zeros(HORIZON + 1, 1));
    assert_eq!(report.error, None);
    assert!(report.input[0].is_finite());
}

#[test]
fn problem_mut_changes_are_checked_at_the_next_step() {
    let mut c = controller();
    c.step(&1.0, &Forecast::none());
    let multipliers = c.dual().multipliers().to_vec();
    // Rate limits double the number of constraint components.
    let bounds = InputBounds::uniform(1, -1.0, 1.0).unwrap();
    c.problem_mut().constraint = BoxRate::with_rate(bounds, vec![0.3]).unwrap();
    let report = c.step(&1.0, &Forecast::none());
    assert_eq!(report.outcome.status, Status::InvalidInput);
    assert_eq!(
        report.error,
        Some(&Error::DimensionMismatch {
            field: "constraint components",
            expected: 2 * HORIZON,
            found: 4 * HORIZON,
        })
    );
    assert_eq!(c.dual().multipliers(), multipliers.as_slice());
    c.problem_mut().constraint = box_of(1);
    assert_eq!(c.step(&1.0, &Forecast::none()).error, None);
    c.problem_mut().cost = tracking(vec![0.0], HORIZON + 1);
    let report = c.step(&1.0, &Forecast::none());
    assert!(matches!(
        report.error,
        Some(Error::DimensionMismatch {
            field: "cost horizon",
            ..
        })
    ));
}

#[test]
fn policy_mut_changes_are_checked_at_the_next_step() {
    let mut c = controller();
    *c.policy_mut() = gaussian(HORIZON + 1);
    let report = c.step(&1.0, &Forecast::none());
    assert_eq!(report.outcome.status, Status::InvalidInput);
    assert!(matches!(
        report.error,
        Some(Error::DimensionMismatch {
            field: "policy horizon",
            ..
        })
    ));
    assert!(report.input.iter().all(|u| u.is_finite()));
}

#[test]
fn phi_beyond_the_underflow_limit_is_rejected() {
    let limit = max_phi();
    // The best weight at the limit is still a normal number; just past it, it is not.
    let best_weight = |phi: f64| {
        let w = SigmoidRankElites { alpha: 1.0, phi };
        let mut weights = [0.0; 2];
        w.weights(&[0.0, 1.0], 2, &mut weights);
        weights[0]
    };
    assert!(best_weight(limit) >= f64::MIN_POSITIVE);
    assert!(best_weight(f64::from_bits(limit.to_bits() + 1)) < f64::MIN_POSITIVE);
    assert!(
        SigmoidRankElites {
            alpha: 0.4,
            phi: limit
        }
        .validate(50)
        .is_ok()
    );
    for phi in [f64::from_bits(limit.to_bits() + 1), 750.0, 800.0, 1e6] {
        assert_eq!(
            SigmoidRankElites { alpha: 0.4, phi }.validate(50),
            Err(sampo_core::InvalidSetting::new(
                "phi",
                phi,
                "must be finite, >= 0 and <= ln(1 / f64::MIN_POSITIVE - 1) (~708.4)"
            )
            .into()),
            "phi = {phi}"
        );
    }
}

#[test]
fn exponential_weights_are_shifted_by_the_best_cost() {
    // Huge costs and extreme temperatures: the best weight is exactly 1, every weight finite.
    let costs = [1e300, 1e300, 1.5e300, f64::MAX];
    for lambda in [f64::MIN_POSITIVE, 1e-300, 1.0, 1e300, f64::MAX] {
        let mut weights = [f64::NAN; 4];
        Exponential { lambda }.weights(&costs, 4, &mut weights);
        assert_eq!(weights[0], 1.0, "lambda = {lambda}");
        assert_eq!(weights[1], 1.0, "lambda = {lambda}");
        assert!(
            weights
                .iter()
                .all(|w| w.is_finite() && (0.0..=1.0).contains(w)),
            "lambda = {lambda}: {weights:?}"
        );
    }
    let negative = [-1e308, 0.0, 1e308];
    let mut weights = [f64::NAN; 3];
    Exponential { lambda: 1.0 }.weights(&negative, 3, &mut weights);
    assert_eq!(weights, [1.0, 0.0, 0.0]);
}

/// One recorded shift: the mean before, the tail value (`None` = repeat last), the mean after.
type Shift = (Vec<f64>, Option<Vec<f64>>, Vec<f64>);

/// A [`FullGaussian`] that records every warm-start shift the controller asks for.
#[derive(Clone, Debug)]
struct Recording {
    inner: FullGaussian,
    shifts: Vec<Shift>,
}

impl Policy for Recording {
    fn horizon(&self) -> usize {
        self.inner.horizon()
    }
    fn control_dim(&self) -> usize {
        self.inner.control_dim()
    }
    fn mean(&self) -> &[f64] {
        self.inner.mean()
    }
    fn mean_mut(&mut self) -> &mut [f64] {
        self.inner.mean_mut()
    }
    fn sample(&self, rng: &mut SampleRng, out: &mut [f64]) {
        self.inner.sample(rng, out);
    }
    fn fit(&mut self, samples: &[f64], weights: &[f64]) -> FitReport {
        self.inner.fit(samples, weights)
    }
    fn shift(&mut self, tail: TailFill<'_>) {
        let before = self.inner.mean().to_vec();
        let value = match tail {
            TailFill::RepeatLast => None,
            TailFill::Value(v) => Some(v.to_vec()),
        };
        self.inner.shift(tail);
        self.shifts
            .push((before, value, self.inner.mean().to_vec()));
    }
    fn reset_covariance(&mut self) {
        self.inner.reset_covariance();
    }
    fn reset(&mut self) {
        self.inner.reset();
    }
}

#[test]
fn the_controller_warm_starts_with_the_configured_tail() {
    let u_ref = 0.25;
    for (tail, expected_tail) in [
        (WarmStartTail::RepeatLast, None),
        (WarmStartTail::Neutral, Some(vec![0.0])),
        (WarmStartTail::Reference, Some(vec![u_ref])),
    ] {
        let settings = ControllerSettings {
            tail,
            covariance_reset: CovarianceReset::Keep,
            ..seeded()
        };
        let policy = Recording {
            inner: gaussian(HORIZON),
            shifts: Vec::new(),
        };
        let mut c = build(
            Integrator { dt: 0.5 },
            tracking(vec![u_ref], HORIZON),
            box_of(1),
            policy,
            settings,
        )
        .unwrap();
        let mut x = 2.0;
        let mut means = Vec::new();
        for _ in 0..3 {
            let u = c.step(&x, &Forecast::none()).input[0];
            means.push(c.policy().mean().to_vec());
            x += 0.5 * u;
        }
        let shifts = &c.policy().shifts;
        assert_eq!(
            shifts.len(),
            2,
            "{tail:?}: one shift per step after the first"
        );
        for (step, (before, value, after)) in shifts.iter().enumerate() {
            assert_eq!(
                before, &means[step],
                "{tail:?}: shifts the last step's mean"
            );
            assert_eq!(value, &expected_tail, "{tail:?}");
            assert_eq!(&after[..HORIZON - 1], &before[1..], "{tail:?}");
            let last = expected_tail.as_ref().map_or(before[HORIZON - 1], |v| v[0]);
            assert_eq!(after[HORIZON - 1], last, "{tail:?}");
        }
    }
}

#[test]
fn workspace_constraint_values_reject_a_wrong_component_count() {
    let mut c = controller();
    c.step(&1.0, &Forecast::none());
    let n_c = c.problem().constraint.components(HORIZON);
    let samples = McEmSettings::default().samples;
    let values = c.workspace().constraint_values(n_c).unwrap();
    assert_eq!(values.len(), samples * n_c);
    assert_eq!(c.workspace().constraint_values(n_c + 1), None);
    assert_eq!(c.workspace().constraint_values(usize::MAX), None);
}
