//! Plugins a user writes: a policy of their own in a few dozen lines, lent (`&mut P`) or boxed
//! (`Box<dyn Policy>`); a weighting with a rule of its own; random draws without `rand`.

use sampo_core::{
    BoxRate, ControllerSettings, Error, FitReport, Forecast, InputBounds, Policy, Problem,
    QuadraticTracking, RecedingHorizon, SafetyNet, SampleRng, SigmoidRankElites, Status, Weighting,
};

use super::common::{Integrator, SEED};

/// AR(1) noise along the horizon around a refitted mean: `e_k = rho e_{k-1} + sqrt(1 - rho^2)
/// sigma z_k`. Its spread is fixed, so the provided warm start and resets do the rest.
struct Ar1 {
    mean: Vec<f64>,
    rho: f64,
    sigma: f64,
}

impl Policy for Ar1 {
    fn control_dim(&self) -> usize {
        1
    }
    fn mean(&self) -> &[f64] {
        &self.mean
    }
    fn mean_mut(&mut self) -> &mut [f64] {
        &mut self.mean
    }
    fn sample(&self, rng: &mut SampleRng, out: &mut [f64]) {
        let innovation = (1.0 - self.rho * self.rho).sqrt() * self.sigma;
        let mut e = 0.0;
        for (o, m) in out.iter_mut().zip(&self.mean) {
            e = self.rho * e + innovation * rng.standard_normal();
            *o = m + e;
        }
    }
    fn fit(&mut self, samples: &[f64], weights: &[f64]) -> FitReport {
        let total: f64 = weights.iter().sum();
        if total > 0.0 {
            self.mean.fill(0.0);
            for (row, w) in samples.chunks_exact(self.mean.len()).zip(weights) {
                for (m, u) in self.mean.iter_mut().zip(row) {
                    *m += w / total * u;
                }
            }
        }
        FitReport {
            effective_samples: sampo_core::policy::effective_samples(weights),
            ..FitReport::default()
        }
    }
    fn reset(&mut self) {
        self.mean.fill(0.0);
    }
}

const HORIZON: usize = 5;

fn ar1() -> Ar1 {
    Ar1 {
        mean: vec![0.0; HORIZON],
        rho: 0.7,
        sigma: 0.6,
    }
}

type Tracking = QuadraticTracking<fn(&f64, &mut [f64])>;

fn y(x: &f64, out: &mut [f64]) {
    out[0] = *x;
}

/// Drives the integrator from 2 to 0 under `|u| <= 1` with `policy`; returns the inputs applied
/// and the largest `|x|` over the last 10 of 30 steps (the policy's fixed spread keeps the
/// mean jittering about 0 by about 0.1).
fn regulate<P: Policy, W: Weighting>(policy: P, weighting: W) -> Result<(Vec<f64>, f64), Error> {
    let cost: Tracking = QuadraticTracking::new(
        y as fn(&f64, &mut [f64]),
        vec![1.0],
        vec![0.01],
        vec![0.0],
        HORIZON,
    )?;
    let bounds = InputBounds::uniform(1, -1.0, 1.0)?;
    let mut settings = ControllerSettings::default();
    settings.optimizer.seed = SEED;
    let mut controller = RecedingHorizon::new(
        Problem {
            dynamics: Integrator { dt: 0.5 },
            cost,
            constraint: BoxRate::new(bounds.clone()),
        },
        policy,
        weighting,
        SafetyNet::new(bounds, vec![0.0])?,
        settings,
    )?;
    let (mut x, mut inputs, mut late) = (2.0_f64, Vec::new(), 0.0_f64);
    for step in 0..30 {
        let report = controller.step(&x, &Forecast::none());
        assert_eq!(report.outcome.status, Status::MaxIterations);
        let u = report.input[0];
        assert!((-1.0..=1.0).contains(&u), "u = {u}");
        inputs.push(u);
        x += 0.5 * u;
        if step >= 20 {
            late = late.max(x.abs());
        }
    }
    Ok((inputs, late))
}

#[test]
fn a_policy_of_your_own_runs_in_the_controller() {
    let (inputs, x) = regulate(ar1(), SigmoidRankElites::default()).unwrap();
    assert!(x < 0.25, "late |x| up to {x}");
    // It pushes hard first: the bound is the best input from x = 2 with dt = 0.5.
    assert!(inputs[0] < -0.5, "first input {}", inputs[0]);
}

#[test]
fn lent_and_boxed_policies_give_the_same_inputs() {
    let (owned, _) = regulate(ar1(), SigmoidRankElites::default()).unwrap();
    let mut policy = ar1();
    let (lent, _) = regulate(&mut policy, SigmoidRankElites::default()).unwrap();
    // The lent policy was updated in place: its mean is the last step's.
    assert_eq!(policy.mean().len(), HORIZON);
    let boxed: Box<dyn Policy> = Box::new(ar1());
    let (boxed, _) = regulate(boxed, SigmoidRankElites::default()).unwrap();
    let bits = |v: &[f64]| v.iter().map(|u| u.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&owned), bits(&lent));
    assert_eq!(bits(&owned), bits(&boxed));
}

/// A weighting with a rule of its own: it wants an even number of samples.
#[derive(Debug)]
struct Pairs;

#[derive(Debug, thiserror::Error, PartialEq)]
#[error("samples must be even, got {0}")]
struct OddSamples(usize);

impl Weighting for Pairs {
    fn validate(&self, samples: usize) -> sampo_core::Result<()> {
        if samples % 2 == 1 {
            return Err(Error::plugin("Pairs", OddSamples(samples)));
        }
        Ok(())
    }
    fn weights(&self, sorted_costs: &[f64], _total_samples: usize, weights: &mut [f64]) {
        // The better half, equally weighted.
        let half = sorted_costs.len().div_ceil(2);
        for (i, w) in weights.iter_mut().enumerate() {
            *w = if i < half { 1.0 } else { 0.0 };
        }
    }
}

#[test]
fn a_plugin_rejects_its_settings_with_its_own_error() {
    let (_, x) = regulate(ar1(), Pairs).unwrap();
    assert!(x < 0.25, "late |x| up to {x}");

    let mut settings = ControllerSettings::default();
    settings.optimizer.samples = 51;
    let error = sampo_core::McEm::new(settings.optimizer, Pairs).unwrap_err();
    assert_eq!(error.to_string(), "Pairs: samples must be even, got 51");
    let Error::Plugin { plugin, error: own } = &error else {
        panic!("not a plugin error: {error:?}");
    };
    assert_eq!(*plugin, "Pairs");
    assert_eq!(own.downcast_ref::<OddSamples>(), Some(&OddSamples(51)));
    // Errors stay `Clone + PartialEq`; a message works too.
    assert_eq!(error.clone(), error);
    assert_ne!(error, Error::plugin("Pairs", "another rule"));
}

#[test]
fn sample_rng_draws_without_rand() {
    let mut plain = SampleRng::from_seed_u64(11);
    let mut through_rand = plain.clone();
    for _ in 0..100 {
        let bits = plain.next_u64();
        assert_eq!(bits, sampo_core::rand::RngCore::next_u64(&mut through_rand));
    }
    let uniforms: Vec<f64> = (0..10_000).map(|_| plain.uniform()).collect();
    assert!(uniforms.iter().all(|u| (0.0..1.0).contains(u)));
    let mean = uniforms.iter().sum::<f64>() / uniforms.len() as f64;
    assert!((mean - 0.5).abs() < 0.01, "mean {mean}");
}
