//! Reading LightGBM text model files into a [`TreeEnsemble`].
//!
//! The reader is strict where LightGBM would crash or misbehave (every array is counted against
//! `num_leaves`, every index range-checked, every tree validated) and never allocates more than
//! the file's own size: arrays grow from the tokens actually present, never from a declared count.

use std::collections::HashMap;
use std::path::Path;
use std::str::FromStr;

use super::objective::{clip, transform_for_objective};
use crate::error::{Defect, Error, Result};
use crate::model::{Tree, TreeEnsemble, TreeStats};

/// Read a LightGBM model file from disk (see [`read_model`]).
pub fn read_model_file(path: impl AsRef<Path>) -> Result<TreeEnsemble> {
    let path = path.as_ref();
    let bytes = std::fs::read(path).map_err(|source| Error::Io {
        path: path.to_path_buf(),
        source,
    })?;
    read_model(&bytes)
}

/// Parse the bytes of a LightGBM text model file (format v2, v3 or v4) into a validated
/// [`TreeEnsemble`].
///
/// Everything up to the line `end of trees` is read; what follows (feature importances,
/// parameters) is ignored. `tree_sizes` is ignored too: trees are read in order. Errors name the
/// 1-based line and the field ([`Error::ModelFile`]); linear trees, multiclass models and
/// unknown objectives are [`Error::Unsupported`].
pub fn read_model(bytes: &[u8]) -> Result<TreeEnsemble> {
    let text = std::str::from_utf8(bytes).map_err(|e| Error::ModelFile {
        line: 1 + bytes[..e.valid_up_to()]
            .iter()
            .filter(|&&b| b == b'\n')
            .count(),
        field: "file".into(),
        defect: Defect::NotUtf8,
    })?;
    if text.trim().is_empty() {
        return Err(Error::ModelFile {
            line: 1,
            field: "file".into(),
            defect: Defect::Empty,
        });
    }
    let mut lines = Lines::new(text);
    let header = Header::parse(&mut lines)?;
    let mut trees = Vec::new();
    loop {
        let Some((number, line)) = lines.next_non_empty() else {
            return Err(Error::ModelFile {
                line: lines.last_line + 1,
                field: "end of trees".into(),
                defect: Defect::Truncated,
            });
        };
        if line == "end of trees" {
            break;
        }
        let Some(index) = line.strip_prefix("Tree=") else {
            return Err(syntax(
                number,
                "tree",
                "expected `Tree=<index>` or `end of trees`",
            ));
        };
        let expected = trees.len();
        if index.parse::<usize>().ok() != Some(expected) {
            return Err(Error::ModelFile {
                line: number,
                field: "Tree".into(),
                defect: Defect::OutOfRange {
                    value: clip(index),
                    allowed: format!("{expected} (trees are numbered in order)"),
                },
            });
        }
        let block = Block::collect(&mut lines, number)?;
        trees.push(block.tree(expected, header.feature_names.len())?);
    }
    let model = TreeEnsemble {
        trees,
        feature_names: header.feature_names,
        feature_infos: header.feature_infos,
        objective: header.objective,
        transform: header.transform,
        average_output: header.average_output,
    };
    // Every tree was validated with its line numbers above; this checks the rest.
    model.validate()?;
    Ok(model)
}

/// The file's lines with 1-based numbers, `\r\n` endings accepted.
struct Lines<'a> {
    rest: std::iter::Enumerate<std::str::Split<'a, char>>,
    peeked: Option<(usize, &'a str)>,
    last_line: usize,
}

impl<'a> Lines<'a> {
    fn new(text: &'a str) -> Self {
        Self {
            rest: text.split('\n').enumerate(),
            peeked: None,
            last_line: 0,
        }
    }

    fn next(&mut self) -> Option<(usize, &'a str)> {
        let item = self.peeked.take().or_else(|| {
            self.rest
                .next()
                .map(|(i, l)| (i + 1, l.strip_suffix('\r').unwrap_or(l)))
        })?;
        self.last_line = item.0;
        Some(item)
    }

    fn peek(&mut self) -> Option<(usize, &'a str)> {
        if self.peeked.is_none() {
            self.peeked = self
                .rest
                .next()
                .map(|(i, l)| (i + 1, l.strip_suffix('\r').unwrap_or(l)));
        }
        self.peeked
    }

    fn next_non_empty(&mut self) -> Option<(usize, &'a str)> {
        loop {
            let (number, line) = self.next()?;
            if !line.trim().is_empty() {
                return Some((number, line));
            }
        }
    }
}

fn syntax(line: usize, field: &str, message: &str) -> Error {
    Error::ModelFile {
        line,
        field: field.into(),
        defect: Defect::Syntax(message.into()),
    }
}

