//! Reading the datasets `collect` writes: the metadata (`metadata.json`) and the data file
//! (`dataset.csv`), checked against each other, with the SHA-256 of both files.

use std::path::{Path, PathBuf};

use sha2::{Digest, Sha256};

use super::error::{IdentifyError, IdentifyResult};
use crate::experiments::collect::MAX_DATASET_STEPS;
use crate::experiments::{CollectSettings, Condition};
use crate::plant::{CONTROL_STEP_S, PWM_MAX, PWM_MIN, PlantParams};
use crate::report::ReportError;
use crate::report::csv::DATASET_HEADER;
use crate::report::metadata::{BYTE_ORDER_MARK, DatasetMetadata, RunMetadata};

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

impl RecordedRun {
    /// The run a closed loop recorded (`RunOutput::trajectory` of
    /// [`run_closed_loop`](crate::control::run_closed_loop)): its PWM and both gyro readings per
    /// step, as `collect` writes them.
    pub fn from_trajectory(
        condition: Condition,
        seed: u64,
        trajectory: &[crate::control::StepRecord],
    ) -> Self {
        Self {
            condition,
            seed,
            steps: trajectory
                .iter()
                .map(|r| RecordedStep {
                    pwm: r.u,
                    y_p: r.y_p,
                    y_b: r.y_b,
                })
                .collect(),
        }
    }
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
                .map(|run| RecordedRun::from_trajectory(run.condition, run.seed, &run.trajectory))
                .collect(),
            files: Vec::new(),
        }
    }

    /// A dataset of runs recorded outside the crate (a rig's log, your own loop around a
    /// [`Plant`](crate::plant::Plant)) on a platform with the parameters `plant`, the one
    /// [`identify`](super::identify) records in the model and the one
    /// [`read_model`](super::read_model) checks a model against. No files: `files` is empty,
    /// so a model fitted on it records no data hashes; `dir` is empty.
    ///
    /// Each run is what a controller saw, one [`RecordedStep`] per control step of 0.02 s from
    /// `k = 0`: the PWM applied during the step and the two readings at its end. As in the
    /// simulator's runs the base must be still over the gyro calibration (the readings of
    /// steps 0..93 with the default [`GyroIntegratorSettings`](crate::estimate::GyroIntegratorSettings))
    /// and the PWM must move (add [`Excited`](crate::experiments::Excited)'s excitation to the
    /// controller), or [`identify`](super::identify) refuses the data.
    ///
    /// # Errors
    /// [`IdentifyError::Platform`] naming the first invalid field of `plant`;
    /// [`IdentifyError::Data`] without a run, for a run without steps, or naming the run and
    /// step of the first value that a dataset file may not hold either: a reading that is not
    /// finite or beyond the gyros' range (`plant.gyro.range` for `y_p`, twice it for `y_b`), a
    /// PWM that is not finite or outside [40, 60], a condition `collect` refuses.
    pub fn from_runs(plant: PlantParams, runs: Vec<RecordedRun>) -> IdentifyResult<Self> {
        plant
            .validate()
            .map_err(|e| IdentifyError::Platform(Box::new(e)))?;
        if runs.is_empty() {
            return Err(IdentifyError::Data("no recorded run given".to_owned()));
        }
        if let Some(i) = runs.iter().position(|r| r.steps.is_empty()) {
            return Err(IdentifyError::Data(format!(
                "recorded run {} holds no step",
                i + 1
            )));
        }
        check_runs(Path::new(""), &runs, plant.gyro.range)?;
        let mut conditions: Vec<Condition> = Vec::new();
        let mut seeds: Vec<u64> = Vec::new();
        for run in &runs {
            if !conditions.contains(&run.condition) {
                conditions.push(run.condition);
            }
            if !seeds.contains(&run.seed) {
                seeds.push(run.seed);
            }
        }
        let longest = runs.iter().map(|r| r.steps.len()).max().unwrap_or(0);
        let run_metadata = runs.iter().map(|run| RunMetadata {
            condition: run.condition,
            seed: run.seed,
            run_seed: run.seed,
            phase_rad: 0.0,
            gains: None,
            first_row: 0,
            rows: run.steps.len(),
            mean_abs_angle_deg: None,
            saturated_fraction: 0.0,
        });
        let settings = CollectSettings {
            conditions,
            seeds,
            duration_s: longest as f64 * CONTROL_STEP_S,
            plant,
            ..CollectSettings::default()
        };
        // Not the controller of `settings`: the settings cannot regenerate these data.
        let metadata =
            DatasetMetadata::of_runs(RECORDED_CONTROLLER.to_owned(), settings, "", run_metadata);
        Ok(Self {
            dir: PathBuf::new(),
            metadata,
            runs,
            files: Vec::new(),
        })
    }
}

