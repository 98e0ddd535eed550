//! LightGBM's `objective=` line and the output transform it implies.

use crate::error::{Defect, Error, Result};
use crate::model::OutputTransform;

/// The transform LightGBM applies for the objective line `objective` (the text after
/// `objective=`; empty when the file has no objective line, which means raw scores).
///
/// Supported: the identity objectives `regression`, `regression_l1`, `huber`, `fair`,
/// `quantile`, `mape` (with the `sqrt` option: signed square), `lambdarank`, `rank_xendcg`,
/// `none`; `binary sigmoid:S` and `cross_entropy` (sigmoid); `poisson`, `gamma`, `tweedie`
/// (exp). Others (`multiclass`, `multiclassova`, `cross_entropy_lambda`, ...) are
/// [`Error::Unsupported`]. `line` is the file line reported in errors.
pub fn transform_for_objective(objective: &str, line: usize) -> Result<OutputTransform> {
    let mut tokens = objective.split_ascii_whitespace();
    let Some(name) = tokens.next() else {
        return Ok(OutputTransform::Identity);
    };
    let options: Vec<&str> = tokens.collect();
    match name {
        "regression" | "regression_l1" | "huber" | "fair" | "quantile" | "mape" => {
            if options.contains(&"sqrt") {
                Ok(OutputTransform::SignedSquare)
            } else {
                Ok(OutputTransform::Identity)
            }
        }
        "lambdarank" | "rank_xendcg" | "none" => Ok(OutputTransform::Identity),
        "poisson" | "gamma" | "tweedie" => Ok(OutputTransform::Exp),
        "cross_entropy" | "xentropy" => Ok(OutputTransform::Sigmoid { sigma: 1.0 }),
        "binary" => {
            let sigma = options
                .iter()
                .find_map(|o| o.strip_prefix("sigmoid:"))
                .ok_or_else(|| Error::ModelFile {
                    line,
                    field: "objective".into(),
                    defect: Defect::Syntax("`binary` needs a `sigmoid:S` option".into()),
                })?;
            let value: f64 = sigma.parse().map_err(|_| Error::ModelFile {
                line,
                field: "objective".into(),
                defect: Defect::BadNumber(clip(sigma), "number"),
            })?;
            // LightGBM refuses a non-positive sigmoid; a NaN or infinite one is meaningless.
            if !(value > 0.0 && value.is_finite()) {
                return Err(Error::ModelFile {
                    line,
                    field: "objective".into(),
                    defect: Defect::OutOfRange {
                        value: sigma.into(),
                        allowed: "a finite sigmoid > 0".into(),
                    },
                });
            }
            Ok(OutputTransform::Sigmoid { sigma: value })
        }
        other => Err(Error::Unsupported {
            line,
            feature: format!("objective `{}`", clip(other)),
        }),
    }
}

/// A token shortened for an error message, so a hostile megabyte-long token stays readable.
pub(crate) fn clip(token: &str) -> String {
    const MAX_CHARS: usize = 40;
    if token.chars().count() <= MAX_CHARS {
        token.to_string()
    } else {
        let head: String = token.chars().take(MAX_CHARS).collect();
        format!("{head}...")
    }
}
