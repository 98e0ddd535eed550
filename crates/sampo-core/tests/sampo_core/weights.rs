//! (c) The weight formulas, the H factor and the covariance update against hand-computed values.

use approx::assert_abs_diff_eq;
use sampo_core::policy::h_factor;
use sampo_core::weighting::elite_count;
use sampo_core::{
    DiagonalGaussian, Exponential, FullGaussian, GaussianSettings, Policy, SigmoidRankElites,
    StreamKey, TailFill, UniformElites, Weighting,
};

#[test]
fn sigmoid_rank_weights_follow_eq_7_with_ranks_from_one() {
    let w = SigmoidRankElites {
        alpha: 0.4,
        phi: 0.02,
    };
    let costs = [0.1, 0.5, 0.7, 2.0, 9.0];
    let mut out = [f64::NAN; 5];
    w.weights(&costs, 5, &mut out);
    // ceil(0.4 * 5) = 2 elites; c = 1 / (1 + e^(0.02 S)) with S = 1, 2.
    assert_abs_diff_eq!(out[0], 0.4950001666600003, epsilon = 1e-15);
    assert_abs_diff_eq!(out[1], 0.4900013331200346, epsilon = 1e-15);
    assert_eq!(&out[2..], &[0.0, 0.0, 0.0]);
}

#[test]
fn sigmoid_elites_shrink_to_the_valid_samples() {
    let w = SigmoidRankElites {
        alpha: 1.0,
        phi: 0.02,
    };
    let mut out = [f64::NAN; 3];
    // 10 samples were drawn but only 3 had a finite cost: all 3 are elites.
    w.weights(&[1.0, 2.0, 3.0], 10, &mut out);
    assert_abs_diff_eq!(out[2], 0.4850044983805899, epsilon = 1e-15);
}

#[test]
fn elite_count_rounds_up() {
    assert_eq!(elite_count(0.4, 50), 20);
    assert_eq!(elite_count(0.25, 10), 3);
    assert_eq!(elite_count(0.3, 10), 3);
    assert_eq!(elite_count(1.0, 7), 7);
}

#[test]
fn uniform_elites_weigh_the_best_equally() {
    let w = UniformElites { alpha: 0.5 };
    let mut out = [f64::NAN; 4];
    w.weights(&[0.0, 1.0, 2.0, 3.0], 4, &mut out);
    assert_eq!(out, [1.0, 1.0, 0.0, 0.0]);
}

#[test]
fn exponential_weights_are_relative_to_the_best_cost() {
    let w = Exponential { lambda: 2.0 };
    let mut out = [f64::NAN; 3];
    w.weights(&[1.0, 2.0, 4.0], 3, &mut out);
    assert_abs_diff_eq!(out[0], 1.0, epsilon = 1e-15);
    assert_abs_diff_eq!(out[1], 0.6065306597126334, epsilon = 1e-15);
    assert_abs_diff_eq!(out[2], 0.22313016014842982, epsilon = 1e-15);
    // Huge costs do not overflow.
    let mut out = [f64::NAN; 2];
    w.weights(&[1e300, 1e300], 2, &mut out);
    assert_eq!(out, [1.0, 1.0]);
}

#[test]
fn h_factor_matches_eq_9() {
    // Weights (1, 1, 2): H = 4 / (16 - 6).
    assert_abs_diff_eq!(h_factor(4.0, 6.0).unwrap(), 0.4, epsilon = 1e-15);
    // Equal weights give the unbiased 1 / (M - 1).
    assert_abs_diff_eq!(h_factor(5.0, 5.0).unwrap(), 0.25, epsilon = 1e-15);
    // A single effective sample: undefined.
    assert!(h_factor(2.0, 4.0).is_none());
}

fn two_input_settings() -> GaussianSettings {
    GaussianSettings {
        horizon: 1,
        initial_mean: vec![0.0, 0.0],
        initial_variance: vec![1.0, 1.0],
        min_variance: 1e-9,
    }
}

// Samples (1, 0), (0, 1), (2, 2) with weights (1, 1, 2): mean (1.25, 1.25),
// sum c d d^T = [[2.75, 1.75], [1.75, 2.75]], H = 0.4, covariance [[1.1, 0.7], [0.7, 1.1]].
const SAMPLES: [f64; 6] = [1.0, 0.0, 0.0, 1.0, 2.0, 2.0];
const WEIGHTS: [f64; 3] = [1.0, 1.0, 2.0];