/// The controller name in the metadata of a dataset made by [`LoadedDataset::from_runs`].
pub const RECORDED_CONTROLLER: &str = "recorded";

/// Checks every recorded step of `runs` (of the dataset in `dir`, on a plant whose gyros clip
/// at +-`gyro_range` deg/s) as the CSV reader checks a row: a condition `collect` accepts
/// (amplitude in [0, 90] deg, frequency in [0, 50] Hz), readings within the gyros' range
/// ([`reading_problem`]), a finite PWM in [`PWM_MIN`, `PWM_MAX`].
fn check_runs(dir: &Path, runs: &[RecordedRun], gyro_range: f64) -> IdentifyResult<()> {
    for (i, run) in runs.iter().enumerate() {
        let at = |k: usize, problem: String| {
            let place = if dir.as_os_str().is_empty() {
                String::new()
            } else {
                format!("`{}`, ", dir.display())
            };
            IdentifyError::Data(format!(
                "{place}run {} (condition {} deg, {} Hz, seed {}), step {k}: {problem}",
                i + 1,
                run.condition.amplitude_deg,
                run.condition.frequency_hz,
                run.seed
            ))
        };
        if let Err(e) = run.condition.vibration().validate() {
            return Err(at(0, format!("the condition is not one collect runs: {e}")));
        }
        for (k, step) in run.steps.iter().enumerate() {
            if !step.pwm.is_finite() || !(PWM_MIN..=PWM_MAX).contains(&step.pwm) {
                return Err(at(
                    k,
                    format!(
                        "`pwm` is {}, not a PWM in the platform's range [{PWM_MIN}, {PWM_MAX}] (every applied command is clamped to it)",
                        step.pwm
                    ),
                ));
            }
            for (field, value, base) in [("y_p", step.y_p, false), ("y_b", step.y_b, true)] {
                if let Some(problem) = reading_problem(value, base, gyro_range) {
                    return Err(at(k, format!("`{field}` is {value}, {problem}")));
                }
            }
        }
    }
    Ok(())
}

/// What is wrong with a recorded reading, `None` if nothing: it must be finite and within what
/// the plant's gyros can read. Each gyro clips its reading to +-`gyro_range` deg/s
/// (`plant.gyro.range`), so the platform gyro's `y_p` lies in [-range, range] and the relative
/// reading `y_b` (`base`: the base gyro's reading minus the platform gyro's) in
/// [-2 range, 2 range]. A reading beyond is not of this plant (as a PWM outside [40, 60] is
/// not); before this check a finite reading like 1e300 passed the reader and failed the fit
/// with "nonlinear features[5] must be finite", naming neither the file nor the line.
fn reading_problem(value: f64, base: bool, gyro_range: f64) -> Option<String> {
    if !value.is_finite() {
        return Some("not a finite reading (a dataset holds only finite readings)".to_owned());
    }
    let (bound, what) = if base {
        (
            2.0 * gyro_range,
            "twice the gyros' range: it is the base gyro's reading minus the platform gyro's, each clipped to",
        )
    } else {
        (gyro_range, "the gyro's range: every reading is clipped to")
    };
    (value.abs() > bound).then(|| {
        format!(
            "beyond +-{bound} deg/s, {what} +-{gyro_range} deg/s (`plant.gyro.range` of the metadata): these data are not of this plant"
        )
    })
}

fn read_bytes(path: &Path) -> IdentifyResult<Vec<u8>> {
    crate::report::read_regular_file(path).map_err(|source| IdentifyError::Io {
        action: "cannot read",
        path: path.to_owned(),
        source,
    })
}

