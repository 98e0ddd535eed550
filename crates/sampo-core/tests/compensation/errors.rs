//! Misuse of the wrapper is a typed error naming what is wrong.

use sampo_core::Forecast;
use sampo_core::compensation::{
    AdaptiveSettings, Bias, Compensated, CompensationError, PaperMode, PaperSettings,
};

use super::common::{ResidualData, main_model, training_grid};

#[test]
fn wrapper_misuse_is_a_typed_error() {
    let model = main_model();
    assert!(matches!(
        Compensated::new(&model, 1),
        Err(CompensationError::ChannelOutOfRange {
            channel: 1,
            control_dim: 1
        })
    ));
    let data = ResidualData::collect(&model, &training_grid(), 600);
    let paper = PaperSettings::default().fit(&data.conditions()).unwrap();
    assert!(matches!(
        Compensated::new(&model, 0)
            .unwrap()
            .with_paper(paper.clone(), PaperMode::Mean, &[1.0]),
        Err(CompensationError::ConditionDimension {
            expected: 2,
            found: 1
        })
    ));
    let mut wrapped = Compensated::new(&model, 0)
        .unwrap()
        .with_paper(paper, PaperMode::Mean, &[1.0, 1.0])
        .unwrap()
        .with_adaptive(AdaptiveSettings::default(), Bias)
        .unwrap();
    assert!(matches!(
        wrapped.set_condition(&[1.0, f64::NAN]),
        Err(CompensationError::NonFinite { index: 1, .. })
    ));
    assert!(wrapped.set_condition(&[1.0]).is_err());
    let state = model.constant_state(0.0, &[0.0], &[]).unwrap();
    assert!(matches!(
        wrapped.observe(&state, &[0.0, 1.0], &Forecast::none(), 0.0),
        Err(CompensationError::DimensionMismatch {
            field: "control",
            ..
        })
    ));
    assert!(
        Compensated::new(&model, 0)
            .unwrap()
            .with_adaptive(
                AdaptiveSettings {
                    forgetting: 2.0,
                    ..AdaptiveSettings::default()
                },
                Bias
            )
            .is_err()
    );
}
