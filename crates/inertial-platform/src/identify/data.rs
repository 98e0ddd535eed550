//! Reading the datasets `collect` writes: the metadata (`metadata.json`) and the data file
//! (`dataset.csv`), checked against each other, with the SHA-256 of both files.

use std::path::{Path, PathBuf};

use sha2::{Digest, Sha256};

use super::error::{IdentifyError, IdentifyResult};
use crate::experiments::Condition;
use crate::report::csv::DATASET_HEADER;
use crate::report::metadata::DatasetMetadata;

/// The metadata file name of a dataset directory (as `collect` writes it).
pub const METADATA_FILE: &str = "metadata.json";

/// One file that fed a model, with its content hash.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DataFile {
    /// The path as given (dataset directory joined with the file name).
    pub path: String,
    /// Lower-case hex SHA-256 of the file's bytes.
    pub sha256: String,
    /// Size in bytes.
    pub bytes: u64,
}

impl DataFile {
    /// The record of `bytes` read from `path`.
    pub fn of(path: &Path, bytes: &[u8]) -> Self {
        Self {
            path: path.display().to_string(),
            sha256: sha256_hex(bytes),
            bytes: bytes.len() as u64,
        }
    }
}

/// Lower-case hex SHA-256 of `bytes`.
pub fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// One control step as recorded: the command and the two gyro readings at the step's end.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RecordedStep {
    /// PWM applied during the step.
    pub pwm: f64,
    /// Platform gyro reading at the end of the step, deg/s.
    pub y_p: f64,
    /// Relative gyro reading at the end of the step, deg/s.
    pub y_b: f64,
}

/// One run of a dataset.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordedRun {
    /// The vibration condition.
    pub condition: Condition,
    /// The seed.
    pub seed: u64,
    /// One entry per control step, `k = 0, 1, ...`.
    pub steps: Vec<RecordedStep>,
}

/// A dataset read from disk.
#[derive(Debug, Clone)]
pub struct LoadedDataset {
    /// The directory.
    pub dir: PathBuf,
    /// The metadata.
    pub metadata: DatasetMetadata,
    /// The runs, in file order.
    pub runs: Vec<RecordedRun>,
    /// The metadata and data files with their hashes.
    pub files: Vec<DataFile>,
}

impl LoadedDataset {
    /// A dataset collected in memory (no files: `files` is empty, so a model fitted on it
    /// records no data hashes).
    pub fn from_dataset(dataset: &crate::experiments::Dataset) -> Self {
        Self {
            dir: PathBuf::new(),
            metadata: DatasetMetadata::new(dataset, ""),
            runs: dataset
                .runs
                .iter()
                .map(|run| RecordedRun {
                    condition: run.condition,
                    seed: run.seed,
                    steps: run
                        .trajectory
                        .iter()
                        .map(|r| RecordedStep {
                            pwm: r.u,
                            y_p: r.y_p,
                            y_b: r.y_b,
                        })
                        .collect(),
                })
                .collect(),
            files: Vec::new(),
        }
    }
}

fn read_bytes(path: &Path) -> IdentifyResult<Vec<u8>> {
    std::fs::read(path).map_err(|source| IdentifyError::Io {
        action: "cannot read",
        path: path.to_owned(),
        source,
    })
}

/// Reads the dataset in `dir`: `metadata.json`, then the data file it names; checks the header,
/// every field, the row count and each run's step indices against the metadata.
///
/// # Errors
/// [`IdentifyError::Io`], [`IdentifyError::Metadata`], or [`IdentifyError::Csv`] naming the
/// line.
pub fn read_dataset(dir: &Path) -> IdentifyResult<LoadedDataset> {
    let meta_path = dir.join(METADATA_FILE);
    let meta_bytes = read_bytes(&meta_path)?;
    let metadata = DatasetMetadata::read(&meta_path)?;
    let data_path = dir.join(&metadata.data_file);
    let data_bytes = read_bytes(&data_path)?;
    let csv_error = |line: usize, message: String| IdentifyError::Csv {
        path: data_path.clone(),
        line,
        message,
    };
    let text =
        std::str::from_utf8(&data_bytes).map_err(|e| csv_error(0, format!("not UTF-8: {e}")))?;
    let mut lines = text.lines();
    let header = lines.next().unwrap_or_default();
    if header != DATASET_HEADER {
        return Err(csv_error(
            1,
            format!("header is `{header}`, expected `{DATASET_HEADER}`"),
        ));
    }
    let columns: Vec<&str> = DATASET_HEADER.split(',').collect();
    let col = |name: &str| columns.iter().position(|c| *c == name).unwrap_or(0);
    let (c_k, c_u, c_p, c_b) = (col("k"), col("u_pwm"), col("y_p_dps"), col("y_b_dps"));
    let mut rows = Vec::new();
    for (i, line) in lines.enumerate() {
        let number = i + 2;
        let fields: Vec<&str> = line.split(',').collect();
        if fields.len() != columns.len() {
            return Err(csv_error(
                number,
                format!("{} fields, expected {}", fields.len(), columns.len()),
            ));
        }
        let value = |c: usize| -> IdentifyResult<f64> {
            match fields[c].parse::<f64>() {
                Ok(v) if v.is_finite() => Ok(v),
                _ => Err(csv_error(
                    number,
                    format!("`{}` is `{}`, not a finite number", columns[c], fields[c]),
                )),
            }
        };
        let k = fields[c_k].parse::<usize>().map_err(|_| {
            csv_error(
                number,
                format!("`k` is `{}`, not a step index", fields[c_k]),
            )
        })?;
        rows.push((
            k,
            RecordedStep {
                pwm: value(c_u)?,
                y_p: value(c_p)?,
                y_b: value(c_b)?,
            },
        ));
    }
    let expected: usize = metadata.runs.iter().map(|r| r.rows).sum();
    if rows.len() != expected {
        return Err(csv_error(
            rows.len() + 1,
            format!("{} data rows, the metadata lists {expected}", rows.len()),
        ));
    }
    let mut runs = Vec::with_capacity(metadata.runs.len());
    for run in &metadata.runs {
        let slice = rows
            .get(run.first_row..run.first_row + run.rows)
            .ok_or_else(|| csv_error(run.first_row + 2, "run rows out of range".to_owned()))?;
        if let Some((i, (k, _))) = slice.iter().enumerate().find(|(i, (k, _))| k != i) {
            return Err(csv_error(
                run.first_row + i + 2,
                format!(
                    "step index k = {k}, expected {i} (run of seed {})",
                    run.seed
                ),
            ));
        }
        runs.push(RecordedRun {
            condition: run.condition,
            seed: run.seed,
            steps: slice.iter().map(|(_, s)| *s).collect(),
        });
    }
    Ok(LoadedDataset {
        dir: dir.to_owned(),
        files: vec![
            DataFile::of(&meta_path, &meta_bytes),
            DataFile::of(&data_path, &data_bytes),
        ],
        metadata,
        runs,
    })
}