/// Largest relative difference between a row's `t_end_s` and `(k + 1) * CONTROL_STEP_S`: the
/// writer prints the shortest round-trip form of that product, so anything beyond rounding
/// means another sampling period.
const TIME_TOLERANCE: f64 = 1e-9;

/// `name` as a plain file name inside the dataset or model directory: not empty, no path
/// separator, not `.` or `..` (a hostile metadata file must not make the reader open files
/// elsewhere).
pub(crate) fn plain_file_name(name: &str) -> Result<&str, String> {
    let bad = name.is_empty()
        || name == "."
        || name == ".."
        || name.contains(['/', '\\', '\0'])
        || Path::new(name).is_absolute();
    if bad {
        Err(format!(
            "`{name}` is not a plain file name in the same directory"
        ))
    } else {
        Ok(name)
    }
}

/// Reads the dataset in `dir`: `metadata.json`, then the data file it names (a plain file
/// name in `dir`); see [`parse_dataset`] for the checks.
///
/// # Errors
/// [`IdentifyError::Io`], [`IdentifyError::Metadata`], or [`IdentifyError::Csv`] naming the
/// line and column.
pub fn read_dataset(dir: &Path) -> IdentifyResult<LoadedDataset> {
    let meta_path = dir.join(METADATA_FILE);
    let meta_bytes = read_bytes(&meta_path)?;
    // The metadata names the data file (checked to be a plain name before it is opened).
    let metadata = parse_metadata(&meta_path, &meta_bytes)?;
    let data_bytes = read_bytes(&dir.join(&metadata.data_file))?;
    parse_dataset(dir, &meta_bytes, &data_bytes)
}

/// The dataset of `dir` from the bytes of its metadata file and of its data file (what
/// [`read_dataset`] does after reading them; the fuzz target and tests call it directly).
///
/// Checks: the metadata's format and version, its data file name (a plain name), its settings
/// (those `collect` accepts: `CollectSettings::validate`, the plant's parameters included), its
/// column list, its runs (at least one, contiguous, in file order, within
/// [`MAX_DATASET_STEPS`] rows, each at a condition `collect` accepts and with a condition and
/// a seed the settings list); the header
/// (a missing, duplicate, unknown or moved column is named; a byte-order mark or CR-only line
/// ends are named; CRLF line ends read as LF); on every row: not empty, the field count,
/// finite numbers (the true angles finite or empty), a PWM in the platform's range
/// [`PWM_MIN`, `PWM_MAX`], readings within the gyros' range (`y_p_dps` within +-`range`,
/// `y_b_dps` within +-2 `range`, `range` the metadata's `plant.gyro.range`), the step index, the time `t_end_s = 0.02 (k + 1)` (a dataset
/// sampled at another period is rejected), and the condition and seed of the run the metadata
/// puts it in. Quoted values are shortened to 60 characters.
///
/// # Errors
/// [`IdentifyError::Metadata`], or [`IdentifyError::Csv`] naming the line and column.
pub fn parse_dataset(
    dir: &Path,
    metadata_bytes: &[u8],
    data_bytes: &[u8],
) -> IdentifyResult<LoadedDataset> {
    let meta_path = dir.join(METADATA_FILE);
    let metadata = parse_metadata(&meta_path, metadata_bytes)?;
    let data_path = dir.join(&metadata.data_file);
    let runs = parse_rows(&metadata, &data_path, data_bytes)?;
    Ok(LoadedDataset {
        dir: dir.to_owned(),
        files: vec![
            DataFile::of(&meta_path, metadata_bytes),
            DataFile::of(&data_path, data_bytes),
        ],
        metadata,
        runs,
    })
}

