//! The adaptive compensation in an online loop: it tracks a parameter change mid-run, does not
//! drift when the errors are noise, resets on a change of condition and can be switched off.

use sampo_core::compensation::{
    AdaptiveSettings, Bias, Compensated, InputAffine, ObserveStatus, PaperMode, PaperSettings,
};
use sampo_core::learned::{LinearModel, NarxDynamics};
use sampo_core::{Dynamics, Forecast};

use super::common::{MAIN, NOISE, Plant, ResidualData, main_model, rms, rng, training_grid};

/// One-step prediction errors over a run of `len` steps under random inputs, feeding each
/// observed step to the wrapper: `(errors without compensation, errors with it)`.
fn online_run(
    model: &NarxDynamics<LinearModel>,
    wrapped: &mut Compensated<&NarxDynamics<LinearModel>, InputAffine>,
    plant_at: impl Fn(usize) -> Plant,
    len: usize,
) -> (Vec<f64>, Vec<f64>) {
    use rand::Rng;
    let mut r = rng(5);
    let (mut plain, mut compensated) = (Vec::new(), Vec::new());
    let mut y = 0.0;
    for t in 0..len {
        let u = r.random_range(-2.0..=2.0);
        let state = model.constant_state(y, &[0.0], &[]).unwrap();
        let mut a = state.clone();
        let mut b = state.clone();
        model.step(&mut a, &[u], 0, &Forecast::none());
        wrapped.step(&mut b, &[u], 0, &Forecast::none());
        let next = plant_at(t).next(y, u) + NOISE * r.standard_normal();
        plain.push(a.output() - next);
        compensated.push(b.output() - next);
        let status = wrapped
            .observe(&state, &[u], &Forecast::none(), next)
            .unwrap();
        assert_ne!(status, ObserveStatus::NonFinite);
        y = next;
    }
    (plain, compensated)
}

/// Bias and input, scaled to the input range [-2, 2].
fn input_features() -> InputAffine {
    InputAffine {
        channel: 0,
        center: 0.0,
        scale: 2.0,
    }
}

fn adaptive(
    model: &NarxDynamics<LinearModel>,
) -> Compensated<&NarxDynamics<LinearModel>, InputAffine> {
    Compensated::new(model, 0)
        .unwrap()
        .with_adaptive(AdaptiveSettings::default(), input_features())
        .unwrap()
}

#[test]
fn tracks_a_gain_change_mid_run() {
    let model = main_model();
    let mut wrapped = adaptive(&model);
    wrapped.set_condition(&MAIN.features()).unwrap();
    // The plant's gain rises by 50 % at t = 1000 (same condition, so no reset).
    let changed = |t: usize| Plant {
        gain_factor: if t < 1000 { 1.0 } else { 1.5 },
        ..MAIN
    };
    let (plain, compensated) = online_run(&model, &mut wrapped, changed, 2000);
    let before = (rms(&plain[200..1000]), rms(&compensated[200..1000]));
    let after = (rms(&plain[1100..]), rms(&compensated[1100..]));
    eprintln!(
        "gain change: one-step rmse before {:.4} -> {:.4}, after {:.4} -> {:.4}",
        before.0, before.1, after.0, after.1
    );
    // Before the change the errors are noise: the correction costs little.
    assert!(before.1 < 1.1 * before.0, "before the change: {before:?}");
    // After it the model is off by up to 0.3; the correction takes most of that away.
    assert!(after.1 < 0.35 * after.0, "after the change: {after:?}");
}

#[test]
fn tracks_an_offset_that_appears_mid_run() {
    let model = main_model();
    let mut wrapped = adaptive(&model);
    wrapped.set_condition(&MAIN.features()).unwrap();
    // A bias of 0.05 (ten times the noise) appears at t = 500.
    let biased = |t: usize| Plant {
        offset: if t < 500 { 0.0 } else { 0.05 },
        ..MAIN
    };
    let (plain, compensated) = online_run(&model, &mut wrapped, biased, 1500);
    let after = (rms(&plain[700..]), rms(&compensated[700..]));
    let mean_after = compensated[700..].iter().sum::<f64>() / 800.0;
    eprintln!(
        "offset 0.05: one-step rmse after {:.4} -> {:.4}, mean error {mean_after:.5}",
        after.0, after.1
    );
    // Left: the noise (0.005) and little else.
    assert!(after.1 < 0.2 * after.0, "{after:?}");
    assert!(mean_after.abs() < 0.002, "mean error {mean_after}");
}

