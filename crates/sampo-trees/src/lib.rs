//! sampo-trees: gradient-boosted tree ensembles for sampo.
#![forbid(unsafe_code)]

pub mod compiled;
pub mod error;
pub mod lightgbm;
pub mod model;
pub mod regressor;
pub mod train;

pub use error::{Defect, Error, Result};
pub use model::{MissingType, OutputTransform, Tree, TreeEnsemble, TreeStats};
