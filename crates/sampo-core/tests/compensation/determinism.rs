//! The sampled compensation inside the receding-horizon controller gives bit-identical inputs
//! for any thread count and batch size.

use sampo_core::Forecast;
use sampo_core::compensation::{Compensated, PaperMode, PaperSettings};

use super::common::{Plant, ResidualData, main_model, tracking_controller, training_grid};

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
    let body = || {
        let mut controller = tracking_controller(&wrapped, batch_size);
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
