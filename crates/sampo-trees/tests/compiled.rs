//! Compiled inference: bit-identical to the reference evaluator, typed errors, no allocation.

#[path = "compiled/paper_files.rs"]
mod paper_files;
#[path = "compiled/random_model.rs"]
mod random_model;

use proptest::prelude::*;
use random_model::{ModelSpec, random_model, random_rows};
use sampo_trees::compiled::{
    CompileError, CompileSettings, CompiledEnsemble, TableStatus, Workspace,
};
use sampo_trees::{OutputTransform, Tree, TreeEnsemble};

const SEED: u64 = 0x5a3b_0c0d;

/// Assert that the compiled walk, and the table when built, match the reference bit for bit.
fn assert_bit_identical(model: &TreeEnsemble, compiled: &CompiledEnsemble, rows: &[f64]) {
    let nf = model.num_features();
    let n = rows.len().checked_div(nf).unwrap_or(3); // no features: 3 empty rows
    let rows = &rows[..n * nf];
    let mut ws = Workspace::new();
    let mut walk = vec![0.0; n];
    let mut auto = vec![0.0; n];
    compiled
        .predict_batch_walk(rows, &mut walk, &mut ws)
        .unwrap();
    compiled.predict_batch(rows, &mut auto, &mut ws).unwrap();
    // Batches of every size around the walk's groups of lanes (full groups, a partial last
    // group, a single row) give the same results as one large batch.
    if nf > 0 {
        for batch in [1, 2, 3, 4, 5, 7, 9, 10, 11, 19, 21, 37] {
            let mut part = vec![0.0; batch];
            for (i, chunk) in rows.chunks(batch * nf).enumerate() {
                let out = &mut part[..chunk.len() / nf];
                compiled.predict_batch_walk(chunk, out, &mut ws).unwrap();
                for (j, y) in out.iter().enumerate() {
                    assert_eq!(y.to_bits(), walk[i * batch + j].to_bits(), "batch {batch}");
                }
            }
        }
    }
    // Every other feature shared by all rows (binned once per block by the encoder), with the
    // values of row 0 (NaN, zeros, tiny values and categories included, as random rows have).
    let mut shared_rows = rows.to_vec();
    for r in 1..n {
        for f in (0..nf).step_by(2) {
            shared_rows[r * nf + f] = rows[f];
        }
    }
    let mut shared_out = vec![0.0; n];
    compiled
        .predict_batch_walk(&shared_rows, &mut shared_out, &mut ws)
        .unwrap();
    for (row, y) in shared_rows.chunks_exact(nf.max(1)).zip(&shared_out) {
        assert_eq!(
            y.to_bits(),
            model.predict_row(row).to_bits(),
            "shared features, row {row:?}"
        );
    }
    for r in 0..n {
        let row = &rows[r * nf..(r + 1) * nf];
        let expected = model.predict_row(row);
        assert_eq!(
            walk[r].to_bits(),
            expected.to_bits(),
            "walk, row {r} = {row:?}: {} vs {expected}",
            walk[r]
        );
        assert_eq!(
            auto[r].to_bits(),
            expected.to_bits(),
            "predict_batch ({:?}), row {r} = {row:?}",
            compiled.table_status()
        );
    }
}

