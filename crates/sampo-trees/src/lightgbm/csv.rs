//! Feature rows from CSV text, matched to a model's features: the input format of the
//! `predict` example and of the LightGBM fixtures.

use std::collections::HashMap;

use super::objective::clip;
use crate::error::{Defect, Error, Result};

/// Parse CSV `text` into rows for a model with `feature_names`, returned row-major
/// (`rows * feature_names.len()` values).
///
/// With `header`, the first line names the columns and each feature is taken from the column of
/// the same name (column order is free, extra columns such as an id are ignored, a duplicate or
/// absent feature column is an error). Without, the columns are the features in order, exactly
/// one per feature. Fields are separated by `,` without quoting and trimmed; an empty field is a
/// missing value (NaN); blank lines are skipped; `\r\n` endings and a leading UTF-8 byte-order
/// mark are accepted. Errors are
/// [`Error::FeatureCsv`] with the 1-based line and the column.
///
/// ```
/// use sampo_trees::lightgbm::read_feature_csv;
/// let names = ["speed".to_string(), "load".to_string()];
/// let rows = read_feature_csv("id,load,speed\n7,0.5,3\n8,,4\n", &names, true)?;
/// assert_eq!(rows[..3], [3.0, 0.5, 4.0]);
/// assert!(rows[3].is_nan()); // empty field: missing
/// # Ok::<(), sampo_trees::Error>(())
/// ```
pub fn read_feature_csv(text: &str, feature_names: &[String], header: bool) -> Result<Vec<f64>> {
    let fail = |line: usize, field: String, defect: Defect| Error::FeatureCsv {
        line,
        field,
        defect,
    };
    // A UTF-8 byte-order mark (spreadsheets write one) is not part of the first field.
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut lines = text
        .split('\n')
        .map(|l| l.strip_suffix('\r').unwrap_or(l))
        .enumerate()
        .map(|(i, l)| (i + 1, l));
    let (columns, names, width): (Vec<usize>, Vec<&str>, usize) = if header {
        let line = match lines.next() {
            Some((_, line)) if !line.trim().is_empty() => line,
            _ => return Err(fail(1, "header".into(), Defect::Empty)),
        };
        let names: Vec<&str> = line.split(',').map(str::trim).collect();
        // Hash lookups keep a hostile header of many columns linear.
        let mut column_of = HashMap::with_capacity(names.len());
        for (i, name) in names.iter().enumerate() {
            if column_of.insert(*name, i).is_some() {
                return Err(fail(1, clip(name), Defect::DuplicateKey));
            }
        }
        let columns = feature_names
            .iter()
            .map(|feature| {
                column_of
                    .get(feature.as_str())
                    .copied()
                    .ok_or_else(|| fail(1, clip(feature), Defect::MissingKey))
            })
            .collect::<Result<_>>()?;
        let width = names.len();
        (columns, names, width)
    } else {
        let n = feature_names.len();
        ((0..n).collect(), Vec::new(), n)
    };
    let column_name = |c: usize| {
        names
            .get(c)
            .map_or_else(|| format!("column {c}"), |n| clip(n))
    };

    let mut rows = Vec::new();
    let mut fields: Vec<f64> = Vec::with_capacity(width);
    for (number, line) in lines {
        if line.trim().is_empty() {
            continue;
        }
        fields.clear();
        for (c, field) in line.split(',').enumerate() {
            let field = field.trim();
            fields.push(if field.is_empty() {
                f64::NAN
            } else {
                field.parse().map_err(|_| {
                    fail(
                        number,
                        column_name(c),
                        Defect::BadNumber(clip(field), "number"),
                    )
                })?
            });
        }
        if fields.len() != width {
            return Err(fail(
                number,
                "row".into(),
                Defect::Count {
                    expected: width as u64,
                    found: fields.len() as u64,
                },
            ));
        }
        rows.extend(columns.iter().map(|&c| fields[c]));
    }
    Ok(rows)
}