/// `key=value` lines of one section, with duplicate keys refused. A hash map, so that a hostile
/// section of many distinct keys costs linear time.
struct Entries<'a> {
    entries: HashMap<&'a str, (&'a str, usize)>,
    /// The line reported for a missing key.
    end_line: usize,
}

impl<'a> Entries<'a> {
    fn new(end_line: usize) -> Self {
        Self {
            entries: HashMap::new(),
            end_line,
        }
    }

    fn insert(&mut self, key: &'a str, value: &'a str, line: usize) -> Result<()> {
        if self.entries.insert(key, (value, line)).is_some() {
            return Err(Error::ModelFile {
                line,
                field: clip(key),
                defect: Defect::DuplicateKey,
            });
        }
        Ok(())
    }

    fn get(&self, key: &str) -> Option<(&'a str, usize)> {
        self.entries.get(key).copied()
    }

    fn require(&self, key: &str) -> Result<(&'a str, usize)> {
        self.get(key).ok_or_else(|| Error::ModelFile {
            line: self.end_line,
            field: key.into(),
            defect: Defect::MissingKey,
        })
    }

    fn line_of(&self, key: &str) -> usize {
        self.get(key).map_or(self.end_line, |(_, l)| l)
    }
}

/// A scalar value of `key`.
fn scalar<T: FromStr>(value: &str, line: usize, key: &str, what: &'static str) -> Result<T> {
    value.trim().parse().map_err(|_| Error::ModelFile {
        line,
        field: key.into(),
        defect: Defect::BadNumber(clip(value.trim()), what),
    })
}

/// The space-separated array value of `key`; grows from the tokens present only.
fn array<T: FromStr>(value: &str, line: usize, key: &str, what: &'static str) -> Result<Vec<T>> {
    value
        .split_ascii_whitespace()
        .enumerate()
        .map(|(i, token)| {
            token.parse().map_err(|_| Error::ModelFile {
                line,
                field: format!("{key}[{i}]"),
                defect: Defect::BadNumber(clip(token), what),
            })
        })
        .collect()
}

fn expect_count(found: usize, expected: usize, line: usize, key: &str) -> Result<()> {
    if found == expected {
        Ok(())
    } else {
        Err(Error::ModelFile {
            line,
            field: key.into(),
            defect: Defect::Count {
                expected: expected as u64,
                found: found as u64,
            },
        })
    }
}

/// The header: everything before the first `Tree=` line.
struct Header {
    feature_names: Vec<String>,
    feature_infos: Vec<String>,
    objective: String,
    transform: crate::model::OutputTransform,
    average_output: bool,
}

impl Header {
    fn parse(lines: &mut Lines<'_>) -> Result<Self> {
        let Some((first, line)) = lines.next_non_empty() else {
            return Err(Error::ModelFile {
                line: 1,
                field: "file".into(),
                defect: Defect::Empty,
            });
        };
        if line.trim() != "tree" {
            return Err(syntax(
                first,
                "tree",
                "not a LightGBM model file: the first line must be `tree`",
            ));
        }
        let mut entries = Entries::new(first);
        let mut average_output = false;
        while let Some((number, line)) = lines.peek() {
            if line.starts_with("Tree=") || line == "end of trees" {
                break;
            }
            lines.next();
            entries.end_line = number;
            if line.trim().is_empty() {
                continue;
            }
            if line.trim() == "average_output" {
                average_output = true;
            } else if let Some((key, value)) = line.split_once('=') {
                entries.insert(key, value, number)?;
            } else {
                return Err(syntax(number, "header", "expected `key=value`"));
            }
        }
        entries.end_line = lines.peek().map_or(lines.last_line + 1, |(n, _)| n);

        if let Some((version, line)) = entries.get("version")
            && !matches!(version.trim(), "v2" | "v3" | "v4")
        {
            return Err(Error::Unsupported {
                line,
                feature: format!("model file version `{}`", clip(version)),
            });
        }
        let (num_class, line) = entries.require("num_class")?;
        let num_class: i64 = scalar(num_class, line, "num_class", "integer")?;
        if num_class != 1 {
            return Err(Error::Unsupported {
                line,
                feature: format!("multiclass models (num_class={num_class})"),
            });
        }
        if let Some((per_iteration, line)) = entries.get("num_tree_per_iteration") {
            let per_iteration: i64 =
                scalar(per_iteration, line, "num_tree_per_iteration", "integer")?;
            if per_iteration != 1 {
                return Err(Error::Unsupported {
                    line,
                    feature: format!("{per_iteration} trees per iteration"),
                });
            }
        }
        let (label_index, line) = entries.require("label_index")?;
        scalar::<i32>(label_index, line, "label_index", "integer")?;
        let (max_feature_idx, line) = entries.require("max_feature_idx")?;
        let max_feature_idx: i64 = scalar(max_feature_idx, line, "max_feature_idx", "integer")?;
        if !(0..i64::from(i32::MAX)).contains(&max_feature_idx) {
            return Err(Error::ModelFile {
                line,
                field: "max_feature_idx".into(),
                defect: Defect::OutOfRange {
                    value: max_feature_idx.to_string(),
                    allowed: format!("0..={}", i32::MAX - 1),
                },
            });
        }
        let num_features = max_feature_idx as usize + 1;
        let names_and_infos = ["feature_names", "feature_infos"].map(|key| {
            let (value, line) = entries.require(key)?;
            // Split on spaces only, as LightGBM does: a tab or `=` belongs to a name.
            let tokens: Vec<String> = value
                .split(' ')
                .filter(|t| !t.is_empty())
                .map(String::from)
                .collect();
            expect_count(tokens.len(), num_features, line, key)?;
            Ok::<_, Error>(tokens)
        });
        let [feature_names, feature_infos] = names_and_infos;
        let (feature_names, feature_infos) = (feature_names?, feature_infos?);
        let (objective, transform) = match entries.get("objective") {
            Some((objective, line)) => (
                objective.trim().to_string(),
                transform_for_objective(objective, line)?,
            ),
            None => (String::new(), crate::model::OutputTransform::Identity),
        };
        Ok(Self {
            feature_names,
            feature_infos,
            objective,
            transform,
            average_output,
        })
    }
}