fn parse_metadata(path: &Path, bytes: &[u8]) -> IdentifyResult<DatasetMetadata> {
    let metadata = DatasetMetadata::parse(path, bytes)?;
    let invalid = |message: String| {
        IdentifyError::Metadata(ReportError::Metadata {
            path: path.to_owned(),
            message,
        })
    };
    plain_file_name(&metadata.data_file).map_err(|m| invalid(format!("`data_file`: {m}")))?;
    // The settings are those `collect` ran (and `--from-metadata` runs again): they pass its
    // checks. The plant's are checked first, naming the key in the file.
    let setting = |e: crate::Error| match e {
        crate::Error::InvalidSetting(s) => s.to_string(),
        other => other.to_string(),
    };
    metadata
        .settings
        .plant
        .validate()
        .map_err(|e| invalid(format!("`settings.plant`: {}", setting(e))))?;
    metadata
        .settings
        .validate()
        .map_err(|e| invalid(format!("`settings`: {}", setting(e))))?;
    // The runs are those of the settings: at least one (collect runs every condition with
    // every seed), each at a condition and with a seed the settings list (else
    // `collect --from-metadata` would not make them again).
    if metadata.runs.is_empty() {
        return Err(invalid(
            "`runs` is empty: the dataset holds no run (collect writes one per condition and seed)"
                .to_owned(),
        ));
    }
    for (i, run) in metadata.runs.iter().enumerate() {
        run.condition
            .vibration()
            .validate()
            .map_err(|e| invalid(format!("`runs[{i}].condition`: {}", setting(e))))?;
        if !metadata.settings.conditions.contains(&run.condition) {
            return Err(invalid(format!(
                "`runs[{i}].condition` ({} deg, {} Hz) is not one of `settings.conditions`: the settings would not make this run",
                run.condition.amplitude_deg, run.condition.frequency_hz
            )));
        }
        if !metadata.settings.seeds.contains(&run.seed) {
            return Err(invalid(format!(
                "`runs[{i}].seed` {} is not one of `settings.seeds`: the settings would not make this run",
                run.seed
            )));
        }
    }
    if metadata.columns != DATASET_HEADER {
        return Err(invalid(format!(
            "`columns` is `{}`, expected `{DATASET_HEADER}`",
            metadata.columns
        )));
    }
    let mut next_row = 0usize;
    for (i, run) in metadata.runs.iter().enumerate() {
        if run.first_row != next_row {
            return Err(invalid(format!(
                "`runs[{i}].first_row` is {}, expected {next_row} (runs are contiguous, in file order)",
                run.first_row
            )));
        }
        next_row = next_row
            .checked_add(run.rows)
            .filter(|n| *n <= MAX_DATASET_STEPS)
            .ok_or_else(|| {
                invalid(format!(
                    "`runs[{i}].rows`: the runs hold more than {MAX_DATASET_STEPS} rows"
                ))
            })?;
    }
    Ok(metadata)
}

/// At most this many characters of a field or header are quoted in an error message (a file
/// without line ends, or one huge field, must not make a message of megabytes).
const QUOTE_CHARS: usize = 60;

/// `text` for an error message: whole if short, else its first [`QUOTE_CHARS`] characters and
/// its length.
/// Control characters (a NUL, a tab, an escape) are written as escapes (`\u{0}`, `\t`), so a
/// message shows what the field holds: before, `1` followed by a NUL was quoted as `1`, "not a
/// finite number".
fn quoted(text: &str) -> String {
    let shown = |t: &str| -> String {
        t.chars()
            .flat_map(|c| {
                let escaped: Vec<char> = if c.is_control() {
                    c.escape_default().collect()
                } else {
                    vec![c]
                };
                escaped
            })
            .collect()
    };
    match text.char_indices().nth(QUOTE_CHARS) {
        None => shown(text),
        Some((end, _)) => format!("{}... ({} bytes)", shown(&text[..end]), text.len()),
    }
}

/// What is wrong with a header that is not [`DATASET_HEADER`]: the first missing, duplicate
/// or unknown column, else the order.
fn header_problem(header: &str) -> String {
    if header.contains('\r') {
        return "it holds a CR (carriage return) that ends no line: lines must end with LF or CRLF, not CR alone".to_owned();
    }
    if header.trim().is_empty() {
        return format!("the header line is empty, expected `{DATASET_HEADER}`");
    }
    let expected: Vec<&str> = DATASET_HEADER.split(',').collect();
    let found: Vec<&str> = header.split(',').collect();
    for (i, name) in found.iter().enumerate() {
        if let Some(j) = found[..i].iter().position(|n| n == name) {
            return format!(
                "column `{name}` appears twice (columns {} and {})",
                j + 1,
                i + 1
            );
        }
        if !expected.contains(name) {
            return format!("unknown column `{}` (column {})", quoted(name), i + 1);
        }
    }
    if let Some(name) = expected.iter().find(|n| !found.contains(n)) {
        return format!("column `{name}` is missing");
    }
    format!("the columns are in another order than `{DATASET_HEADER}`")
}

