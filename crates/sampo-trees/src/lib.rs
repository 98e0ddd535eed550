//! sampo-trees: gradient-boosted tree ensembles for sampo.
#![forbid(unsafe_code)]

pub mod model;
pub mod train;

pub use model::{MissingType, OutputTransform, Tree, TreeEnsemble, TreeStats};