/// The `key=value` lines of one `Tree=` block.
struct Block<'a> {
    entries: Entries<'a>,
    /// Line of the `Tree=` header.
    start: usize,
}

impl<'a> Block<'a> {
    /// Collect lines until a blank line, the next `Tree=`, `end of trees` or the end of file.
    fn collect(lines: &mut Lines<'a>, start: usize) -> Result<Self> {
        let mut entries = Entries::new(start);
        while let Some((number, line)) = lines.peek() {
            if line.trim().is_empty() || line.starts_with("Tree=") || line == "end of trees" {
                break;
            }
            lines.next();
            let Some((key, value)) = line.split_once('=') else {
                return Err(syntax(number, "tree", "expected `key=value`"));
            };
            entries.insert(key, value, number)?;
        }
        // A missing key is reported at the block's `Tree=` line.
        entries.end_line = start;
        Ok(Self { entries, start })
    }

    fn required_array<T: FromStr>(
        &self,
        key: &str,
        what: &'static str,
        n: usize,
    ) -> Result<Vec<T>> {
        let (value, line) = self.entries.require(key)?;
        let values = array(value, line, key, what)?;
        expect_count(values.len(), n, line, key)?;
        Ok(values)
    }

    /// An optional array: absent, empty, or `n` entries.
    fn optional_array<T: FromStr>(
        &self,
        key: &str,
        what: &'static str,
        n: usize,
    ) -> Result<Vec<T>> {
        let Some((value, line)) = self.entries.get(key) else {
            return Ok(Vec::new());
        };
        let values = array(value, line, key, what)?;
        if !values.is_empty() {
            expect_count(values.len(), n, line, key)?;
        }
        Ok(values)
    }

