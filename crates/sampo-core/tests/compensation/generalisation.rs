//! The paper's compensation: a model identified at one condition, compensated from residuals
//! at others, predicts better at conditions it has not seen, one step and several steps ahead,
//! and controls better in a receding-horizon loop.

use sampo_core::compensation::{ClusterCount, Compensated, PaperMode, PaperSettings};
use sampo_core::learned::{LinearModel, NarxDynamics, NarxState};
use sampo_core::{Dynamics, Forecast};

use super::common::{
    MAIN, Plant, ResidualData, main_model, record, rms, rng, tracking_controller, training_grid,
};

/// Off the training grid (between its points, and beyond its edge).
const UNSEEN: [Plant; 3] = [
    Plant::at(2.0, 2.0),
    Plant::at(1.0, 2.0),
    Plant::at(3.0, 1.0),
];

fn fitted(
    settings: &PaperSettings,
) -> (
    NarxDynamics<LinearModel>,
    sampo_core::compensation::PaperCompensation,
) {
    let model = main_model();
    let data = ResidualData::collect(&model, &training_grid(), 1500);
    let paper = settings.fit(&data.conditions()).unwrap();
    (model, paper)
}

/// `h`-step open-loop prediction errors from every time of a fresh recording at `plant`.
fn open_loop_errors<D: Dynamics<State = NarxState>>(
    model: &D,
    start: impl Fn(f64) -> NarxState,
    plant: &Plant,
    h: usize,
) -> Vec<f64> {
    let (y, u) = record(plant, 800, &mut rng(900));
    (0..y.len() - h)
        .map(|t| {
            let mut s = start(y[t]);
            for j in 0..h {
                model.step(&mut s, &[u[t + j]], j, &Forecast::none());
            }
            s.output() - y[t + h]
        })
        .collect()
}

#[test]
fn the_paper_compensation_reduces_prediction_error_at_unseen_conditions() {
    let (model, paper) = fitted(&PaperSettings::default());
    assert_eq!(paper.num_clusters(), 20);
    let start = |y: f64| model.constant_state(y, &[0.0], &[]).unwrap();
    for plant in UNSEEN {
        let wrapped = Compensated::new(&model, 0)
            .unwrap()
            .with_paper(paper.clone(), PaperMode::Mean, &plant.features())
            .unwrap();
        for h in [1, 6] {
            let plain = rms(&open_loop_errors(&model, start, &plant, h));
            let compensated = rms(&open_loop_errors(&wrapped, start, &plant, h));
            eprintln!(
                "({}, {}) {h}-step rmse: {plain:.4} -> {compensated:.4}",
                plant.a, plant.w
            );
            assert!(
                compensated < 0.5 * plain,
                "{plant:?}, {h} steps: rmse {plain} without, {compensated} with"
            );
        }
    }
    // At the main condition the model is right already: compensation does not hurt it.
    let wrapped = Compensated::new(&model, 0)
        .unwrap()
        .with_paper(paper, PaperMode::Mean, &MAIN.features())
        .unwrap();
    let plain = rms(&open_loop_errors(&model, start, &MAIN, 6));
    let compensated = rms(&open_loop_errors(&wrapped, start, &MAIN, 6));
    assert!(
        compensated < 1.5 * plain + 0.005,
        "{plain} -> {compensated}"
    );
}

#[test]
fn the_smallest_variance_rule_picks_a_count_and_still_generalises() {
    let settings = PaperSettings {
        clusters: ClusterCount::SmallestVariance(vec![2, 5, 10]),
        ..PaperSettings::default()
    };
    let (model, paper) = fitted(&settings);
    let scores = paper.selection();
    assert_eq!(scores.len(), 3);
    let best = scores
        .iter()
        .min_by(|a, b| a.pooled_variance.total_cmp(&b.pooled_variance))
        .unwrap();
    assert_eq!(paper.num_clusters(), best.clusters);
    // Two clusters cannot follow the input-dependent residual as well as more can.
    assert!(
        scores[0].pooled_variance > scores[2].pooled_variance,
        "{scores:?}"
    );
    let plant = UNSEEN[0];
    let wrapped = Compensated::new(&model, 0)
        .unwrap()
        .with_paper(paper, PaperMode::Mean, &plant.features())
        .unwrap();
    let start = |y: f64| model.constant_state(y, &[0.0], &[]).unwrap();
    let plain = rms(&open_loop_errors(&model, start, &plant, 1));
    let compensated = rms(&open_loop_errors(&wrapped, start, &plant, 1));
    assert!(compensated < 0.5 * plain, "{plain} -> {compensated}");
}

/// Mean |y - 1| over the second half of a tracking run on `plant` with the controller's model
/// `dynamics`.
fn tracking_error<D: Dynamics<State = NarxState>>(
    dynamics: D,
    model: &NarxDynamics<LinearModel>,
    plant: &Plant,
) -> f64 {
    let mut controller = tracking_controller(dynamics, 64);
    let mut y = 0.0;
    let mut r = rng(77);
    let mut errors = Vec::new();
    for _ in 0..80 {
        let state = model.constant_state(y, &[0.0], &[]).unwrap();
        let u = controller.step(&state, &Forecast::none()).input[0];
        y = plant.next(y, u) + super::common::NOISE * r.standard_normal();
        errors.push((y - 1.0).abs());
    }
    errors[40..].iter().sum::<f64>() / 40.0
}

#[test]
fn the_compensated_model_controls_better_at_an_unseen_condition() {
    let (model, paper) = fitted(&PaperSettings::default());
    for plant in UNSEEN {
        let plain = tracking_error(&model, &model, &plant);
        let wrapped = Compensated::new(&model, 0)
            .unwrap()
            .with_paper(paper.clone(), PaperMode::Mean, &plant.features())
            .unwrap();
        let compensated = tracking_error(&wrapped, &model, &plant);
        eprintln!(
            "({}, {}) tracking mean |y - 1|: {plain:.4} -> {compensated:.4}",
            plant.a, plant.w
        );
        // Near the optimizer's noise floor (about 0.015) when the model is right...
        assert!(compensated < 0.03, "{plant:?}: {plain} -> {compensated}");
        // ... and much better where it is not (at (2, 2) the gain and offset errors of the
        // plain model happen to cancel at the set point: it tracks well there too).
        if plant.a != 2.0 {
            assert!(
                compensated < 0.25 * plain,
                "{plant:?}: {plain} -> {compensated}"
            );
        }
    }
}