fn parse_rows(
    metadata: &DatasetMetadata,
    data_path: &Path,
    data_bytes: &[u8],
) -> IdentifyResult<Vec<RecordedRun>> {
    let csv_error = |line: usize, message: String| IdentifyError::Csv {
        path: data_path.to_owned(),
        line,
        message,
    };
    // The line of the first byte that is no UTF-8 (before, every such file was "line 0").
    let text = std::str::from_utf8(data_bytes).map_err(|e| {
        let valid = &data_bytes[..e.valid_up_to()];
        let line = 1 + valid.iter().filter(|b| **b == b'\n').count();
        let column = 1 + valid.len() - valid.iter().rposition(|b| *b == b'\n').map_or(0, |i| i + 1);
        csv_error(
            line,
            format!(
                "byte {column} of the line (0x{:02X}, offset {} of the file) is not UTF-8 text (collect writes ASCII only)",
                data_bytes[e.valid_up_to()],
                e.valid_up_to()
            ),
        )
    })?;
    if text.starts_with('\u{feff}') {
        return Err(csv_error(1, BYTE_ORDER_MARK.to_owned()));
    }
    if data_bytes.is_empty() {
        return Err(csv_error(
            1,
            format!(
                "{}, expected the header `{DATASET_HEADER}` and the data rows",
                crate::report::metadata::empty_file(data_bytes)
            ),
        ));
    }
    let mut lines = text.lines();
    let header = lines.next().unwrap_or_default();
    if header != DATASET_HEADER {
        return Err(csv_error(
            1,
            format!("header `{}`: {}", quoted(header), header_problem(header)),
        ));
    }
    let columns: Vec<&str> = DATASET_HEADER.split(',').collect();
    let col = |name: &str| columns.iter().position(|c| *c == name).unwrap_or(0);
    let (c_t, c_k, c_u, c_p, c_b) = (
        col("t_end_s"),
        col("k"),
        col("u_pwm"),
        col("y_p_dps"),
        col("y_b_dps"),
    );
    let (c_a, c_f, c_s) = (col("amplitude_deg"), col("frequency_hz"), col("seed"));
    let (c_theta, c_theta_base) = (col("theta_deg"), col("theta_base_deg"));
    let expected: usize = metadata.runs.iter().map(|r| r.rows).sum();
    let gyro_range = metadata.settings.plant.gyro.range;
    let mut runs: Vec<RecordedRun> = metadata
        .runs
        .iter()
        .map(|r| RecordedRun {
            condition: r.condition,
            seed: r.seed,
            steps: Vec::with_capacity(r.rows),
        })
        .collect();
    let mut run_index = 0;
    let mut row = 0usize;
    for (i, line) in lines.enumerate() {
        let number = i + 2;
        if line.trim().is_empty() {
            return Err(csv_error(
                number,
                format!(
                    "an empty line after {row} data rows (the metadata lists {expected}; collect writes no empty line)"
                ),
            ));
        }
        if row == expected {
            return Err(csv_error(
                number,
                format!("more than the {expected} data rows the metadata lists"),
            ));
        }
        while metadata.runs[run_index].rows == runs[run_index].steps.len() {
            run_index += 1;
        }
        let run = &metadata.runs[run_index];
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
                    format!(
                        "`{}` is `{}`, not a finite number",
                        columns[c],
                        quoted(fields[c])
                    ),
                )),
            }
        };
        // The true angles are not trained on, but a value there is a number or empty (not
        // recorded), as `collect` writes them: anything else means the file was altered.
        for c in [c_theta, c_theta_base] {
            if !fields[c].is_empty() {
                value(c).map_err(|_| {
                    csv_error(
                        number,
                        format!(
                            "`{}` is `{}`, neither empty nor a finite number",
                            columns[c],
                            quoted(fields[c])
                        ),
                    )
                })?;
            }
        }
        let k = fields[c_k].parse::<usize>().map_err(|_| {
            csv_error(
                number,
                format!("`k` is `{}`, not a step index", quoted(fields[c_k])),
            )
        })?;
        let step_in_run = runs[run_index].steps.len();
        if k != step_in_run {
            return Err(csv_error(
                number,
                format!(
                    "step index k = {k}, expected {step_in_run} (run of seed {})",
                    run.seed
                ),
            ));
        }
        let t = value(c_t)?;
        let t_expected = (k as f64 + 1.0) * CONTROL_STEP_S;
        if (t - t_expected).abs() > TIME_TOLERANCE * t_expected {
            return Err(csv_error(
                number,
                format!(
                    "`t_end_s` is {t}, expected {t_expected} for k = {k}: the data were sampled at another period than {CONTROL_STEP_S} s"
                ),
            ));
        }
        let condition = Condition::new(value(c_a)?, value(c_f)?);
        if condition != run.condition {
            return Err(csv_error(
                number,
                format!(
                    "`amplitude_deg`, `frequency_hz` are {}, {}; the metadata's run {run_index} is at {}, {}",
                    condition.amplitude_deg,
                    condition.frequency_hz,
                    run.condition.amplitude_deg,
                    run.condition.frequency_hz
                ),
            ));
        }
        if fields[c_s].parse::<u64>().ok() != Some(run.seed) {
            return Err(csv_error(
                number,
                format!(
                    "`seed` is `{}`; the metadata's run {run_index} has seed {}",
                    quoted(fields[c_s]),
                    run.seed
                ),
            ));
        }
        let pwm = value(c_u)?;
        if !(PWM_MIN..=PWM_MAX).contains(&pwm) {
            return Err(csv_error(
                number,
                format!(
                    "`u_pwm` is {pwm}, outside the platform's PWM range [{PWM_MIN}, {PWM_MAX}] (every applied command is clamped to it: these data are not of this platform)"
                ),
            ));
        }
        let reading = |c: usize, base: bool| -> IdentifyResult<f64> {
            let v = value(c)?;
            match reading_problem(v, base, gyro_range) {
                None => Ok(v),
                Some(problem) => Err(csv_error(
                    number,
                    format!("`{}` is `{}`, {problem}", columns[c], quoted(fields[c])),
                )),
            }
        };
        runs[run_index].steps.push(RecordedStep {
            pwm,
            y_p: reading(c_p, false)?,
            y_b: reading(c_b, true)?,
        });
        row += 1;
    }
    if row != expected {
        return Err(csv_error(
            row + 2,
            format!("{row} data rows, the metadata lists {expected}"),
        ));
    }
    Ok(runs)
}