#[test]
fn full_gaussian_fit_matches_hand_computation() {
    let mut p = FullGaussian::new(two_input_settings()).unwrap();
    let report = p.fit(&SAMPLES, &WEIGHTS);
    assert_abs_diff_eq!(p.mean()[0], 1.25, epsilon = 1e-14);
    assert_abs_diff_eq!(p.mean()[1], 1.25, epsilon = 1e-14);
    let c = p.covariance();
    for (got, want) in c.iter().zip([1.1, 0.7, 0.7, 1.1]) {
        assert_abs_diff_eq!(*got, want, epsilon = 1e-14);
    }
    assert_abs_diff_eq!(report.h_factor, 0.4, epsilon = 1e-15);
    assert_abs_diff_eq!(report.effective_samples, 16.0 / 6.0, epsilon = 1e-14);
    assert_eq!(report.cholesky_failures, 0);
    assert!(!report.degenerate);
    // L L^T reproduces the covariance.
    let l = p.cholesky();
    assert_abs_diff_eq!(l[0] * l[0], 1.1, epsilon = 1e-14);
    assert_abs_diff_eq!(l[2] * l[0], 0.7, epsilon = 1e-14);
    assert_abs_diff_eq!(l[2] * l[2] + l[3] * l[3], 1.1, epsilon = 1e-14);
}

#[test]
fn diagonal_gaussian_fit_matches_hand_computation() {
    let mut p = DiagonalGaussian::new(two_input_settings()).unwrap();
    p.fit(&SAMPLES, &WEIGHTS);
    assert_abs_diff_eq!(p.mean()[0], 1.25, epsilon = 1e-14);
    assert_abs_diff_eq!(p.variance()[0], 1.1, epsilon = 1e-14);
    assert_abs_diff_eq!(p.variance()[1], 1.1, epsilon = 1e-14);
}

#[test]
fn one_positive_weight_moves_the_mean_and_keeps_the_covariance() {
    let mut p = FullGaussian::new(two_input_settings()).unwrap();
    let report = p.fit(&SAMPLES, &[0.0, 0.0, 3.0]);
    assert!(report.degenerate);
    assert_eq!(p.mean(), &[2.0, 2.0]);
    assert_eq!(p.covariance(), &[1.0, 0.0, 0.0, 1.0]);
    // No positive weight at all: nothing changes.
    let report = p.fit(&SAMPLES, &[0.0, 0.0, 0.0]);
    assert!(report.degenerate);
    assert_eq!(p.mean(), &[2.0, 2.0]);
}

#[test]
fn identical_samples_are_floored_to_a_positive_definite_covariance() {
    let mut p = FullGaussian::new(two_input_settings()).unwrap();
    p.fit(&[1.0, 1.0, 1.0, 1.0, 1.0, 1.0], &[1.0, 1.0, 1.0]);
    let c = p.covariance();
    assert!(c[0] > 0.0 && c[3] > 0.0);
    assert!(p.cholesky().iter().all(|v| v.is_finite()));
}

#[test]
fn an_indefinite_covariance_is_repaired_and_counted() {
    let mut p = FullGaussian::new(two_input_settings()).unwrap();
    p.set_covariance(&[1.0, 2.0, 2.0, 1.0]).unwrap();
    assert!(p.cholesky_failures() > 0);
    let l = p.cholesky();
    assert!(l.iter().all(|v| v.is_finite()) && l[0] > 0.0 && l[3] > 0.0);
    let mut x = [0.0; 2];
    p.sample(
        &mut StreamKey {
            seed: 1,
            control_step: 0,
            iteration: 0,
            sample: 0,
        }
        .rng(),
        &mut x,
    );
    assert!(x.iter().all(|v| v.is_finite()));
}