    fn tree(&self, index: usize, num_features: usize) -> Result<Tree> {
        let e = &self.entries;
        if let Some((is_linear, line)) = e.get("is_linear") {
            match is_linear.trim() {
                "0" => {}
                "1" => {
                    return Err(Error::Unsupported {
                        line,
                        feature: "linear trees (is_linear=1)".into(),
                    });
                }
                other => {
                    return Err(Error::ModelFile {
                        line,
                        field: "is_linear".into(),
                        defect: Defect::BadNumber(clip(other), "flag (0 or 1)"),
                    });
                }
            }
        }
        let (num_leaves, line) = e.require("num_leaves")?;
        let num_leaves: i64 = scalar(num_leaves, line, "num_leaves", "integer")?;
        if !(1..=i64::from(i32::MAX)).contains(&num_leaves) {
            return Err(Error::ModelFile {
                line,
                field: "num_leaves".into(),
                defect: Defect::OutOfRange {
                    value: num_leaves.to_string(),
                    allowed: format!("1..={}", i32::MAX),
                },
            });
        }
        // Only compared with counts of tokens present, never used to allocate.
        let leaves = num_leaves as usize;
        let internal = leaves - 1;
        let (num_cat, line) = e.require("num_cat")?;
        let num_cat: i64 = scalar(num_cat, line, "num_cat", "integer")?;
        if !(0..=internal as i64).contains(&num_cat) {
            return Err(Error::ModelFile {
                line,
                field: "num_cat".into(),
                defect: Defect::OutOfRange {
                    value: num_cat.to_string(),
                    allowed: format!("0..={internal} (at most one per split)"),
                },
            });
        }
        let leaf_value: Vec<f64> = self.required_array("leaf_value", "number", leaves)?;
        let shrinkage = match e.get("shrinkage") {
            Some((value, line)) => scalar(value, line, "shrinkage", "number")?,
            None => 1.0,
        };

        // Internal-node arrays: mandatory for a tree with splits, absent or empty otherwise.
        let node_array = |key: &str, what: &'static str| -> Result<Vec<i64>> {
            if internal == 0 {
                self.optional_array(key, what, 0)
            } else {
                self.required_array(key, what, internal)
            }
        };
        let split_feature = node_array("split_feature", "integer")?
            .into_iter()
            .enumerate()
            .map(|(i, f)| {
                u32::try_from(f).map_err(|_| Error::ModelFile {
                    line: e.line_of("split_feature"),
                    field: format!("split_feature[{i}]"),
                    defect: Defect::OutOfRange {
                        value: f.to_string(),
                        allowed: format!("0..{num_features}"),
                    },
                })
            })
            .collect::<Result<Vec<u32>>>()?;
        let threshold: Vec<f64> = if internal == 0 {
            self.optional_array("threshold", "number", 0)?
        } else {
            self.required_array("threshold", "number", internal)?
        };
        let to_i32 = |key: &str, values: Vec<i64>| -> Result<Vec<i32>> {
            values
                .into_iter()
                .enumerate()
                .map(|(i, c)| {
                    i32::try_from(c).map_err(|_| Error::ModelFile {
                        line: e.line_of(key),
                        field: format!("{key}[{i}]"),
                        defect: Defect::OutOfRange {
                            value: c.to_string(),
                            allowed: format!("-{leaves}..={}", internal.saturating_sub(1)),
                        },
                    })
                })
                .collect()
        };
        let left_child = to_i32("left_child", node_array("left_child", "integer")?)?;
        let right_child = to_i32("right_child", node_array("right_child", "integer")?)?;
        // A missing decision_type line means all zero (LightGBM's default).
        let decision_type = match e.get("decision_type") {
            None => vec![0; internal],
            Some(_) => self
                .optional_array::<i64>("decision_type", "integer", internal)?
                .into_iter()
                .enumerate()
                .map(|(i, d)| {
                    u8::try_from(d).map_err(|_| Error::ModelFile {
                        line: e.line_of("decision_type"),
                        field: format!("decision_type[{i}]"),
                        defect: Defect::OutOfRange {
                            value: d.to_string(),
                            allowed: "0..=255".into(),
                        },
                    })
                })
                .collect::<Result<Vec<u8>>>()?,
        };
        expect_count(
            decision_type.len(),
            internal,
            e.line_of("decision_type"),
            "decision_type",
        )?;
        let (cat_boundaries, cat_threshold) = if num_cat > 0 {
            let bounds: Vec<u32> = self.required_array(
                "cat_boundaries",
                "non-negative integer",
                num_cat as usize + 1,
            )?;
            let (value, line) = e.require("cat_threshold")?;
            let words: Vec<u32> = array(value, line, "cat_threshold", "32-bit word")?;
            (bounds, words)
        } else {
            (Vec::new(), Vec::new())
        };
        let stats = TreeStats {
            split_gain: self.optional_array("split_gain", "number", internal)?,
            leaf_weight: self.optional_array("leaf_weight", "number", leaves)?,
            leaf_count: self.optional_array("leaf_count", "non-negative integer", leaves)?,
            internal_value: self.optional_array("internal_value", "number", internal)?,
            internal_weight: self.optional_array("internal_weight", "number", internal)?,
            internal_count: self.optional_array(
                "internal_count",
                "non-negative integer",
                internal,
            )?,
            shrinkage,
        };
        let tree = Tree {
            split_feature,
            threshold,
            decision_type,
            left_child,
            right_child,
            leaf_value,
            cat_boundaries,
            cat_threshold,
            stats,
        };
        tree.validate(index, num_features)
            .map_err(|err| match err {
                Error::InvalidTree { field, defect, .. } => {
                    let key = field.split('[').next().unwrap_or(&field);
                    Error::ModelFile {
                        line: if key == "Tree" {
                            self.start
                        } else {
                            e.line_of(key)
                        },
                        field,
                        defect,
                    }
                }
                other => other,
            })?;
        Ok(tree)
    }
}