/// The first plant parameter (by its key, nested keys joined by `.`) in which `a` and `b`
/// differ, with both values; `None` when equal.
pub fn plant_difference(
    a: &crate::plant::PlantParams,
    b: &crate::plant::PlantParams,
) -> Option<(String, String, String)> {
    if a == b {
        return None;
    }
    fn walk(
        prefix: &str,
        a: &serde_json::Value,
        b: &serde_json::Value,
    ) -> Option<(String, String, String)> {
        match (a, b) {
            (serde_json::Value::Object(x), serde_json::Value::Object(y)) => {
                x.iter().find_map(|(k, v)| {
                    let key = if prefix.is_empty() {
                        k.clone()
                    } else {
                        format!("{prefix}.{k}")
                    };
                    match y.get(k) {
                        Some(w) => walk(&key, v, w),
                        None => Some((key, v.to_string(), "missing".to_owned())),
                    }
                })
            }
            _ if a != b => Some((prefix.to_owned(), a.to_string(), b.to_string())),
            _ => None,
        }
    }
    let (x, y) = (serde_json::to_value(a).ok()?, serde_json::to_value(b).ok()?);
    walk("", &x, &y).or_else(|| Some(("?".to_owned(), "different".to_owned(), "equal".to_owned())))
}

/// Checks that `datasets` can be fitted together: at least one, every recorded step one a
/// dataset file may hold (finite readings within the gyros' range, a finite PWM in [40, 60],
/// a valid condition: a dataset built or changed in memory is checked as a file is), all
/// collected on the same
/// plant (the differing parameter is named), none given twice (the same data file hash), and
/// no run twice (the same condition, seed and recorded steps, in any dataset of the list).
///
/// # Errors
/// [`IdentifyError::Data`] naming the datasets and the parameter, or the dataset, run and
/// step of a bad value.
pub fn check_datasets(datasets: &[LoadedDataset]) -> IdentifyResult<()> {
    let Some(first) = datasets.first() else {
        return Err(IdentifyError::Data("no dataset given".to_owned()));
    };
    for dataset in datasets {
        check_runs(
            &dataset.dir,
            &dataset.runs,
            dataset.metadata.settings.plant.gyro.range,
        )?;
    }
    for (i, other) in datasets.iter().enumerate().skip(1) {
        if let Some((field, theirs, ours)) = plant_difference(
            &other.metadata.settings.plant,
            &first.metadata.settings.plant,
        ) {
            return Err(IdentifyError::Data(format!(
                "`{}` was collected on another plant than `{}`: `plant.{field}` is {theirs}, not {ours}",
                other.dir.display(),
                first.dir.display()
            )));
        }
        let hash = |d: &LoadedDataset| d.files.last().map(|f| f.sha256.clone());
        if let Some(j) = datasets[..i]
            .iter()
            .position(|d| hash(d).is_some() && hash(d) == hash(other))
        {
            return Err(IdentifyError::Data(format!(
                "`{}` holds the same data as `{}` (dataset {} and {} of the list): each run would count twice",
                other.dir.display(),
                datasets[j].dir.display(),
                j + 1,
                i + 1
            )));
        }
    }
    if let Some(((a, i), (b, j))) = repeated_run(datasets) {
        let run = &datasets[b].runs[j];
        return Err(IdentifyError::Data(format!(
            "run {} of `{}` (condition {} deg, {} Hz, seed {}) holds the same steps as run {} of `{}`: it would count twice",
            j + 1,
            datasets[b].dir.display(),
            run.condition.amplitude_deg,
            run.condition.frequency_hz,
            run.seed,
            i + 1,
            datasets[a].dir.display(),
        )));
    }
    Ok(())
}

