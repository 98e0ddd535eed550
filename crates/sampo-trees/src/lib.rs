//! sampo-trees: gradient-boosted tree ensembles for sampo.
#![forbid(unsafe_code)]

pub mod compiled;
pub mod model;

pub use model::{MissingType, OutputTransform, Tree, TreeEnsemble, TreeStats};
