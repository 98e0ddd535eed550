//! The corpus of malformed model files (`tests/data/lightgbm/hostile/`, written by
//! `scripts/lightgbm_hostile.py`, plus crashers found by fuzzing): each file gives the typed
//! error listed here, naming the line and field.

use sampo_trees::lightgbm::{read_model, read_model_file};
use sampo_trees::{Defect, Error};

use super::common::data_dir;

/// (file stem, line, field, kind): kind is the `Defect` variant, or `Unsupported`.
const EXPECTED: &[(&str, usize, &str, &str)] = &[
    ("empty", 1, "file", "Empty"),
    ("whitespace_only", 1, "file", "Empty"),
    ("not_utf8", 8, "file", "NotUtf8"),
    ("not_a_model", 1, "tree", "Syntax"),
    ("only_tree_line", 3, "num_class", "MissingKey"),
    ("header_without_trees", 12, "end of trees", "Truncated"),
    ("missing_end_of_trees", 53, "end of trees", "Truncated"),
    ("truncated_in_leaf_value", 21, "leaf_value", "Count"),
    ("missing_num_class", 11, "num_class", "MissingKey"),
    ("missing_label_index", 11, "label_index", "MissingKey"),
    ("missing_feature_names", 11, "feature_names", "MissingKey"),
    ("missing_num_leaves", 12, "num_leaves", "MissingKey"),
    ("missing_threshold", 12, "threshold", "MissingKey"),
    ("missing_leaf_value", 12, "leaf_value", "MissingKey"),
    ("missing_cat_threshold", 12, "cat_threshold", "MissingKey"),
    ("duplicate_key", 22, "leaf_value", "DuplicateKey"),
    ("garbage_line_in_tree", 22, "tree", "Syntax"),
    ("garbage_line_in_header", 7, "header", "Syntax"),
    ("tree_index_out_of_order", 12, "Tree", "OutOfRange"),
    ("feature_names_count", 8, "feature_names", "Count"),
    ("feature_infos_count", 9, "feature_infos", "Count"),
    ("max_feature_idx_absurd", 6, "max_feature_idx", "OutOfRange"),
    ("max_feature_idx_big", 8, "feature_names", "Count"),
    (
        "max_feature_idx_negative",
        6,
        "max_feature_idx",
        "OutOfRange",
    ),
    ("num_leaves_absurd", 13, "num_leaves", "OutOfRange"),
    ("num_leaves_big", 21, "leaf_value", "Count"),
    ("num_leaves_zero", 13, "num_leaves", "OutOfRange"),
    ("num_leaves_negative", 13, "num_leaves", "OutOfRange"),
    ("num_leaves_mismatch", 21, "leaf_value", "Count"),
    ("num_cat_absurd", 14, "num_cat", "OutOfRange"),
    ("truncated_left_child", 19, "left_child", "Count"),
    ("child_out_of_range", 19, "left_child[2]", "OutOfRange"),
    (
        "child_negative_out_of_range",
        20,
        "right_child[2]",
        "OutOfRange",
    ),
    ("child_huge", 19, "left_child[2]", "OutOfRange"),
    ("child_is_root", 19, "left_child[0]", "SharedChild"),
    ("shared_child", 20, "right_child[0]", "SharedChild"),
    ("shared_leaf", 19, "left_child[2]", "SharedChild"),
    ("cycle", 19, "left_child[1]", "Unreachable"),
    (
        "split_feature_out_of_range",
        15,
        "split_feature[1]",
        "OutOfRange",
    ),
    (
        "split_feature_negative",
        15,
        "split_feature[2]",
        "OutOfRange",
    ),
    ("nan_threshold", 17, "threshold[0]", "NonFinite"),
    ("bad_float", 17, "threshold[1]", "BadNumber"),
    ("huge_token", 17, "threshold[1]", "BadNumber"),
    ("infinite_leaf_value", 21, "leaf_value[1]", "NonFinite"),
    (
        "decision_type_unknown_bits",
        18,
        "decision_type[1]",
        "DecisionType",
    ),
    (
        "decision_type_missing_type_3",
        18,
        "decision_type[0]",
        "DecisionType",
    ),
    (
        "decision_type_overflow",
        18,
        "decision_type[1]",
        "OutOfRange",
    ),
    (
        "category_index_out_of_range",
        17,
        "threshold[1]",
        "OutOfRange",
    ),
    (
        "category_index_fractional",
        17,
        "threshold[1]",
        "OutOfRange",
    ),
    (
        "cat_boundaries_not_from_zero",
        27,
        "cat_boundaries[0]",
        "CatBoundaries",
    ),
    (
        "cat_boundaries_past_end",
        27,
        "cat_boundaries[1]",
        "CatBoundaries",
    ),
    ("cat_boundaries_count", 27, "cat_boundaries", "Count"),
    (
        "cat_boundaries_decreasing",
        27,
        "cat_boundaries[2]",
        "CatBoundaries",
    ),
    (
        "cat_threshold_negative",
        28,
        "cat_threshold[0]",
        "BadNumber",
    ),
    ("leaf_count_negative", 23, "leaf_count[1]", "BadNumber"),
    ("is_linear_bad", 29, "is_linear", "BadNumber"),
    ("linear_tree", 29, "", "Unsupported"),
    ("multiclass", 3, "", "Unsupported"),
    ("unknown_objective", 7, "", "Unsupported"),
    ("unknown_version", 2, "", "Unsupported"),
    ("binary_without_sigmoid", 7, "objective", "Syntax"),
    ("binary_negative_sigmoid", 7, "objective", "OutOfRange"),
];