/// The first run (dataset index, run index) whose condition, seed and every recorded step
/// equal those of an earlier run, with that earlier run: the same data in another byte form
/// (CRLF line ends, another number spelling, a copy merged into a larger dataset) escapes the
/// file-hash check.
fn repeated_run(datasets: &[LoadedDataset]) -> Option<((usize, usize), (usize, usize))> {
    let key = |r: &RecordedRun| {
        (
            r.condition.amplitude_deg.to_bits(),
            r.condition.frequency_hz.to_bits(),
            r.seed,
            r.steps.len(),
        )
    };
    let mut seen: std::collections::HashMap<_, Vec<(usize, usize)>> =
        std::collections::HashMap::new();
    for (d, dataset) in datasets.iter().enumerate() {
        for (r, run) in dataset.runs.iter().enumerate() {
            let earlier = seen.entry(key(run)).or_default();
            if let Some(&first) = earlier
                .iter()
                .find(|&&(e, f)| datasets[e].runs[f].steps == run.steps)
            {
                return Some((first, (d, r)));
            }
            earlier.push((d, r));
        }
    }
    None
}

/// The columns of `x` whose every row holds the same value (what the data cannot teach).
pub fn constant_columns(x: &sampo_core::learned::FeatureMatrix) -> Vec<usize> {
    let n = x.num_features();
    let mut rows = x.rows();
    let Some(first) = rows.next() else {
        return Vec::new();
    };
    let mut constant = vec![true; n];
    for row in rows {
        for (c, (v, f)) in constant.iter_mut().zip(row.iter().zip(first)) {
            *c &= v == f;
        }
    }
    (0..n).filter(|&j| constant[j]).collect()
}
