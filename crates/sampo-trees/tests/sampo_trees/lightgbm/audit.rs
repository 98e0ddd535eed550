//! An outside user's models: LightGBM 4.7 files of kinds the main fixtures do not cover, and
//! format-v3 files of LightGBM 3.3.5 (`tests/data/lightgbm/audit/`, made by the crate's
//! `scripts/lightgbm_audit_fixtures.py generate` and `generate-v3`).
//!
//! Each model's reference prediction, raw score and compiled batch (and single-row) prediction
//! must be LightGBM's bit for bit, and every model must survive a write-read cycle unchanged.
//! With `SAMPO_AUDIT_WRITE=DIR` the written files are saved in DIR, for the script's
//! `check-written DIR` (LightGBM loads them and must predict the committed values).

use std::path::PathBuf;

use sampo_trees::compiled::{CompileSettings, CompiledEnsemble, Workspace};
use sampo_trees::lightgbm::{read_model, read_model_file, write_model};
use sampo_trees::train::{Dataset, GbdtParams};
use sampo_trees::{Error, MissingType, OutputTransform, Tree, TreeEnsemble};

use super::common::{read_features, read_predictions};

/// The audit models (each with `.txt`, `.input.csv`, `.pred.csv`).
const AUDIT: [&str; 34] = [
    "objective_regression_l1",
    "objective_huber",
    "objective_quantile",
    "objective_fair",
    "objective_mape",
    "objective_gamma",
    "objective_tweedie",
    "binary_sigmoid_half",
    "cross_entropy",
    "custom_objective",
    "use_missing_false",
    "zero_as_missing_nan",
    "dart",
    "goss",
    "extra_trees",
    "monotone",
    "regularised",
    "early_stopping_best",
    "iterations_2_to_5",
    "constant_target",
    "no_split_no_average",
    "categorical_100",
    "deep_chain",
    "many_features_600",
    "odd_feature_names",
    "gamma_huge_negative_leaf",
    "v3_regression_nan",
    "v3_categorical",
    "v3_zero_as_missing",
    "v3_binary",
    "tiny_40",
    "tiny_200",
    "tiny_40_nan",
    "tiny_200_nan",
];

fn audit_file(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/lightgbm/audit")
        .join(name)
}

fn model(name: &str) -> TreeEnsemble {
    read_model_file(audit_file(&format!("{name}.txt"))).unwrap_or_else(|e| panic!("{name}: {e}"))
}

/// The header, the rows and LightGBM's (raw, pred) per row of a fixture's input.
struct Cases {
    header: Vec<String>,
    rows: Vec<Vec<f64>>,
    expected: Vec<(f64, f64)>,
}

fn cases(name: &str) -> Cases {
    let (header, rows) = read_features(&format!("audit/{name}.input.csv"));
    let expected = read_predictions(&format!("audit/{name}.pred.csv"));
    assert_eq!(rows.len(), expected.len(), "{name}");
    Cases {
        header,
        rows,
        expected,
    }
}

fn depth(tree: &Tree) -> usize {
    fn walk(tree: &Tree, node: i32) -> usize {
        if node < 0 {
            0
        } else {
            let n = node as usize;
            1 + walk(tree, tree.left_child[n]).max(walk(tree, tree.right_child[n]))
        }
    }
    if tree.num_internal() == 0 {
        0
    } else {
        walk(tree, 0)
    }
}

#[test]
fn audit_models_predict_like_lightgbm() {
    for name in AUDIT {
        let model = model(name);
        let Cases {
            header,
            rows,
            expected,
        } = cases(name);
        assert_eq!(header, model.feature_names, "{name}");
        for (i, (row, &(raw, pred))) in rows.iter().zip(&expected).enumerate() {
            // LightGBM's raw score: the plain sum of the trees.
            let sum = model.trees.iter().fold(0.0, |s, t| s + t.predict_row(row));
            assert_eq!(
                sum.to_bits(),
                raw.to_bits(),
                "{name} row {i}: raw {sum} vs {raw}"
            );
            let ours = model.predict(row).unwrap();
            assert_eq!(
                ours.to_bits(),
                pred.to_bits(),
                "{name} row {i}: {ours} vs {pred}"
            );
        }
    }
}