fn small_spec(
    num_features: usize,
    categorical: f64,
    max_leaves: usize,
    num_trees: usize,
) -> ModelSpec {
    ModelSpec {
        num_features,
        num_trees,
        max_leaves,
        full: false,
        categorical,
        missing: true,
        deepen: 0.4,
        max_depth: 0,
        grid: None,
        random_output: true,
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// Random models (shapes, tie-prone thresholds, missing types None/Zero/NaN, default
    /// directions, categorical splits, output transforms) on random inputs: compiled == reference.
    #[test]
    fn compiled_walk_is_bit_identical(
        seed in any::<u64>(),
        num_features in 1usize..6,
        categorical in prop_oneof![Just(0.0), Just(0.2)],
        max_leaves in 1usize..40,
        num_trees in 0usize..12,
        rows in 1usize..40,
        block_rows in 1usize..20,
    ) {
        let model = random_model(seed, &small_spec(num_features, categorical, max_leaves, num_trees));
        let settings = CompileSettings { block_rows, ..CompileSettings::default() };
        let compiled = CompiledEnsemble::compile(&model, &settings).unwrap();
        assert_bit_identical(&model, &compiled, &random_rows(seed ^ SEED, &model, rows));
    }

    /// Models whose thresholds come from a quantile-like grid of 8 to 300 values per feature
    /// (where the encoder's bucket grid replaces the binary search), with missing types
    /// None/Zero/NaN and both default directions: compiled == reference.
    #[test]
    fn compiled_walk_on_grid_thresholds_is_bit_identical(
        seed in any::<u64>(),
        num_features in 1usize..5,
        grid in 8usize..300,
        max_leaves in 2usize..64,
        num_trees in 1usize..8,
        rows in 1usize..40,
    ) {
        let spec = ModelSpec { grid: Some(grid), ..small_spec(num_features, 0.0, max_leaves, num_trees) };
        let model = random_model(seed, &spec);
        let compiled = CompiledEnsemble::compile(&model, &CompileSettings::default()).unwrap();
        assert_bit_identical(&model, &compiled, &random_rows(seed ^ SEED, &model, rows));
    }

    /// Two-feature models get the lookup table; it matches the reference bit for bit.
    #[test]
    fn table_is_bit_identical(
        seed in any::<u64>(),
        max_leaves in 1usize..40,
        num_trees in 0usize..12,
        rows in 1usize..60,
    ) {
        let model = random_model(seed, &small_spec(2, 0.0, max_leaves, num_trees));
        let compiled = CompiledEnsemble::compile(&model, &CompileSettings::default()).unwrap();
        prop_assert!(matches!(compiled.table_status(), TableStatus::Built { .. }), "{:?}", compiled.table_status());
        assert_bit_identical(&model, &compiled, &random_rows(seed ^ SEED, &model, rows));
    }
}

#[test]
fn paper_sized_random_models_are_bit_identical() {
    for num_features in [2, 12] {
        let model = random_model(SEED, &ModelSpec::paper(num_features));
        let compiled = CompiledEnsemble::compile(&model, &CompileSettings::default()).unwrap();
        if num_features == 2 {
            assert!(matches!(compiled.table_status(), TableStatus::Built { .. }));
        }
        assert_bit_identical(&model, &compiled, &random_rows(SEED, &model, 300));
    }
}

/// The committed LightGBM models: compiled and table predictions equal the reference's, which
/// equal LightGBM's own predictions (written by scripts/make_inference_models.py).
#[test]
fn paper_lightgbm_models_match_lightgbm() {
    for num_features in [2, 12] {
        let model = paper_files::paper_model(num_features);
        assert_eq!(model.trees.len(), 64);
        assert!(model.trees.iter().all(|t| t.num_leaves() == 256));
        let (rows, lightgbm) = paper_files::paper_rows(num_features);
        let compiled = CompiledEnsemble::compile(&model, &CompileSettings::default()).unwrap();
        assert_bit_identical(&model, &compiled, &rows);
        let mut out = vec![0.0; lightgbm.len()];
        compiled
            .predict_batch(&rows, &mut out, &mut Workspace::new())
            .unwrap();
        for (r, (&ours, &theirs)) in out.iter().zip(&lightgbm).enumerate() {
            assert_eq!(
                ours.to_bits(),
                theirs.to_bits(),
                "{num_features} features, row {r}: {ours} vs LightGBM {theirs}"
            );
        }
    }
}

fn stump(feature: u32, threshold: f64, decision_type: u8) -> Tree {
    let mut tree = Tree::constant(0.0);
    tree.split_feature = vec![feature];
    tree.threshold = vec![threshold];
    tree.decision_type = vec![decision_type];
    tree.left_child = vec![-1];
    tree.right_child = vec![-2];
    tree.leaf_value = vec![-1.0, 1.0];
    tree
}

fn ensemble(trees: Vec<Tree>, num_features: usize) -> TreeEnsemble {
    TreeEnsemble {
        trees,
        feature_names: (0..num_features).map(|f| format!("x{f}")).collect(),
        feature_infos: vec!["none".into(); num_features],
        objective: "regression".into(),
        transform: OutputTransform::Identity,
        average_output: false,
    }
}

fn compile_err(tree: Tree) -> CompileError {
    CompiledEnsemble::compile(
        &ensemble(vec![Tree::constant(1.0), tree], 2),
        &CompileSettings::default(),
    )
    .unwrap_err()
}

#[test]
fn malformed_trees_are_typed_errors() {
    let mut t = stump(0, 0.5, 0);
    t.right_child = vec![-3];
    assert!(matches!(
        compile_err(t),
        CompileError::TreeShape { tree: 1, .. }
    ));

    let mut t = stump(0, 0.5, 0);
    t.right_child = vec![-1]; // both children are leaf 0
    assert!(matches!(
        compile_err(t),
        CompileError::TreeShape { tree: 1, .. }
    ));

    let mut t = stump(0, 0.5, 0);
    t.left_child = vec![0]; // cycle to the root
    assert!(matches!(
        compile_err(t),
        CompileError::TreeShape { tree: 1, .. }
    ));

    let mut t = stump(0, 0.5, 0);
    t.leaf_value.push(3.0);
    assert!(matches!(
        compile_err(t),
        CompileError::TreeShape { tree: 1, .. }
    ));

    let mut t = stump(0, 0.5, 0);
    t.decision_type.clear();
    assert!(matches!(
        compile_err(t),
        CompileError::TreeShape { tree: 1, .. }
    ));

    assert!(matches!(
        compile_err(stump(2, 0.5, 0)),
        CompileError::FeatureOutOfRange {
            tree: 1,
            node: 0,
            feature: 2,
            num_features: 2
        }
    ));
    assert!(matches!(
        compile_err(stump(0, f64::NAN, 0)),
        CompileError::NanThreshold { tree: 1, node: 0 }
    ));

    let mut t = stump(0, 0.0, 1); // categorical without bitsets
    assert!(matches!(
        compile_err(t.clone()),
        CompileError::CategoricalSplit {
            tree: 1,
            node: 0,
            ..
        }
    ));
    t.cat_boundaries = vec![0, 2];
    t.cat_threshold = vec![1]; // boundary beyond the words
    assert!(matches!(
        compile_err(t.clone()),
        CompileError::CategoricalSplit {
            tree: 1,
            node: 0,
            ..
        }
    ));
    t.threshold = vec![-1.0];
    assert!(matches!(
        compile_err(t),
        CompileError::CategoricalSplit {
            tree: 1,
            node: 0,
            ..
        }
    ));
}

#[test]
fn models_beyond_the_compact_limits_are_typed_errors() {
    // 6,554 categorical splits need one code each: one more than a row's 6,553 codes.
    let mut cat = stump(0, 0.0, 1);
    cat.cat_boundaries = vec![0, 1];
    cat.cat_threshold = vec![1];
    let many = ensemble(vec![cat; 6554], 1);
    assert_eq!(
        CompiledEnsemble::compile(&many, &CompileSettings::default()).unwrap_err(),
        CompileError::TooManySlots {
            count: 6554,
            max: 6553
        }
    );
    // A chain of 32,768 splits has 65,537 nodes: one more than a tree may have.
    let n = 32768;
    let mut chain = Tree::constant(0.0);
    chain.split_feature = vec![0; n];
    chain.threshold = (0..n).map(|i| i as f64).collect();
    chain.decision_type = vec![0; n];
    chain.left_child = (0..n as i32).map(|i| !i).collect();
    chain.right_child = (1..=n as i32)
        .map(|i| if i < n as i32 { i } else { !i })
        .collect();
    chain.leaf_value = vec![0.5; n + 1];
    assert_eq!(
        CompiledEnsemble::compile(&ensemble(vec![chain], 1), &CompileSettings::default())
            .unwrap_err(),
        CompileError::TooManyNodes {
            count: 65537,
            max: 65536
        }
    );
}

#[test]
fn bad_settings_and_batch_shapes_are_typed_errors() {
    let model = ensemble(vec![stump(1, 0.5, 0)], 3);
    let settings = CompileSettings {
        block_rows: 0,
        ..CompileSettings::default()
    };
    match CompiledEnsemble::compile(&model, &settings) {
        Err(CompileError::InvalidSetting(e)) => {
            assert_eq!(e.field(), "block_rows");
            assert_eq!(e.value, sampo_core::SettingValue::Integer(0));
            assert_eq!(e.rule, "must be at least 1");
        }
        other => panic!("expected an invalid setting, got {other:?}"),
    }
    // Wrapped in the crate's error, the setting is still there by field.
    let wrapped =
        sampo_trees::Error::from(CompiledEnsemble::compile(&model, &settings).unwrap_err());
    assert_eq!(
        wrapped.invalid_setting().map(|e| e.field()),
        Some("block_rows".to_owned())
    );
    assert_eq!(
        sampo_trees::Error::from(CompileError::NanThreshold { tree: 0, node: 0 }).invalid_setting(),
        None
    );
    let compiled = CompiledEnsemble::compile(&model, &CompileSettings::default()).unwrap();
    let mut ws = Workspace::new();
    let mut out = [0.0; 2];
    assert_eq!(
        compiled.predict_batch(&[0.0; 5], &mut out, &mut ws),
        Err(CompileError::BatchShape {
            rows_len: 5,
            out_len: 2,
            num_features: 3
        })
    );
    assert!(
        compiled
            .predict_batch_walk(&[0.0; 7], &mut out, &mut ws)
            .is_err()
    );
    compiled
        .predict_batch(&[0.0, 1.0, 0.0, 0.0, 0.0, 0.0], &mut out, &mut ws)
        .unwrap();
    assert_eq!(out, [1.0, -1.0]);
}

#[test]
fn table_status_says_why_there_is_no_table() {
    let two = ensemble(vec![stump(1, 0.5, 0), stump(0, -0.5, 8)], 2);
    let built = CompiledEnsemble::compile(&two, &CompileSettings::default()).unwrap();
    // x0: bins {<=-0.5, >-0.5} + NaN class; x1: 2 bins -> 3 x 2 cells.
    assert_eq!(
        built.table_status(),
        TableStatus::Built { bytes: 3 * 2 * 8 }
    );
    let limited = CompileSettings {
        max_table_bytes: 47,
        ..CompileSettings::default()
    };
    assert_eq!(
        CompiledEnsemble::compile(&two, &limited)
            .unwrap()
            .table_status(),
        TableStatus::TooLarge {
            bytes: 48,
            limit: 47
        }
    );
    let three = ensemble(vec![stump(1, 0.5, 0)], 3);
    let compiled = CompiledEnsemble::compile(&three, &CompileSettings::default()).unwrap();
    assert_eq!(compiled.table_status(), TableStatus::NotTwoFeatures);
    let mut cat = stump(0, 0.0, 1);
    cat.cat_boundaries = vec![0, 1];
    cat.cat_threshold = vec![0b101];
    let compiled =
        CompiledEnsemble::compile(&ensemble(vec![cat], 2), &CompileSettings::default()).unwrap();
    assert_eq!(compiled.table_status(), TableStatus::Categorical);
}

#[test]
fn workspace_stops_growing_after_the_first_call() {
    for num_features in [2, 12] {
        let model = random_model(SEED, &ModelSpec::paper(num_features));
        let compiled = CompiledEnsemble::compile(&model, &CompileSettings::default()).unwrap();
        let rows = random_rows(SEED, &model, 600);
        let mut out = vec![0.0; 600];
        let mut ws = Workspace::new();
        assert_eq!(ws.bytes(), 0);
        compiled
            .predict_batch_walk(&rows, &mut out, &mut ws)
            .unwrap();
        let grown = ws.bytes();
        assert!(grown > 0);
        for n in [1, 7, 50, 300, 600] {
            compiled
                .predict_batch_walk(&rows[..n * num_features], &mut out[..n], &mut ws)
                .unwrap();
            compiled
                .predict_batch(&rows[..n * num_features], &mut out[..n], &mut ws)
                .unwrap();
            assert_eq!(ws.bytes(), grown, "{num_features} features, {n} rows");
        }
        assert_eq!(Workspace::for_model(&compiled).bytes(), grown);
    }
}

#[test]
fn one_workspace_serves_several_models() {
    let small = random_model(SEED, &small_spec(3, 0.2, 30, 5));
    let wide = random_model(SEED + 1, &small_spec(40, 0.0, 60, 8)); // > 25 codes per row
    let mut spec = small_spec(3, 0.1, 600, 3);
    spec.full = true; // > 256 leaves: the large node window
    let big = random_model(SEED + 2, &spec);
    let compiled: Vec<_> = [&small, &wide, &big]
        .iter()
        .map(|m| CompiledEnsemble::compile(m, &CompileSettings::default()).unwrap())
        .collect();
    assert!(compiled[1].codes_per_row() > 25);
    let mut ws = Workspace::new();
    // 21 and 22 rows end in a tail walked row by row; 25 to 29 in a padded group of ten, whose
    // spare lanes read the codes the previous model left in the workspace.
    for round in 0..7 {
        for (model, c) in [&small, &wide, &big].iter().zip(&compiled) {
            let n = if round < 2 { 21 + round } else { 23 + round };
            let rows = random_rows(SEED + round as u64, model, n);
            let mut out = vec![0.0; n];
            c.predict_batch(&rows, &mut out, &mut ws).unwrap();
            for (row, y) in rows.chunks_exact(model.num_features()).zip(&out) {
                assert_eq!(y.to_bits(), model.predict_row(row).to_bits());
            }
        }
    }
}

/// LightGBM's predictor compares every `|x| <= 1e-35` as 0 whatever the missing type, and NaN as
/// 0 unless the missing type is NaN: a threshold between -1e-35 and 0 splits tiny positive and
/// tiny negative inputs alike, in the walk and in the table.
#[test]
fn tiny_inputs_compare_as_zero_in_every_missing_type() {
    let z = sampo_trees::model::ZERO_THRESHOLD;
    for decision_type in [0, 2, 4, 6, 8, 10] {
        let model = ensemble(
            vec![
                stump(0, -1e-36, decision_type),
                stump(1, 1e-36, decision_type),
            ],
            2,
        );
        for max_table_bytes in [0, 1 << 20] {
            let settings = CompileSettings {
                max_table_bytes,
                ..CompileSettings::default()
            };
            let compiled = CompiledEnsemble::compile(&model, &settings).unwrap();
            let values = [
                -2e-35,
                -z,
                -1e-36,
                -0.0,
                0.0,
                5e-37,
                1e-36,
                z,
                2e-35,
                f64::NAN,
            ];
            let rows: Vec<f64> = values
                .iter()
                .flat_map(|&a| values.iter().flat_map(move |&b| [a, b]))
                .collect();
            assert_bit_identical(&model, &compiled, &rows);
        }
        // Missing type None: 1e-36 counts as 0, which is above the threshold -1e-36.
        if decision_type == 0 {
            assert_eq!(model.trees[0].predict_row(&[1e-36, 0.0]), 1.0);
            assert_eq!(model.trees[0].predict_row(&[-1e-36, 0.0]), 1.0);
        }
    }
}

/// Rows of an MPC batch share most features (the measured history, the forecast): the walk then
/// runs on the forest specialized to the shared codes, kept in the workspace across batches. It
/// must give the reference's predictions bit for bit, for every batch shape, on repeated batches
/// (a kept specialization) and when one workspace serves two models whose batches share the
/// same codes.
#[test]
fn batches_sharing_features_match_the_reference() {
    let mut deep = small_spec(6, 0.0, 300, 12);
    deep.full = true;
    let specs = [
        ModelSpec::paper(12),
        small_spec(6, 0.2, 40, 20), // categorical splits and missing values
        deep,
    ];
    for (m, spec) in specs.iter().enumerate() {
        let model = random_model(SEED + m as u64, spec);
        let other = random_model(SEED + 10 + m as u64, spec);
        let compiled = CompiledEnsemble::compile(&model, &CompileSettings::default()).unwrap();
        let compiled_other =
            CompiledEnsemble::compile(&other, &CompileSettings::default()).unwrap();
        let nf = model.num_features();
        let rows = random_rows(SEED + 20 + m as u64, &model, 300);
        let mut ws = Workspace::new();
        for shared in [nf - 1, nf / 2, 1] {
            for batch in [10, 15, 50, 57, 300] {
                // Every row takes the first `shared` features of row 0.
                let mut batch_rows = rows[..batch * nf].to_vec();
                for r in 1..batch {
                    for f in 0..shared {
                        batch_rows[r * nf + f] = batch_rows[f];
                    }
                }
                for (ensemble, compiled) in [(&model, &compiled), (&other, &compiled_other)] {
                    for _ in 0..2 {
                        let mut out = vec![0.0; batch];
                        compiled
                            .predict_batch_walk(&batch_rows, &mut out, &mut ws)
                            .unwrap();
                        for (row, y) in batch_rows.chunks_exact(nf).zip(&out) {
                            assert_eq!(
                                y.to_bits(),
                                ensemble.predict_row(row).to_bits(),
                                "model {m}, {shared} shared features, batch {batch}"
                            );
                        }
                    }
                }
            }
        }
    }
}