#[test]
fn full_gaussian_samples_have_the_fitted_covariance() {
    let mut p = FullGaussian::new(two_input_settings()).unwrap();
    p.set_covariance(&[1.1, 0.7, 0.7, 1.1]).unwrap();
    p.set_mean(&[3.0, -1.0]);
    let n = 40_000;
    let (mut sx, mut sy, mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0, 0.0, 0.0);
    let mut x = [0.0; 2];
    for s in 0..n {
        p.sample(
            &mut StreamKey {
                seed: 7,
                control_step: 0,
                iteration: 0,
                sample: s,
            }
            .rng(),
            &mut x,
        );
        sx += x[0];
        sy += x[1];
        sxx += x[0] * x[0];
        sxy += x[0] * x[1];
        syy += x[1] * x[1];
    }
    let nf = n as f64;
    let (mx, my) = (sx / nf, sy / nf);
    // Standard errors are about 0.005 (mean) and 0.008 (covariance): 5 sigma tolerances.
    assert_abs_diff_eq!(mx, 3.0, epsilon = 0.03);
    assert_abs_diff_eq!(my, -1.0, epsilon = 0.03);
    assert_abs_diff_eq!(sxx / nf - mx * mx, 1.1, epsilon = 0.04);
    assert_abs_diff_eq!(sxy / nf - mx * my, 0.7, epsilon = 0.04);
    assert_abs_diff_eq!(syy / nf - my * my, 1.1, epsilon = 0.04);
}

#[test]
fn shift_moves_the_mean_and_fills_the_tail() {
    let settings = GaussianSettings {
        horizon: 3,
        initial_mean: vec![0.0],
        initial_variance: vec![2.0],
        min_variance: 1e-9,
    };
    for mut p in [
        Box::new(FullGaussian::new(settings.clone()).unwrap()) as Box<dyn Policy>,
        Box::new(DiagonalGaussian::new(settings.clone()).unwrap()),
    ] {
        p.set_mean(&[1.0, 2.0, 3.0]);
        p.shift(TailFill::RepeatLast);
        assert_eq!(p.mean(), &[2.0, 3.0, 3.0]);
        p.shift(TailFill::Value(&[9.0]));
        assert_eq!(p.mean(), &[3.0, 3.0, 9.0]);
        p.reset();
        assert_eq!(p.mean(), &[0.0, 0.0, 0.0]);
    }
}

#[test]
fn full_gaussian_shift_moves_the_covariance_blocks() {
    let settings = GaussianSettings {
        horizon: 2,
        initial_mean: vec![0.0],
        initial_variance: vec![2.0],
        min_variance: 1e-9,
    };
    let mut p = FullGaussian::new(settings).unwrap();
    p.set_covariance(&[1.0, 0.5, 0.5, 3.0]).unwrap();
    p.shift(TailFill::RepeatLast);
    assert_eq!(p.covariance(), &[3.0, 0.0, 0.0, 2.0]);
    p.reset_covariance();
    assert_eq!(p.covariance(), &[2.0, 0.0, 0.0, 2.0]);
}

#[test]
fn streams_are_reproducible_and_distinct() {
    let key = StreamKey {
        seed: 3,
        control_step: 4,
        iteration: 1,
        sample: 9,
    };
    assert_eq!(key.rng().next_u64(), key.rng().next_u64());
    let others = [
        StreamKey { seed: 4, ..key },
        StreamKey {
            control_step: 5,
            ..key
        },
        StreamKey {
            iteration: 2,
            ..key
        },
        StreamKey { sample: 10, ..key },
    ];
    for other in others {
        assert_ne!(key.rng().next_u64(), other.rng().next_u64());
    }
}

#[test]
fn elite_weightings_only_need_the_elites_ranked() {
    assert_eq!(
        SigmoidRankElites {
            alpha: 0.4,
            phi: 0.02
        }
        .sorted_prefix(50, 50),
        20
    );
    assert_eq!(
        SigmoidRankElites {
            alpha: 0.4,
            phi: 0.02
        }
        .sorted_prefix(7, 50),
        7
    );
    assert_eq!(UniformElites { alpha: 0.1 }.sorted_prefix(50, 50), 5);
    assert_eq!(Exponential { lambda: 1.0 }.sorted_prefix(50, 50), 1);
}

