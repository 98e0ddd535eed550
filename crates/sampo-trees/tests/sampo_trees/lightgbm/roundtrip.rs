//! Read -> write -> read gives the same model and predictions; a second write is byte-identical.

use proptest::prelude::*;
use proptest::test_runner::RngSeed;
use sampo_trees::lightgbm::{read_model, read_model_file, write_model};

use super::common::{FIXTURES, data_file, read_features};
use super::random_model::{random_ensemble, random_rows};

#[test]
fn fixtures_round_trip() {
    for name in FIXTURES {
        let first = read_model_file(data_file(&format!("{name}.txt"))).unwrap();
        let text = write_model(&first).unwrap();
        let second = read_model(text.as_bytes()).unwrap();
        assert_eq!(second, first, "{name}");
        let (_, rows) = read_features(&format!("{name}.input.csv"));
        for row in &rows {
            assert_eq!(
                second.predict_row(row).to_bits(),
                first.predict_row(row).to_bits()
            );
        }
        assert!(
            write_model(&second).unwrap() == text,
            "{name}: second save differs"
        );
    }
}

#[test]
fn writer_refuses_models_it_cannot_express() {
    let mut model = random_ensemble(1, 3, "regression", false);
    model.feature_names[1] = "two words".into();
    assert!(write_model(&model).is_err());
    let mut model = random_ensemble(1, 3, "regression", false);
    model.objective = "poisson".into();
    assert!(
        write_model(&model).is_err(),
        "objective and transform disagree"
    );
    let mut model = random_ensemble(1, 3, "regression", false);
    model.trees[0].leaf_value[0] = f64::NAN;
    assert!(
        write_model(&model).is_err(),
        "invalid trees are not written"
    );
}

#[test]
fn empty_feature_infos_are_written_as_none() {
    let mut model = random_ensemble(2, 3, "regression", false);
    model.feature_infos.clear();
    let back = read_model(write_model(&model).unwrap().as_bytes()).unwrap();
    assert_eq!(back.feature_infos, vec!["none"; model.num_features()]);
    assert_eq!(back.trees, model.trees);
    model.feature_infos = vec!["[0:1]".into()];
    assert!(model.validate().is_err(), "one info for four features");
}

proptest! {
    // A fixed seed: the same cases on every run (failures are also kept in proptest-regressions/).
    #![proptest_config(ProptestConfig {
        cases: 64,
        rng_seed: RngSeed::Fixed(0x5A4D_0002),
        ..ProptestConfig::default()
    })]

    #[test]
    fn random_models_round_trip(seed in any::<u64>(), trees in 0usize..8, average in any::<bool>()) {
        let objective = ["regression", "binary sigmoid:1.5", "regression sqrt", "poisson", ""]
            [(seed % 5) as usize];
        let model = random_ensemble(seed, trees, objective, average);
        let text = write_model(&model).unwrap();
        let back = read_model(text.as_bytes()).unwrap();
        prop_assert_eq!(&back, &model);
        prop_assert_eq!(write_model(&back).unwrap(), text);
        for row in random_rows(seed ^ 1, &model, 50) {
            prop_assert_eq!(back.predict_row(&row).to_bits(), model.predict_row(&row).to_bits());
        }
    }
}

/// LightGBM reads `feature_names=` up to the end of the line and splits it on spaces only, so a
/// name may hold `=` (LightGBM 4.7 writes and reloads `a=b`; `audit/odd_feature_names.txt`),
/// and the trainer accepts such names: the writer must write them.
#[test]
fn names_with_an_equals_sign_are_written_and_read_back() {
    let mut model = random_ensemble(3, 3, "regression", false);
    model.feature_names[1] = "a=b".into();
    model.feature_names[2] = "=x=".into();
    let text = write_model(&model).unwrap();
    let line = text
        .lines()
        .find(|l| l.starts_with("feature_names="))
        .unwrap();
    assert!(line.contains(" a=b =x="), "{line}");
    assert_eq!(read_model(text.as_bytes()).unwrap(), model);
    // `=` in a feature info is still refused: LightGBM never writes one.
    model.feature_infos[1] = "[0=1]".into();
    assert!(write_model(&model).is_err());
}
