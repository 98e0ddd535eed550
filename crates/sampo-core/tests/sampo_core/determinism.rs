//! (e) Results are bit-identical for 1, 2 and 4 rayon threads and for the sequential path.

use sampo_core::{
    BoxRate, ControllerSettings, DiagonalGaussian, Dynamics, Exponential, Forecast, FullGaussian,
    GaussianSettings, InputBounds, McEmSettings, Policy, Problem, QuadraticTracking,
    RecedingHorizon, SafetyNet, SigmoidRankElites, UniformElites, Weighting,
};

use super::common::{Linear, SEED, on_threads};

const HORIZON: usize = 5;

/// Bits of every applied input, best cost and multiplier over a short closed loop.
fn closed_loop_bits<P: Policy, W: Weighting>(
    policy: P,
    weighting: W,
    batch_size: usize,
    seed: u64,
) -> Vec<u64> {
    let sys = Linear {
        n: 2,
        m: 1,
        a: vec![1.0, 0.1, -0.2, 0.95],
        b: vec![0.0, 0.1],
    };
    let bounds = InputBounds::uniform(1, -1.5, 1.5).unwrap();
    let cost = QuadraticTracking::new(
        |x: &Vec<f64>, y: &mut [f64]| y[0] = x[0],
        vec![1.0],
        vec![0.05],
        vec![0.0],
        HORIZON,
    )
    .unwrap();
    let settings = ControllerSettings {
        optimizer: McEmSettings {
            samples: 300,
            seed,
            batch_size,
            ..McEmSettings::default()
        },
        ..ControllerSettings::default()
    };
    let mut controller = RecedingHorizon::new(
        Problem {
            dynamics: sys.clone(),
            cost,
            constraint: BoxRate::with_rate(bounds.clone(), vec![0.4]).unwrap(),
        },
        policy,
        weighting,
        SafetyNet::new(bounds, vec![0.0]).unwrap(),
        settings,
    )
    .unwrap();
    let mut x = vec![2.0, 0.0];
    let mut bits = Vec::new();
    let forecast = Forecast::none();
    for _ in 0..6 {
        let report = controller.step(&x, &forecast);
        bits.push(report.input[0].to_bits());
        bits.push(report.outcome.best_cost.to_bits());
        bits.push(report.outcome.mean_cost.to_bits());
        bits.extend(report.multipliers.iter().map(|m| m.to_bits()));
        let u = report.input[0];
        sys.step(&mut x, &[u], 0, &forecast);
    }
    bits.extend(controller.policy().mean().iter().map(|m| m.to_bits()));
    bits
}

fn runs_for(threads: usize) -> Vec<Vec<u64>> {
    let gaussian = || GaussianSettings {
        horizon: HORIZON,
        ..GaussianSettings::default()
    };
    let body = || {
        [7, 300]
            .into_iter()
            .flat_map(|batch| {
                [
                    closed_loop_bits(
                        FullGaussian::new(gaussian()).unwrap(),
                        SigmoidRankElites::default(),
                        batch,
                        SEED,
                    ),
                    closed_loop_bits(
                        DiagonalGaussian::new(gaussian()).unwrap(),
                        UniformElites::default(),
                        batch,
                        SEED,
                    ),
                    closed_loop_bits(
                        FullGaussian::new(gaussian()).unwrap(),
                        Exponential { lambda: 0.1 },
                        batch,
                        SEED,
                    ),
                ]
            })
            .collect()
    };
    on_threads(threads, body)
}

#[test]
fn bit_identical_for_any_thread_count_and_batch_size() {
    let reference = runs_for(1);
    // Batches of 7 samples (the parallel path) and one batch of 300 (the sequential path, the
    // same code that runs without the `parallel` feature) agree bit for bit.
    for w in 0..3 {
        assert_eq!(
            reference[w],
            reference[w + 3],
            "weighting {w}: batch size changed the result"
        );
    }
    for threads in [2, 4] {
        assert_eq!(
            runs_for(threads),
            reference,
            "{threads} threads changed the result"
        );
    }
}

#[test]
fn the_seed_selects_the_streams() {
    let gaussian = GaussianSettings {
        horizon: HORIZON,
        ..GaussianSettings::default()
    };
    let run = |seed| {
        closed_loop_bits(
            FullGaussian::new(gaussian.clone()).unwrap(),
            SigmoidRankElites::default(),
            64,
            seed,
        )
    };
    assert_eq!(run(SEED), run(SEED), "the same seed must reproduce");
    assert_ne!(
        run(SEED),
        run(SEED + 1),
        "another seed must draw other samples"
    );
}