#[test]
fn full_gaussian_fast_reset_and_shift_mean_match_the_general_path() {
    let settings = GaussianSettings {
        horizon: 4,
        initial_mean: vec![1.0, -2.0],
        initial_variance: vec![0.5, 3.0],
        ..GaussianSettings::default()
    };
    let mut fast = FullGaussian::new(settings.clone()).unwrap();
    let mut general = FullGaussian::new(settings).unwrap();
    // A non-diagonal fit first, so that the reset has something to undo.
    let samples: Vec<f64> = (0..5 * 8).map(|i| ((i * 37) % 11) as f64 * 0.3).collect();
    let weights = [0.5, 1.0, 0.25, 0.75, 0.1];
    fast.fit(&samples, &weights);
    general.fit(&samples, &weights);

    fast.shift_mean(TailFill::RepeatLast);
    fast.reset_covariance();
    general.shift(TailFill::RepeatLast);
    let d = general.mean().len();
    let mut diagonal = vec![0.0; d * d];
    for i in 0..d {
        diagonal[i * d + i] = [0.5, 3.0][i % 2];
    }
    // The general path: symmetrise, floor and factorise through `set_covariance`.
    general.set_covariance(&diagonal).unwrap();
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(fast.mean()), bits(general.mean()));
    assert_eq!(bits(fast.covariance()), bits(general.covariance()));
    assert_eq!(bits(fast.cholesky()), bits(general.cholesky()));
    // Same draws from the same stream.
    let (mut a, mut b) = (vec![0.0; d], vec![0.0; d]);
    fast.sample(&mut sampo_core::SampleRng::from_seed_u64(5), &mut a);
    general.sample(&mut sampo_core::SampleRng::from_seed_u64(5), &mut b);
    assert_eq!(bits(&a), bits(&b));
}

#[test]
fn full_gaussian_samples_are_mean_plus_cholesky_times_normals_for_every_size() {
    // Sizes up to 12 run unrolled code, larger ones a loop: both must be `mean + L z`, with each
    // row summed from the left.
    for horizon in [1, 5, 6, 12, 13, 20] {
        let mut p = FullGaussian::new(GaussianSettings {
            horizon,
            initial_mean: vec![0.5],
            initial_variance: vec![2.0],
            ..GaussianSettings::default()
        })
        .unwrap();
        let d = horizon;
        let samples: Vec<f64> = (0..30 * d).map(|i| ((i * 53) % 17) as f64 * 0.1).collect();
        let weights: Vec<f64> = (0..30).map(|m| 1.0 + (m % 4) as f64).collect();
        p.fit(&samples, &weights);
        let l = p.cholesky().to_vec();
        let mut z_rng = sampo_core::SampleRng::from_seed_u64(horizon as u64);
        let z: Vec<f64> = (0..d).map(|_| z_rng.standard_normal()).collect();
        let mut out = vec![0.0; d];
        p.sample(
            &mut sampo_core::SampleRng::from_seed_u64(horizon as u64),
            &mut out,
        );
        for i in 0..d {
            let mut acc = 0.0;
            for j in 0..=i {
                acc += l[i * d + j] * z[j];
            }
            assert_eq!(
                out[i].to_bits(),
                (p.mean()[i] + acc).to_bits(),
                "d {d}, row {i}"
            );
        }
    }
}

#[test]
fn full_gaussian_fit_matches_a_naive_weighted_covariance_for_every_size() {
    for horizon in [3, 6, 12, 13, 16] {
        let d = horizon;
        let mut p = FullGaussian::new(GaussianSettings {
            horizon,
            ..GaussianSettings::default()
        })
        .unwrap();
        let m = 3 * d;
        let mut rng = sampo_core::SampleRng::from_seed_u64(d as u64);
        let samples: Vec<f64> = (0..m * d).map(|_| rng.standard_normal()).collect();
        // Some zero weights: those samples must not count.
        let weights: Vec<f64> = (0..m).map(|s| (s % 3) as f64 * 0.5).collect();
        let report = p.fit(&samples, &weights);
        assert_eq!(report.cholesky_failures, 0, "d {d}");
        let (sum, sum_sq) = (
            weights.iter().sum::<f64>(),
            weights.iter().map(|w| w * w).sum::<f64>(),
        );
        let h = h_factor(sum, sum_sq).unwrap();
        assert_abs_diff_eq!(report.h_factor, h, epsilon = 1e-15);
        let mean: Vec<f64> = (0..d)
            .map(|i| (0..m).map(|s| weights[s] * samples[s * d + i]).sum::<f64>() / sum)
            .collect();
        for i in 0..d {
            assert_abs_diff_eq!(p.mean()[i], mean[i], epsilon = 1e-12);
            for j in 0..d {
                let c: f64 = (0..m)
                    .map(|s| {
                        weights[s] * (samples[s * d + i] - mean[i]) * (samples[s * d + j] - mean[j])
                    })
                    .sum();
                assert_abs_diff_eq!(p.covariance()[i * d + j], h * c, epsilon = 1e-12);
            }
        }
    }
}
