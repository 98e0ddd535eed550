//! The sampled compensation inside the receding-horizon controller gives bit-identical inputs
//! for any thread count and batch size.

use sampo_core::compensation::{Compensated, PaperMode, PaperSettings};
use sampo_core::learned::NarxState;
use sampo_core::{
    BoxRate, ControllerSettings, Forecast, FullGaussian, GaussianSettings, InputBounds,
    McEmSettings, Problem, QuadraticTracking, RecedingHorizon, SafetyNet, SigmoidRankElites,
};

use super::common::{Plant, ResidualData, SEED, main_model, training_grid};

/// The inputs of 15 control steps with the sampled (or mean) compensation.
fn run(threads: usize, batch_size: usize, mode: PaperMode) -> Vec<u64> {
    let model = main_model();
    let data = ResidualData::collect(&model, &training_grid(), 600);
    let paper = PaperSettings::default().fit(&data.conditions()).unwrap();
    let plant = Plant::at(2.0, 2.0);
    let wrapped = Compensated::new(&model, 0)
        .unwrap()
        .with_paper(paper, mode, &plant.features())
        .unwrap();
    let horizon = 6;
    let mut cost = QuadraticTracking::new(
        |x: &NarxState, out: &mut [f64]| out[0] = x.output(),
        vec![1.0],
        vec![0.001],
        vec![0.0],
        horizon,
    )
    .unwrap();
    cost.reference_mut().fill(1.0);
    let bounds = InputBounds::uniform(1, -2.0, 2.0).unwrap();
    let body = || {
        let mut controller = RecedingHorizon::new(
            Problem {
                dynamics: &wrapped,
                cost: cost.clone(),
                constraint: BoxRate::new(bounds.clone()),
            },
            FullGaussian::new(GaussianSettings {
                horizon,
                initial_mean: vec![0.0],
                initial_variance: vec![0.5],
                min_variance: 1e-6,
            })
            .unwrap(),
            SigmoidRankElites::default(),
            SafetyNet::new(bounds.clone(), vec![0.0]).unwrap(),
            ControllerSettings {
                optimizer: McEmSettings {
                    seed: SEED,
                    batch_size,
                    ..McEmSettings::default()
                },
                ..ControllerSettings::default()
            },
        )
        .unwrap();
        let mut y = 0.0;
        (0..15)
            .map(|_| {
                let state = model.constant_state(y, &[0.0], &[]).unwrap();
                let u = controller.step(&state, &Forecast::none()).input[0];
                y = plant.next(y, u);
                u.to_bits()
            })
            .collect()
    };
    #[cfg(feature = "parallel")]
    {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(body)
    }
    #[cfg(not(feature = "parallel"))]
    {
        let _ = threads;
        body()
    }
}

#[test]
fn sampled_compensation_is_bit_identical_for_any_thread_count_and_batch() {
    let sampled = PaperMode::Sampled { seed: 9 };
    let reference = run(1, 64, sampled);
    assert_eq!(reference, run(3, 7, sampled));
    assert_eq!(reference, run(2, 1, sampled));
    // The draws matter: the mean compensation gives other inputs.
    assert_ne!(reference, run(1, 64, PaperMode::Mean));
}
