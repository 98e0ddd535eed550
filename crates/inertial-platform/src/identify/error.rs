//! The errors of identification and of the model directory: each names the file and the field
//! or line at fault.

use std::path::PathBuf;

use sampo_core::learned::LearnedError;

/// Why reading a dataset, fitting a model or reading/writing a model directory failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum IdentifyError {
    /// A file could not be read or written.
    #[error("{action} `{path}`: {source}")]
    Io {
        /// What was being done, e.g. `cannot read`.
        action: &'static str,
        /// The path.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// A dataset's metadata file is invalid (see [`crate::report::metadata::DatasetMetadata::read`]).
    #[error(transparent)]
    Metadata(#[from] crate::report::ReportError),
    /// A dataset's CSV file is malformed or disagrees with its metadata.
    #[error("`{path}` line {line}: {message}")]
    Csv {
        /// The CSV file.
        path: PathBuf,
        /// 1-based line number (the header is line 1).
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// A file of a model directory is missing, malformed or inconsistent (`field` empty: the
    /// file as a whole, e.g. not JSON; the message then names no field).
    #[error("`{path}`: {}", field_message(field, message))]
    Model {
        /// The file.
        path: PathBuf,
        /// The field (JSON key path) or part at fault.
        field: String,
        /// What is wrong.
        message: String,
    },
    /// The model was made for another plant than the one it is used with.
    #[error(
        "`{path}`: the model was identified on another plant: `plant.{field}` is {stored}, expected {expected}"
    )]
    PlantMismatch {
        /// The model's metadata file.
        path: PathBuf,
        /// The differing plant parameter.
        field: String,
        /// The value in the model's metadata.
        stored: String,
        /// The value of the plant in use.
        expected: String,
    },
    /// The model has another formulation than the one asked for.
    #[error("`{path}`: field `formulation`: the model is `{found}`, expected `{expected}`")]
    FormulationMismatch {
        /// The model's metadata file.
        path: PathBuf,
        /// The formulation asked for.
        expected: &'static str,
        /// The formulation stored.
        found: &'static str,
    },
    /// An identification setting breaks its rule (the shared shape: field, value, rule).
    #[error("invalid identify setting {0}")]
    InvalidSetting(Box<sampo_core::InvalidSetting>),
    /// The data do not allow a fit (too short, nothing left for training or held out).
    #[error("cannot identify: {0}")]
    Data(String),
    /// Building features or fitting the linear part failed.
    #[error(transparent)]
    Learned(#[from] LearnedError),
    /// Training or compiling the trees failed.
    #[error("trees: {0}")]
    Trees(String),
    /// The gyro integration settings are invalid.
    #[error(transparent)]
    Platform(#[from] Box<crate::Error>),
}

/// The message of [`IdentifyError::Model`]: "field `F`: MESSAGE", or the message alone when
/// no field is at fault (before, such errors read "field ``: ...").
fn field_message(field: &str, message: &str) -> String {
    if field.is_empty() {
        message.to_owned()
    } else {
        format!("field `{field}`: {message}")
    }
}

/// `Result` with [`IdentifyError`].
pub type IdentifyResult<T> = std::result::Result<T, IdentifyError>;

impl From<sampo_core::InvalidSetting> for IdentifyError {
    fn from(setting: sampo_core::InvalidSetting) -> Self {
        // Boxed: the shared shape is large next to the other variants.
        IdentifyError::InvalidSetting(Box::new(setting))
    }
}
