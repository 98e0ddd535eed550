//! Property: from finite inputs and finite fitted parameters the wrapper never produces a
//! non-finite state, whatever the condition, the input or the observed errors.

use proptest::prelude::*;
use proptest::test_runner::FileFailurePersistence;
use sampo_core::compensation::{
    AdaptiveSettings, ClusterCount, Compensated, ConditionData, CorrectableOutput, InputAffine,
    PaperMode, PaperSettings,
};
use sampo_core::{Dynamics, Forecast, Scratch};

/// A model that stays finite for finite inputs: `y' = 0.5 y + tanh(u)`.
struct Squash;

impl Dynamics for Squash {
    type State = f64;
    fn control_dim(&self) -> usize {
        1
    }
    fn step(&self, y: &mut f64, u: &[f64], _k: usize, _f: &Forecast) {
        *y = 0.5 * *y + u[0].tanh();
    }
}

impl CorrectableOutput for Squash {
    fn output(&self, y: &f64) -> f64 {
        *y
    }
    fn correct_output(&self, y: &mut f64, delta: f64) {
        *y += delta;
    }
}

/// Finite values of any magnitude.
fn wide() -> impl Strategy<Value = f64> {
    prop_oneof![
        -10.0..10.0f64,
        -1e12..1e12f64,
        (-300i32..300).prop_map(|e| 10f64.powi(e)),
        (-300i32..300).prop_map(|e| -(10f64.powi(e))),
        Just(f64::MAX),
        Just(f64::MIN),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 96,
        // Failing cases are kept in a committed file (as the other property tests do).
        failure_persistence: Some(Box::new(FileFailurePersistence::Direct(
            "proptest-regressions/compensation.txt",
        ))),
        ..ProptestConfig::default()
    })]

    #[test]
    fn finite_in_finite_out(
        residuals in prop::collection::vec(-1e3..1e3f64, 60),
        features in prop::collection::vec(-100.0..100.0f64, 6),
        condition in prop::collection::vec(wide(), 2),
        inputs in prop::collection::vec(wide(), 12),
        errors in prop::collection::vec(wide(), 12),
        y0 in -1e6..1e6f64,
        sampled in any::<bool>(),
    ) {
        // Three training conditions of 20 residuals each, at inputs 0..20.
        let inputs_train: Vec<f64> = (0..20).map(f64::from).collect();
        let conditions: Vec<ConditionData> = (0..3)
            .map(|c| ConditionData {
                features: &features[2 * c..2 * c + 2],
                inputs: &inputs_train,
                residuals: &residuals[20 * c..20 * (c + 1)],
            })
            .collect();
        let settings = PaperSettings {
            clusters: ClusterCount::Fixed(4),
            min_points: 2,
            ridge: 1e-3,
            ..PaperSettings::default()
        };
        let paper = settings.fit(&conditions).unwrap();
        let mode = if sampled { PaperMode::Sampled { seed: 1 } } else { PaperMode::Mean };
        let mut model = Compensated::new(Squash, 0)
            .unwrap()
            .with_paper(paper, mode, &[0.0, 0.0])
            .unwrap()
            .with_adaptive(AdaptiveSettings::default(), InputAffine::default())
            .unwrap();
        model.set_condition(&condition).unwrap();
        let mut y = y0;
        for (k, (&u, &e)) in inputs.iter().zip(&errors).enumerate() {
            model.observe(&y, &[u], &Forecast::none(), e).unwrap();
            let mut batch = [y, y0];
            model.step_batch(&mut batch, &[u, -u], k % 6, &Forecast::none());
            prop_assert!(batch.iter().all(|v| v.is_finite()), "{batch:?}");
            let mut with_scratch = [y, y0];
            model.step_batch_with_scratch(
                &mut with_scratch,
                &[u, -u],
                k % 6,
                &Forecast::none(),
                &mut Scratch::new(),
            );
            prop_assert_eq!(batch, with_scratch);
            model.step(&mut y, &[u], k % 6, &Forecast::none());
            prop_assert!(y.is_finite(), "step {k}: {y}");
            prop_assert_eq!(y, batch[0]);
        }
    }
}