/// The variant name of a defect (`Count` for `Defect::Count { .. }`).
fn kind(defect: &Defect) -> String {
    let debug = format!("{defect:?}");
    debug
        .split(|c: char| !c.is_alphanumeric())
        .next()
        .unwrap_or_default()
        .to_string()
}

#[test]
fn every_hostile_file_gives_its_typed_error() {
    for &(stem, line, field, expected_kind) in EXPECTED {
        let path = data_dir().join("hostile").join(format!("{stem}.txt"));
        let error = read_model_file(&path).expect_err(stem);
        let message = error.to_string();
        assert!(
            message.starts_with(&format!("line {line}:")),
            "{stem}: {message}"
        );
        assert!(!message.contains('\n'), "{stem}: one-line message");
        match error {
            Error::ModelFile {
                line: l,
                field: f,
                defect,
            } => {
                assert_eq!((l, f.as_str()), (line, field), "{stem}");
                assert_eq!(kind(&defect), expected_kind, "{stem}: {defect:?}");
            }
            Error::Unsupported { line: l, .. } => {
                assert_eq!((l, "Unsupported"), (line, expected_kind), "{stem}");
            }
            other => panic!("{stem}: unexpected {other:?}"),
        }
    }
}

#[test]
fn the_corpus_holds_exactly_the_listed_files() {
    let mut on_disk: Vec<String> = std::fs::read_dir(data_dir().join("hostile"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|name| !name.starts_with("valid_"))
        .collect();
    on_disk.sort();
    let mut listed: Vec<String> = EXPECTED.iter().map(|e| format!("{}.txt", e.0)).collect();
    listed.sort();
    assert_eq!(on_disk, listed);
}

#[test]
fn stress_files_that_are_valid_read_and_predict() {
    let hostile = data_dir().join("hostile");
    let crlf = read_model_file(hostile.join("valid_crlf.txt")).unwrap();
    // f0 = 0 <= 0.5, category 2 is in the set {0, 2}: leaf 0 of tree 0, plus tree 1's constant.
    assert_eq!(crlf.predict(&[0.0, 0.0, 2.0]).unwrap(), 0.1 + 0.05);
    let chain = read_model_file(hostile.join("valid_deep_chain.txt")).unwrap();
    assert_eq!(chain.trees[0].num_leaves(), 5000);
    // Split i sends x <= i to leaf i, whose value is i % 7: 10.5 ends in leaf 11.
    assert_eq!(chain.predict(&[10.5]).unwrap(), (11 % 7) as f64);
}

/// Inputs too big to commit, built in memory: each must be handled in linear time and memory
/// (a quadratic duplicate-key check or a count-sized allocation would stall this test).
#[test]
fn generated_huge_inputs_are_handled() {
    let base = std::fs::read_to_string(data_dir().join("hostile/valid_crlf.txt"))
        .unwrap()
        .replace("\r\n", "\n");
    // 200 000 distinct unknown keys in a tree block are ignored.
    let keys: String = (0..200_000).map(|i| format!("unknown_{i}=1\n")).collect();
    let many_keys = base.replacen("num_leaves=4\n", &format!("num_leaves=4\n{keys}"), 1);
    assert_eq!(read_model(many_keys.as_bytes()).unwrap().trees.len(), 2);
    // A million feature names against max_feature_idx=2.
    let names: Vec<String> = (0..1_000_000).map(|i| format!("f{i}")).collect();
    let many_names = base.replacen(
        "feature_names=a b c",
        &format!("feature_names={}", names.join(" ")),
        1,
    );
    assert!(matches!(
        read_model(many_names.as_bytes()),
        Err(Error::ModelFile {
            line: 8,
            defect: Defect::Count {
                found: 1_000_000,
                ..
            },
            ..
        })
    ));
    // 100 000 constant trees.
    let tree = "Tree={i}\nnum_leaves=1\nnum_cat=0\nleaf_value=0.5\n\n";
    let head = &base[..base.find("Tree=0").unwrap()];
    let trees: String = (0..100_000)
        .map(|i| tree.replace("{i}", &i.to_string()))
        .collect();
    let many_trees = format!("{head}{trees}end of trees\n");
    let model = read_model(many_trees.as_bytes()).unwrap();
    assert_eq!(model.trees.len(), 100_000);
    assert_eq!(model.predict(&[0.0; 3]).unwrap(), 50_000.0);
}
