//! LightGBM text model files: read them into a [`TreeEnsemble`](crate::TreeEnsemble) and write
//! them back.
//!
//! - [`read_model`] / [`read_model_file`]: format v2/v3/v4 with numerical and categorical
//!   splits, the missing types None/Zero/NaN, default-left, `average_output`, and the output
//!   transforms of the usual objectives ([`transform_for_objective`]). Predictions are
//!   bit-identical to LightGBM 4.7's on the committed fixtures (`tests/data/lightgbm/`).
//!   Malformed files give [`Error::ModelFile`](crate::Error::ModelFile) naming the line and
//!   field, never a panic or an allocation beyond the file's size; linear trees and multiclass
//!   models give [`Error::Unsupported`](crate::Error::Unsupported).
//! - [`write_model`] / [`write_model_file`]: LightGBM loads the file and predicts identically;
//!   a read-write cycle is byte-stable.
//! - [`read_feature_csv`]: feature rows from CSV matched to the model's features by name, and
//!   [`G17`] to print predictions the way LightGBM's fixtures are written (`%.17g`).
//!
//! Inputs with `|x| <= 1e-35` count as 0 in numerical splits, as in LightGBM's predict API
//! (see [`numerical_goes_left`](crate::model::numerical_goes_left)).
//!
//! ```
//! use sampo_trees::lightgbm::{read_model, write_model};
//!
//! let text = "tree\nversion=v4\nnum_class=1\nnum_tree_per_iteration=1\nlabel_index=0\n\
//!     max_feature_idx=1\nobjective=regression\nfeature_names=speed load\n\
//!     feature_infos=[0:10] [0:1]\n\n\
//!     Tree=0\nnum_leaves=3\nnum_cat=0\nsplit_feature=0 1\nthreshold=5 0.5\n\
//!     decision_type=2 10\nleft_child=-1 -2\nright_child=1 -3\n\
//!     leaf_value=1.5 2.5 3.5\nshrinkage=1\n\nend of trees\n";
//! let model = read_model(text.as_bytes())?;
//! assert_eq!(model.predict(&[3.0, 0.0])?, 1.5); // speed <= 5
//! assert_eq!(model.predict(&[7.0, 0.2])?, 2.5); // speed > 5, load <= 0.5
//! assert_eq!(model.predict(&[7.0, f64::NAN])?, 2.5); // missing load goes left
//!
//! // Writing and reading again gives the same model.
//! assert_eq!(read_model(write_model(&model)?.as_bytes())?, model);
//! # Ok::<(), sampo_trees::Error>(())
//! ```

mod csv;
mod float;
mod objective;
mod reader;
mod writer;

pub use csv::read_feature_csv;
pub use float::G17;
pub use objective::transform_for_objective;
pub use reader::{read_model, read_model_file};
pub use writer::{write_model, write_model_file};

/// Whether LightGBM reads `name` back from a model file as one feature name: not empty, and
/// without a space (LightGBM splits `feature_names` on spaces), a line break or a NUL. Tabs, `=`
/// and non-ASCII characters are part of a name (LightGBM 4.7 writes and reloads them).
pub(crate) fn is_writable_feature_name(name: &str) -> bool {
    !name.is_empty() && !name.contains([' ', '\n', '\r', '\0'])
}
