//! Writing a [`TreeEnsemble`] as a LightGBM text model file (format v4).

use std::fmt::{Display, Write as _};
use std::path::Path;

use super::float::G17;
use super::objective::transform_for_objective;
use crate::error::{Defect, Error, Result};
use crate::model::{Tree, TreeEnsemble};

/// Write `model` to `path` as a LightGBM text model file (see [`write_model`]).
pub fn write_model_file(model: &TreeEnsemble, path: impl AsRef<Path>) -> Result<()> {
    let path = path.as_ref();
    let text = write_model(model)?;
    std::fs::write(path, text).map_err(|source| Error::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// The LightGBM text model file (format v4) of `model`, which LightGBM 4 loads and predicts
/// with bit-identically to [`TreeEnsemble::predict_row`].
///
/// Floats are written with 17 significant digits (`%.17g`) so that every value, statistics
/// included, reads back to the same bits: writing, reading and writing again gives the same
/// bytes. `tree_sizes` is omitted (LightGBM then reads the trees in order), as are statistics
/// arrays that are empty, and empty `feature_infos` are written as `none` for every feature
/// (LightGBM only reads them for statistics). The model is validated first; feature names must
/// be non-empty and free of spaces, line breaks and NULs (LightGBM splits them on spaces; tabs,
/// `=` and non-ASCII characters are kept), feature infos non-empty and free of white space and
/// `=`, and the objective line must imply the model's transform.
pub fn write_model(model: &TreeEnsemble) -> Result<String> {
    model.validate()?;
    if model.feature_names.is_empty() {
        return Err(Error::InvalidModel {
            field: "feature_names".into(),
            defect: Defect::OutOfRange {
                value: "0 features".into(),
                allowed: "at least 1 (LightGBM needs max_feature_idx >= 0)".into(),
            },
        });
    }
    for (i, name) in model.feature_names.iter().enumerate() {
        if !super::is_writable_feature_name(name) {
            return Err(Error::InvalidModel {
                field: format!("feature_names[{i}]"),
                defect: Defect::BadName(name.clone()),
            });
        }
    }
    // LightGBM writes an info as `[min:max]`, `none` or categories `a:b:c`.
    for (i, info) in model.feature_infos.iter().enumerate() {
        if info.is_empty() || info.contains(|c: char| c.is_whitespace() || c == '=') {
            return Err(Error::InvalidModel {
                field: format!("feature_infos[{i}]"),
                defect: Defect::BadName(info.clone()),
            });
        }
    }
    let objective = model.objective.trim();
    if objective.contains(['\n', '\r']) {
        return Err(Error::InvalidModel {
            field: "objective".into(),
            defect: Defect::BadName(model.objective.clone()),
        });
    }
    let implied = transform_for_objective(objective, 0).ok();
    if implied != Some(model.transform) {
        return Err(Error::InvalidModel {
            field: "objective".into(),
            defect: Defect::Inconsistent(format!(
                "objective `{objective}` does not imply the transform {:?}",
                model.transform
            )),
        });
    }

    let mut out = String::new();
    out.push_str("tree\nversion=v4\nnum_class=1\nnum_tree_per_iteration=1\nlabel_index=0\n");
    let _ = writeln!(out, "max_feature_idx={}", model.num_features() - 1);
    if !objective.is_empty() {
        let _ = writeln!(out, "objective={objective}");
    }
    if model.average_output {
        out.push_str("average_output\n");
    }
    let _ = writeln!(out, "feature_names={}", model.feature_names.join(" "));
    if model.feature_infos.is_empty() {
        let none = vec!["none"; model.num_features()];
        let _ = writeln!(out, "feature_infos={}", none.join(" "));
    } else {
        let _ = writeln!(out, "feature_infos={}", model.feature_infos.join(" "));
    }
    out.push('\n');
    for (index, tree) in model.trees.iter().enumerate() {
        write_tree(&mut out, index, tree);
    }
    out.push_str("end of trees\n");
    Ok(out)
}

fn write_tree(out: &mut String, index: usize, tree: &Tree) {
    let stats = &tree.stats;
    let _ = writeln!(out, "Tree={index}");
    let _ = writeln!(out, "num_leaves={}", tree.num_leaves());
    let _ = writeln!(
        out,
        "num_cat={}",
        tree.cat_boundaries.len().saturating_sub(1)
    );
    write_array(out, "split_feature", &tree.split_feature, true);
    write_array(out, "split_gain", &floats(&stats.split_gain), false);
    write_array(out, "threshold", &floats(&tree.threshold), true);
    write_array(out, "decision_type", &tree.decision_type, true);
    write_array(out, "left_child", &tree.left_child, true);
    write_array(out, "right_child", &tree.right_child, true);
    write_array(out, "leaf_value", &floats(&tree.leaf_value), true);
    write_array(out, "leaf_weight", &floats(&stats.leaf_weight), false);
    write_array(out, "leaf_count", &stats.leaf_count, false);
    write_array(out, "internal_value", &floats(&stats.internal_value), false);
    write_array(
        out,
        "internal_weight",
        &floats(&stats.internal_weight),
        false,
    );
    write_array(out, "internal_count", &stats.internal_count, false);
    if tree.cat_boundaries.len() > 1 {
        write_array(out, "cat_boundaries", &tree.cat_boundaries, true);
        write_array(out, "cat_threshold", &tree.cat_threshold, true);
    }
    out.push_str("is_linear=0\n");
    let _ = writeln!(out, "shrinkage={}\n\n", G17(stats.shrinkage));
}

fn floats(values: &[f64]) -> Vec<G17> {
    values.iter().map(|&v| G17(v)).collect()
}

/// `key=v0 v1 ...`; an empty optional array is left out (LightGBM fills zeros), an empty
/// mandatory one (a tree with one leaf) is written as `key=`.
fn write_array<T: Display>(out: &mut String, key: &str, values: &[T], mandatory: bool) {
    if values.is_empty() && !mandatory {
        return;
    }
    out.push_str(key);
    out.push('=');
    for (i, v) in values.iter().enumerate() {
        if i > 0 {
            out.push(' ');
        }
        let _ = write!(out, "{v}");
    }
    out.push('\n');
}
