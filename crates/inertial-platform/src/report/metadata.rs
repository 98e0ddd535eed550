//! The metadata file written beside a dataset: every setting needed to regenerate it, plus a
//! per-run summary.

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::csv::DATASET_HEADER;
use super::{ReportError, Result};
use crate::control::PidGains;
use crate::experiments::{CollectSettings, Condition, Dataset};

/// The `format` value of a dataset metadata file.
pub const METADATA_FORMAT: &str = "inertial-platform-dataset";
/// The current metadata format version.
pub const METADATA_VERSION: u32 = 2;

/// The bytes of a UTF-8 byte-order mark (U+FEFF), as some editors and spreadsheets save a file.
pub(crate) const BYTE_ORDER_MARK_BYTES: &[u8] = b"\xEF\xBB\xBF";

/// The error for a file that starts with a byte-order mark: named, since it is invisible in a
/// quoted header and JSON parsers only say "expected value at line 1 column 1".
pub(crate) const BYTE_ORDER_MARK: &str = "the file starts with a UTF-8 byte-order mark (U+FEFF, bytes EF BB BF), which the commands never write: save it without one";

/// The message for a file that holds nothing (or only white space): named as such, as a JSON
/// parser says only "EOF while parsing a value at line 1 column 0" (what a file truncated to
/// nothing, or created and never written, holds).
pub(crate) fn empty_file(bytes: &[u8]) -> String {
    if bytes.is_empty() {
        "the file is empty (0 bytes)".to_owned()
    } else {
        format!("the file holds only white space ({} bytes)", bytes.len())
    }
}

/// One run of the dataset.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunMetadata {
    /// The condition.
    pub condition: Condition,
    /// The seed.
    pub seed: u64,
    /// The seed of the run's draws (see `CollectSettings::run_seed`).
    pub run_seed: u64,
    /// The drawn vibration phase, rad.
    pub phase_rad: f64,
    /// The PID gains after jitter (`null` for other controllers).
    pub gains: Option<PidGains>,
    /// Index of the run's first data row (0-based, header excluded).
    pub first_row: usize,
    /// Rows of the run.
    pub rows: usize,
    /// Mean |theta| over the metric window, deg.
    pub mean_abs_angle_deg: Option<f64>,
    /// Saturated fraction over the metric window.
    pub saturated_fraction: f64,
}

/// The metadata file (JSON).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DatasetMetadata {
    /// Always [`METADATA_FORMAT`].
    pub format: String,
    /// Format version, [`METADATA_VERSION`].
    pub format_version: u32,
    /// Version of the `inertial-platform` crate that wrote it.
    pub crate_version: String,
    /// The data file's name (beside the metadata).
    pub data_file: String,
    /// The data file's header.
    pub columns: String,
    /// The name of the controller that ran; when it is not the one `settings.controller`
    /// describes (a custom controller of `collect_with`), the settings alone cannot regenerate
    /// the data.
    pub controller: String,
    /// The settings; [`collect`](fn@crate::experiments::collect) on them regenerates the data.
    pub settings: CollectSettings,
    /// One entry per run, in file order.
    pub runs: Vec<RunMetadata>,
}

impl DatasetMetadata {
    /// The metadata of `dataset` written to `data_file`.
    pub fn new(dataset: &Dataset, data_file: &str) -> Self {
        let runs = dataset.runs.iter().map(|run| RunMetadata {
            condition: run.condition,
            seed: run.seed,
            run_seed: run.run_seed,
            phase_rad: run.phase_rad,
            gains: run.gains,
            first_row: 0,
            rows: run.trajectory.len(),
            mean_abs_angle_deg: run.metrics.mean_abs_angle_deg,
            saturated_fraction: run.metrics.saturated_fraction,
        });
        Self::of_runs(
            dataset.controller.clone(),
            dataset.settings.clone(),
            data_file,
            runs,
        )
    }

    /// The metadata of `runs` in file order, written to `data_file` by `controller` under
    /// `settings`: each run's `first_row` follows from the `rows` of the runs before it.
    pub(crate) fn of_runs(
        controller: String,
        settings: CollectSettings,
        data_file: &str,
        runs: impl IntoIterator<Item = RunMetadata>,
    ) -> Self {
        let mut first_row = 0;
        let runs = runs
            .into_iter()
            .map(|mut entry| {
                entry.first_row = first_row;
                first_row += entry.rows;
                entry
            })
            .collect();
        Self {
            format: METADATA_FORMAT.to_owned(),
            format_version: METADATA_VERSION,
            crate_version: env!("CARGO_PKG_VERSION").to_owned(),
            data_file: data_file.to_owned(),
            columns: DATASET_HEADER.to_owned(),
            controller,
            settings,
            runs,
        }
    }

    /// Pretty JSON.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).unwrap_or_default()
    }

    /// Reads and checks a metadata file.
    ///
    /// # Errors
    /// [`ReportError::Io`] if unreadable, [`ReportError::Metadata`] if not valid JSON of this
    /// format (unknown keys included) or of another format or version.
    pub fn read(path: &Path) -> Result<Self> {
        let bytes = super::read_regular_file(path).map_err(|source| ReportError::Io {
            action: "cannot read",
            path: path.to_owned(),
            source,
        })?;
        Self::parse(path, &bytes)
    }

    /// Checks the bytes of a metadata file read from `path` (named in errors).
    ///
    /// # Errors
    /// [`ReportError::Metadata`] if not UTF-8 JSON of this format (unknown keys included) or of
    /// another format or version.
    pub fn parse(path: &Path, bytes: &[u8]) -> Result<Self> {
        let invalid = |message: String| ReportError::Metadata {
            path: path.to_owned(),
            message,
        };
        if bytes.starts_with(BYTE_ORDER_MARK_BYTES) {
            return Err(invalid(BYTE_ORDER_MARK.to_owned()));
        }
        if bytes.iter().all(u8::is_ascii_whitespace) {
            return Err(invalid(empty_file(bytes)));
        }
        let metadata: Self = serde_json::from_slice(bytes).map_err(|e| invalid(e.to_string()))?;
        if metadata.format != METADATA_FORMAT {
            return Err(invalid(format!(
                "`format` is `{}`, expected `{METADATA_FORMAT}`",
                metadata.format
            )));
        }
        if metadata.format_version != METADATA_VERSION {
            return Err(invalid(format!(
                "`format_version` {} is not supported (expected {METADATA_VERSION})",
                metadata.format_version
            )));
        }
        Ok(metadata)
    }
}