#[test]
fn audit_models_compiled_match_lightgbm_batched_and_single_row() {
    for name in AUDIT {
        let model = model(name);
        let Cases { rows, expected, .. } = cases(name);
        let flat: Vec<f64> = rows.iter().flatten().copied().collect();
        for settings in [
            CompileSettings::default(),
            CompileSettings {
                max_table_bytes: 0,
                block_rows: 7,
            },
        ] {
            let compiled = CompiledEnsemble::compile(&model, &settings)
                .unwrap_or_else(|e| panic!("{name}: {e}"));
            let mut ws = Workspace::new();
            let mut out = vec![0.0; rows.len()];
            compiled.predict_batch(&flat, &mut out, &mut ws).unwrap();
            for (i, (&y, &(_, pred))) in out.iter().zip(&expected).enumerate() {
                assert_eq!(y.to_bits(), pred.to_bits(), "{name} batch row {i}");
            }
            for (i, (row, &(_, pred))) in rows.iter().zip(&expected).enumerate() {
                let mut one = [0.0];
                compiled.predict_batch(row, &mut one, &mut ws).unwrap();
                assert_eq!(one[0].to_bits(), pred.to_bits(), "{name} single row {i}");
            }
            // An MPC-like batch: every row shares all features but the last with row 0 (the
            // batch specialization resolves the shared ones), checked against the reference.
            let n = model.num_features();
            let shared: Vec<f64> = rows
                .iter()
                .flat_map(|r| {
                    let mut s = rows[0].clone();
                    s[n - 1] = r[n - 1];
                    s
                })
                .collect();
            compiled.predict_batch(&shared, &mut out, &mut ws).unwrap();
            for (i, (row, &y)) in shared.chunks(n).zip(&out).enumerate() {
                let reference = model.predict_row(row);
                assert_eq!(y.to_bits(), reference.to_bits(), "{name} shared row {i}");
            }
        }
    }
}

#[test]
fn audit_models_round_trip_through_the_writer() {
    let save_to = std::env::var_os("SAMPO_AUDIT_WRITE").map(PathBuf::from);
    for name in AUDIT {
        let model = model(name);
        let text = write_model(&model).unwrap_or_else(|e| panic!("{name}: {e}"));
        let back = read_model(text.as_bytes()).unwrap();
        assert_eq!(back, model, "{name}");
        assert!(
            write_model(&back).unwrap() == text,
            "{name}: second write differs"
        );
        if let Some(dir) = &save_to {
            std::fs::write(dir.join(format!("{name}.txt")), &text).unwrap();
        }
    }
}

/// The fixtures hold what their names promise (so a regenerated set cannot lose a case).
#[test]
fn audit_fixtures_cover_their_cases() {
    let missing_types = |name: &str| -> Vec<MissingType> {
        model(name)
            .trees
            .iter()
            .flat_map(|t| t.decision_type.clone())
            .filter(|d| d & 1 == 0)
            .map(|d| MissingType::from_decision_type(d).unwrap())
            .collect()
    };
    for name in AUDIT.iter().filter(|n| n.starts_with("objective_")) {
        let objective = model(name).objective;
        assert!(
            objective.starts_with(&name["objective_".len()..]),
            "{name}: {objective}"
        );
    }
    assert_eq!(model("objective_gamma").transform, OutputTransform::Exp);
    assert_eq!(
        model("objective_huber").transform,
        OutputTransform::Identity
    );
    assert_eq!(
        model("binary_sigmoid_half").transform,
        OutputTransform::Sigmoid { sigma: 0.5 }
    );
    assert_eq!(model("custom_objective").objective, "");
    // NaN in the training data, but use_missing=false: every split has missing type None, and
    // the inputs hold NaN (predicted as 0).
    assert!(
        missing_types("use_missing_false")
            .iter()
            .all(|&m| m == MissingType::None)
    );
    let rows = cases("use_missing_false").rows;
    assert!(rows.iter().filter(|r| r.iter().any(|x| x.is_nan())).count() > 50);
    let zero = missing_types("zero_as_missing_nan");
    assert!(zero.contains(&MissingType::Zero), "{zero:?}");
    for name in ["constant_target", "no_split_no_average"] {
        assert!(
            model(name).trees.iter().all(|t| t.num_leaves() == 1),
            "{name}"
        );
    }
    // Without boost_from_average, a first tree without splits is still the mean target
    // (LightGBM's GBDT::TrainOneIter), not 0.
    let mean = model("no_split_no_average").trees[0].leaf_value[0];
    assert!((mean - 14.4).abs() < 0.1, "{mean}");
    assert!(model("early_stopping_best").trees.len() > 5);
    assert_eq!(model("iterations_2_to_5").trees.len(), 4);
    let categorical = model("categorical_100");
    let bitset_words = categorical
        .trees
        .iter()
        .flat_map(|t| t.cat_boundaries.windows(2).map(|w| w[1] - w[0]))
        .max();
    assert!(bitset_words >= Some(3), "{bitset_words:?}");
    // Categorical splits of both missing types None and NaN (NaN inputs go right for both).
    let categorical_missing: Vec<_> = categorical
        .trees
        .iter()
        .flat_map(|t| &t.decision_type)
        .filter(|&&d| d & 1 == 1)
        .map(|&d| MissingType::from_decision_type(d).unwrap())
        .collect();
    assert!(categorical_missing.contains(&MissingType::None));
    assert!(categorical_missing.contains(&MissingType::NaN));
    assert!(depth(&model("deep_chain").trees[0]) >= 100);
    // Format v3, written by LightGBM 3.3.5.
    for name in AUDIT.iter().filter(|n| n.starts_with("v3_")) {
        let text = std::fs::read_to_string(audit_file(&format!("{name}.txt"))).unwrap();
        assert!(text.starts_with("tree\nversion=v3\n"), "{name}");
    }
    assert!(missing_types("v3_zero_as_missing").contains(&MissingType::Zero));
    assert!(
        model("v3_categorical")
            .trees
            .iter()
            .any(|t| !t.cat_boundaries.is_empty())
    );
    // Trees with leaves of one row (min_data_in_leaf 1), with and without NaN splits.
    for name in AUDIT.iter().filter(|n| n.starts_with("tiny_")) {
        let tree = &model(name).trees[0];
        assert!(tree.stats.leaf_count.contains(&1), "{name}");
        assert_eq!(
            missing_types(name).contains(&MissingType::NaN),
            name.ends_with("_nan"),
            "{name}"
        );
    }
    let wide = model("many_features_600");
    assert_eq!(wide.num_features(), 600);
    assert!(wide.trees.iter().any(|t| t.split_feature.contains(&599)));
}