#[test]
fn pure_noise_errors_keep_the_correction_near_zero() {
    let model = main_model();
    let mut wrapped = adaptive(&model);
    // The plant is the model itself plus noise: every error is zero-mean noise.
    let sigma = 0.05;
    let mut r = rng(6);
    let mut corrections = Vec::new();
    for _ in 0..20_000 {
        use rand::Rng;
        let y = r.random_range(-1.0..=1.0);
        let u = r.random_range(-2.0..=2.0);
        let state = model.constant_state(y, &[0.0], &[]).unwrap();
        let mut predicted = state.clone();
        model.step(&mut predicted, &[u], 0, &Forecast::none());
        let measured = predicted.output() + sigma * r.standard_normal();
        wrapped
            .observe(&state, &[u], &Forecast::none(), measured)
            .unwrap();
        corrections.push(wrapped.correction(&predicted, &[u], 0));
    }
    let late = &corrections[1000..];
    let mean = late.iter().sum::<f64>() / late.len() as f64;
    let worst = late.iter().fold(0.0f64, |m, c| m.max(c.abs()));
    eprintln!(
        "noise sigma {sigma}: correction rms {:.4} mean {mean:.5} worst {worst:.4}",
        rms(late)
    );
    // Theory: about sigma * sqrt((1 - lambda) / 2) = 0.07 sigma per unit feature.
    assert!(rms(late) < 0.15 * sigma, "rms {}", rms(late));
    assert!(mean.abs() < 0.02 * sigma, "mean {mean}");
    assert!(worst < 0.5 * sigma, "worst {worst}");
}

#[test]
fn a_change_of_condition_resets_and_switching_off_removes_the_correction() {
    let model = main_model();
    let mut wrapped = Compensated::new(&model, 0)
        .unwrap()
        .with_adaptive(AdaptiveSettings::default(), Bias)
        .unwrap();
    assert!(!wrapped.set_condition(&[1.0, 1.0]).unwrap().adaptive_reset);
    let state = model.constant_state(0.0, &[0.0], &[]).unwrap();
    let mut predicted = state.clone();
    model.step(&mut predicted, &[0.5], 0, &Forecast::none());
    // The prior fades as 0.99^t: after 2000 steps it is ~1e-9 of the data.
    for _ in 0..2000 {
        wrapped
            .observe(&state, &[0.5], &Forecast::none(), predicted.output() + 0.2)
            .unwrap();
    }
    assert!((wrapped.correction(&predicted, &[0.5], 0) - 0.2).abs() < 1e-6);
    // Within tolerance (5 % < 10 %): kept.
    assert!(!wrapped.set_condition(&[1.05, 1.0]).unwrap().adaptive_reset);
    wrapped.set_adaptive_enabled(false);
    assert_eq!(wrapped.correction(&predicted, &[0.5], 0), 0.0);
    let mut s = state.clone();
    wrapped.step(&mut s, &[0.5], 0, &Forecast::none());
    assert_eq!(s.output(), predicted.output());
    assert_eq!(
        wrapped
            .observe(&state, &[0.5], &Forecast::none(), 9.0)
            .unwrap(),
        ObserveStatus::Disabled
    );
    wrapped.set_adaptive_enabled(true);
    assert!((wrapped.correction(&predicted, &[0.5], 0) - 0.2).abs() < 1e-6);
    // A real change of condition: reset.
    assert!(wrapped.set_condition(&[1.5, 1.0]).unwrap().adaptive_reset);
    assert_eq!(wrapped.correction(&predicted, &[0.5], 0), 0.0);
    assert_eq!(wrapped.adaptive().unwrap().observations(), 0);
}

#[test]
fn the_adaptive_part_learns_what_the_paper_part_leaves() {
    let model = main_model();
    let data = ResidualData::collect(&model, &training_grid(), 1500);
    let paper = PaperSettings::default().fit(&data.conditions()).unwrap();
    let plant = Plant::at(2.0, 2.0);
    let mut both = Compensated::new(&model, 0)
        .unwrap()
        .with_paper(paper.clone(), PaperMode::Mean, &plant.features())
        .unwrap()
        .with_adaptive(AdaptiveSettings::default(), input_features())
        .unwrap();
    both.set_condition(&plant.features()).unwrap();
    let paper_only = Compensated::new(&model, 0)
        .unwrap()
        .with_paper(paper, PaperMode::Mean, &plant.features())
        .unwrap();
    // A parameter change the paper's model cannot know: the gain rises by 30 %.
    let changed = |_: usize| Plant {
        gain_factor: 1.3,
        ..plant
    };
    // Both runs see the same inputs and noise (the same seeded stream).
    let (plain, with_both) = online_run(&model, &mut both, changed, 1500);
    let (_, with_paper) = online_run(&model, &mut { paper_only }, changed, 1500);
    let tail = |v: &[f64]| rms(&v[300..]);
    eprintln!(
        "(2, 2) with gain +30 %: one-step rmse none {:.4}, paper {:.4}, paper + adaptive {:.4}",
        tail(&plain),
        tail(&with_paper),
        tail(&with_both)
    );
    assert!(tail(&with_paper) < tail(&plain));
    assert!(tail(&with_both) < 0.6 * tail(&with_paper));
}
