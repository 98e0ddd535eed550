//! # sampo-trees
//!
//! Gradient-boosted regression trees for sampo's MPC: trained natively with LightGBM's
//! algorithm, exchanged with LightGBM through its text model format, and evaluated fast enough to
//! sit inside a sampling optimizer's inner loop.
//!
//! - [`train`]: [`GbdtParams`](train::GbdtParams)`::fit(&`[`Dataset`](train::Dataset)`)` ->
//!   [`TreeEnsemble`] (quantile bins, histograms, leaf-wise growth, boost from average, bagging,
//!   early stopping, callbacks); [`GbdtParams::paper`](train::GbdtParams::paper) is the paper's
//!   preset (64 trees, 256 leaves, depth 24, learning rate 0.05).
//! - [`lightgbm`]: read and write LightGBM text model files; predictions are bit-identical to
//!   LightGBM's, and malformed files are typed [`Error`]s naming the line and field.
//! - [`model`]: the ensemble in LightGBM's array layout and the reference evaluator.
//! - [`compiled`]: the hot path (binned inputs, 8-byte nodes, branch-free batch walk, exact
//!   2-feature lookup table), bit-identical to the reference.
//! - [`regressor`]: trees as [`sampo_core::learned::Regressor`], so they drive learned NARX
//!   dynamics in [`sampo_core`]'s receding-horizon controller.
//!
//! ```
//! use sampo_trees::compiled::{CompileSettings, CompiledEnsemble, Workspace};
//! use sampo_trees::lightgbm::{read_model, write_model};
//! use sampo_trees::train::{Dataset, GbdtParams};
//!
//! // Learn y = x0 * |x1| from a grid, with the paper's settings but smaller trees.
//! let rows: Vec<[f64; 2]> = (0..400)
//!     .map(|i| [(i % 20) as f64 / 10.0 - 1.0, (i / 20) as f64 / 10.0 - 1.0])
//!     .collect();
//! let targets = rows.iter().map(|r| r[0] * r[1].abs()).collect();
//! let data = Dataset::from_rows(&rows, targets)?;
//! let params = GbdtParams { num_leaves: 16, min_data_in_leaf: 5, ..GbdtParams::paper() };
//! let model = params.fit(&data)?;
//!
//! // Round-trip through LightGBM's text format: the same predictions, bit for bit.
//! let text = write_model(&model)?;
//! let again = read_model(text.as_bytes())?;
//! assert_eq!(again.predict_row(&[0.5, -0.5]).to_bits(), model.predict_row(&[0.5, -0.5]).to_bits());
//!
//! // The compiled form for batches (here three rows of two features).
//! let compiled = CompiledEnsemble::compile(&model, &CompileSettings::default())?;
//! let batch = [0.5, -0.5, -0.9, 0.9, 0.0, f64::NAN];
//! let mut out = [0.0; 3];
//! compiled.predict_batch(&batch, &mut out, &mut Workspace::new())?;
//! for (row, y) in batch.chunks(2).zip(out) {
//!     assert_eq!(y.to_bits(), model.predict_row(row).to_bits());
//! }
//! # Ok::<(), sampo_trees::Error>(())
//! ```
#![forbid(unsafe_code)]

pub mod compiled;
pub mod error;
pub mod lightgbm;
pub mod model;
pub mod regressor;
pub mod train;

pub use error::{Defect, Error, Result};
pub use model::{MissingType, OutputTransform, Tree, TreeEnsemble, TreeStats};