/// LightGBM splits `feature_names` on spaces only (it writes a space in a name as `_`): a tab,
/// `=` or a non-ASCII character is part of a name, and the file is read, predicted and written
/// back as LightGBM does.
#[test]
fn feature_names_are_split_on_spaces_only() {
    let model = model("odd_feature_names");
    assert_eq!(
        model.feature_names,
        [
            "has_space",
            "tab\there",
            "a=b",
            "temp°C",
            "Ω",
            "x/y",
            "f(0)",
            "q#1"
        ]
    );
    let text = write_model(&model).unwrap();
    assert!(text.contains("\nfeature_names=has_space tab\there a=b temp°C Ω x/y f(0) q#1\n"));
    // A model with such names (here from the trainer) is written and read back.
    let rows: Vec<[f64; 2]> = (0..60).map(|i| [f64::from(i), f64::from(i % 7)]).collect();
    let targets = rows.iter().map(|r| r[0] - r[1]).collect();
    let data = Dataset::from_rows(&rows, targets)
        .unwrap()
        .with_feature_names(["tab\tx", "non\u{a0}breaking"])
        .unwrap();
    let trained = GbdtParams {
        n_estimators: 3,
        min_data_in_leaf: 5,
        ..GbdtParams::default()
    }
    .fit(&data)
    .unwrap();
    let back = read_model(write_model(&trained).unwrap().as_bytes()).unwrap();
    assert_eq!(back, trained);
    // Names LightGBM cannot read back are refused: a space, a line break, a NUL, empty.
    for bad in ["a b", "a\nb", "a\rb", "a\0b", ""] {
        let mut named = trained.clone();
        named.feature_names[0] = bad.into();
        assert!(write_model(&named).is_err(), "{bad:?}");
        let refused = Dataset::from_rows(&rows, vec![0.0; 60])
            .unwrap()
            .with_feature_names([bad, "y"]);
        assert!(refused.is_err(), "{bad:?}");
    }
}

/// Only the largest raw score can overflow `exp`: a log-link model whose leaves reach far below
/// -709 (LightGBM's gamma fit with a leaf near -1474; exp gives 0 there) is valid, while one
/// whose leaves can sum above 709.78 (poisson, a leaf near +837, where LightGBM predicts inf)
/// is refused with a typed error.
#[test]
fn log_link_models_are_refused_only_when_exp_can_overflow() {
    let gamma = model("gamma_huge_negative_leaf");
    assert!(gamma.trees[0].leaf_value.iter().any(|&v| v < -1000.0));
    let rows = cases("gamma_huge_negative_leaf").rows;
    assert!(rows.iter().any(|r| gamma.predict_row(r) == 0.0));
    assert!(rows.iter().all(|r| gamma.predict_row(r).is_finite()));
    match read_model_file(audit_file("refused_poisson_overflow.txt")) {
        Err(Error::InvalidModel { field, .. }) => assert_eq!(field, "leaf_value"),
        other => panic!("{other:?}"),
    }
    // The bound is on the sum of each tree's largest leaf, averaged with average_output.
    let mut model = gamma.clone();
    let mut tree = Tree::constant(0.0);
    tree.split_feature = vec![0];
    tree.threshold = vec![0.0];
    tree.decision_type = vec![0];
    tree.left_child = vec![-1];
    tree.right_child = vec![-2];
    tree.leaf_value = vec![-1e300, 400.0];
    tree.stats = Default::default();
    model.trees = vec![tree.clone(), tree.clone()];
    assert!(model.validate().is_err(), "400 + 400 > 709.78");
    model.average_output = true;
    model.validate().unwrap();
    assert_eq!(model.predict_row(&[1.0, 0.0, 0.0]), 400.0_f64.exp());
    assert_eq!(model.predict_row(&[-1.0, 0.0, 0.0]), 0.0);
}

#[test]
fn audit_kinds_sampo_does_not_support_are_typed_errors() {
    for (file, line, what) in [
        ("unsupported_multiclassova.txt", 3, "multiclass"),
        ("unsupported_v3_linear_tree.txt", 27, "linear trees"),
        (
            "unsupported_cross_entropy_lambda.txt",
            7,
            "objective `cross_entropy_lambda`",
        ),
    ] {
        match read_model_file(audit_file(file)) {
            Err(Error::Unsupported { line: l, feature }) => {
                assert!(feature.contains(what), "{file}: {feature}");
                assert_eq!(l, line, "{file}");
            }
            other => panic!("{file}: {other:?}"),
        }
    }
}
