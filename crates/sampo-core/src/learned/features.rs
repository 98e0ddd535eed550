//! NARX feature layout: which lags of the output, the inputs and the exogenous signals feed the
//! model, their names, and the training matrix built from recorded sequences.
//!
//! # Time convention
//! A recording holds, for each sample time `t`, the output `y(t)`, the input `u(t)` applied from
//! `t` to `t + 1`, and the exogenous signals `e(t)`. The model predicts `y(t + 1)` (or the
//! increment `y(t + 1) - y(t)`) from features at time `t`:
//! - output offsets `o <= 0`: `y(t + o)` (`0` is the latest measurement),
//! - input offsets `o <= 0`: `u(t + o)` (`0` is the input being applied),
//! - exogenous offsets of any sign: `e(t + o)` (past values for `o < 0`, the current value for
//!   `o = 0`, forecasts for `o > 0`).
//!
//! Feature names are `name(k)`, `name(k-2)`, `name(k+1)`: parentheses rather than brackets,
//! because LightGBM rejects feature names containing `[ ] { } " , :`.

use crate::learned::error::{LearnedError, LearnedResult};

/// The largest offset magnitude a signal may use (bounds the lag buffers).
pub const MAX_OFFSET: i32 = 10_000;

/// One named signal and the time offsets at which it enters the features, in feature order.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Signal {
    /// Name used in feature names (ASCII letters, digits, `_`).
    pub name: String,
    /// Offsets relative to the current time `k` (see the module docs); `-1` is `k-1`.
    pub offsets: Vec<i32>,
}

impl Signal {
    /// A signal with explicit offsets.
    pub fn new(name: impl Into<String>, offsets: impl Into<Vec<i32>>) -> Self {
        Self {
            name: name.into(),
            offsets: offsets.into(),
        }
    }

    /// A signal with the `count` most recent values: offsets `0, -1, ..., -(count - 1)`.
    pub fn lags(name: impl Into<String>, count: usize) -> Self {
        let count = count.min(MAX_OFFSET as usize + 1) as i32;
        Self::new(name, (0..count).map(|o| -o).collect::<Vec<_>>())
    }

    /// The feature name of this signal at `offset`: `y(k)`, `y(k-1)`, `e0(k+2)`.
    pub fn feature_name(&self, offset: i32) -> String {
        match offset {
            0 => format!("{}(k)", self.name),
            o if o < 0 => format!("{}(k{o})", self.name),
            o => format!("{}(k+{o})", self.name),
        }
    }

    /// Number of past values (before `k`) the signal needs: `max(0, -min(offsets))`.
    fn past_len(&self) -> usize {
        self.offsets
            .iter()
            .map(|&o| (-o).max(0) as usize)
            .max()
            .unwrap_or(0)
    }

    /// Largest forward offset, `max(0, max(offsets))`.
    fn ahead(&self) -> usize {
        self.offsets
            .iter()
            .map(|&o| o.max(0) as usize)
            .max()
            .unwrap_or(0)
    }

    fn validate(&self, allow_future: bool) -> LearnedResult<()> {
        let valid_name = !self.name.is_empty()
            && self
                .name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '_');
        if !valid_name {
            return Err(LearnedError::InvalidSignalName {
                name: self.name.clone(),
            });
        }
        for (i, &offset) in self.offsets.iter().enumerate() {
            if offset.unsigned_abs() > MAX_OFFSET as u32 {
                return Err(LearnedError::OffsetTooLarge {
                    signal: self.name.clone(),
                    offset,
                    max: MAX_OFFSET,
                });
            }
            if offset > 0 && !allow_future {
                return Err(LearnedError::FutureOffset {
                    signal: self.name.clone(),
                    offset,
                });
            }
            if self.offsets[..i].contains(&offset) {
                return Err(LearnedError::DuplicateOffset {
                    signal: self.name.clone(),
                    offset,
                });
            }
        }
        Ok(())
    }
}

/// What the regressor predicts.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Target {
    /// The next output `y(k+1)`.
    Absolute,
    /// The increment `y(k+1) - y(k)` (usually easier to learn for slow outputs).
    #[default]
    Increment,
}

/// The NARX feature layout: output lags, input lags and exogenous lags or forecasts, in this
/// feature order (output first, then each input, then each exogenous signal).
///
/// A plain struct; [`FeatureSpec::validate`] is called by everything that consumes a spec.
///
/// # Example
/// ```
/// use sampo_core::learned::{FeatureSpec, Signal, Target};
///
/// let spec = FeatureSpec {
///     output: Signal::lags("y", 2),
///     inputs: vec![Signal::lags("u", 1)],
///     exogenous: vec![Signal::new("e0", [0, 1])],
///     target: Target::Increment,
/// };
/// assert_eq!(
///     spec.feature_names().unwrap(),
///     ["y(k)", "y(k-1)", "u(k)", "e0(k)", "e0(k+1)"]
/// );
/// ```
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct FeatureSpec {
    /// The output `y`. Default: `y` at offsets `0, -1`.
    pub output: Signal,
    /// One signal per control input; their number is the control dimension `n_u`. Default: one
    /// input `u` at offset `0`.
    pub inputs: Vec<Signal>,
    /// Exogenous signals (measured, with forecasts over the horizon). Default: none.
    pub exogenous: Vec<Signal>,
    /// What the regressor predicts. Default: [`Target::Increment`].
    pub target: Target,
}

impl Default for FeatureSpec {
    fn default() -> Self {
        Self {
            output: Signal::lags("y", 2),
            inputs: vec![Signal::lags("u", 1)],
            exogenous: Vec::new(),
            target: Target::Increment,
        }
    }
}

impl FeatureSpec {
    /// Checks the spec: at least one feature and one input signal; valid, distinct signal names;
    /// no repeated offset within a signal; output and input offsets `<= 0`; offsets within
    /// [`MAX_OFFSET`].
    pub fn validate(&self) -> LearnedResult<()> {
        if self.inputs.is_empty() {
            return Err(LearnedError::NoInputs);
        }
        self.output.validate(false)?;
        for input in &self.inputs {
            input.validate(false)?;
        }
        for exo in &self.exogenous {
            exo.validate(true)?;
        }
        let signals: Vec<&Signal> = self.signals().collect();
        for (i, s) in signals.iter().enumerate() {
            if signals[..i].iter().any(|p| p.name == s.name) {
                return Err(LearnedError::DuplicateSignalName {
                    name: s.name.clone(),
                });
            }
        }
        if self.num_features() == 0 {
            return Err(LearnedError::EmptySpec);
        }
        Ok(())
    }

    /// All signals in feature order.
    fn signals(&self) -> impl Iterator<Item = &Signal> {
        std::iter::once(&self.output)
            .chain(&self.inputs)
            .chain(&self.exogenous)
    }

    /// Number of features a row holds.
    pub fn num_features(&self) -> usize {
        self.signals().map(|s| s.offsets.len()).sum()
    }

    /// Number of control inputs `n_u`.
    pub fn num_inputs(&self) -> usize {
        self.inputs.len()
    }

    /// Number of exogenous signals `n_e`.
    pub fn num_exogenous(&self) -> usize {
        self.exogenous.len()
    }

    /// The feature names in row order (valid LightGBM `feature_names`).
    pub fn feature_names(&self) -> LearnedResult<Vec<String>> {
        self.validate()?;
        Ok(self
            .signals()
            .flat_map(|s| s.offsets.iter().map(move |&o| s.feature_name(o)))
            .collect())
    }

    /// Samples of history before `t` a training row at time `t` needs.
    pub fn history_len(&self) -> usize {
        self.signals().map(Signal::past_len).max().unwrap_or(0)
    }

    /// Samples after `t` a training row at time `t` needs: at least 1 (the target `y(t+1)`),
    /// more for exogenous forecasts.
    pub fn lookahead_len(&self) -> usize {
        self.exogenous
            .iter()
            .map(Signal::ahead)
            .max()
            .unwrap_or(0)
            .max(1)
    }
}

/// A row-major matrix of feature rows, with one name per column.
#[derive(Clone, Debug, PartialEq)]
pub struct FeatureMatrix {
    values: Vec<f64>,
    num_features: usize,
    names: Vec<String>,
}

impl FeatureMatrix {
    /// A matrix from row-major values (`values.len()` a multiple of `num_features >= 1`), with
    /// columns named `f0, f1, ...`. Values may be NaN (missing) for models that accept it; the
    /// linear fit rejects them.
    pub fn new(values: Vec<f64>, num_features: usize) -> LearnedResult<Self> {
        let names = (0..num_features).map(|j| format!("f{j}")).collect();
        Self::with_names(values, names)
    }

    /// A matrix with the given column names (their number is the number of features).
    pub fn with_names(values: Vec<f64>, names: Vec<String>) -> LearnedResult<Self> {
        let num_features = names.len();
        if num_features == 0 {
            return Err(LearnedError::ZeroFeatures);
        }
        if !values.len().is_multiple_of(num_features) {
            return Err(LearnedError::DimensionMismatch {
                field: "feature values",
                expected: values.len().div_ceil(num_features) * num_features,
                found: values.len(),
            });
        }
        Ok(Self {
            values,
            num_features,
            names,
        })
    }

    /// Number of rows.
    pub fn num_rows(&self) -> usize {
        self.values.len() / self.num_features
    }

    /// Number of features (columns).
    pub fn num_features(&self) -> usize {
        self.num_features
    }

    /// Column names.
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// Row `i`.
    ///
    /// # Panics
    /// If `i >= num_rows()`.
    pub fn row(&self, i: usize) -> &[f64] {
        &self.values[i * self.num_features..(i + 1) * self.num_features]
    }

    /// All values, row-major.
    pub fn as_slice(&self) -> &[f64] {
        &self.values
    }

    /// Iterator over the rows.
    pub fn rows(&self) -> std::slice::ChunksExact<'_, f64> {
        self.values.chunks_exact(self.num_features)
    }
}

/// One recorded experiment, all sequences of the same length `T`, row-major per time step.
#[derive(Clone, Copy, Debug)]
pub struct Recording<'a> {
    /// `y(t)`, `T` values.
    pub outputs: &'a [f64],
    /// `u(t)`, `T x n_u` values.
    pub inputs: &'a [f64],
    /// `e(t)`, `T x n_e` values (empty when there are no exogenous signals).
    pub exogenous: &'a [f64],
}

/// Checks each `(field, values, expected length)`: the length first, then that every value is
/// finite; the first failure names its field (and the index of a non-finite value).
pub(crate) fn check_finite_fields(checks: &[(&'static str, &[f64], usize)]) -> LearnedResult<()> {
    for &(field, values, expected) in checks {
        if values.len() != expected {
            return Err(LearnedError::DimensionMismatch {
                field,
                expected,
                found: values.len(),
            });
        }
        if let Some(index) = values.iter().position(|v| !v.is_finite()) {
            return Err(LearnedError::NonFinite { field, index });
        }
    }
    Ok(())
}

impl Recording<'_> {
    /// Number of samples `T`.
    pub fn len(&self) -> usize {
        self.outputs.len()
    }

    /// Whether the recording has no sample.
    pub fn is_empty(&self) -> bool {
        self.outputs.is_empty()
    }

    /// Checks the lengths against `spec` and that every value is finite.
    pub fn validate(&self, spec: &FeatureSpec) -> LearnedResult<()> {
        let t = self.outputs.len();
        let checks: [(&'static str, &[f64], usize); 3] = [
            ("outputs", self.outputs, t),
            ("inputs", self.inputs, t * spec.num_inputs()),
            ("exogenous", self.exogenous, t * spec.num_exogenous()),
        ];
        check_finite_fields(&checks)
    }

    /// The feature row at time `t` (no bounds checks beyond slice indexing; callers ensure
    /// `history_len() <= t` and `t + lookahead_len() < T`).
    pub(crate) fn write_row(&self, spec: &FeatureSpec, t: usize, row: &mut [f64]) {
        let n_u = spec.num_inputs();
        let n_e = spec.num_exogenous();
        let at = |o: i32| (t as i64 + o as i64) as usize;
        let mut j = 0;
        for &o in &spec.output.offsets {
            row[j] = self.outputs[at(o)];
            j += 1;
        }
        for (ch, input) in spec.inputs.iter().enumerate() {
            for &o in &input.offsets {
                row[j] = self.inputs[at(o) * n_u + ch];
                j += 1;
            }
        }
        for (ch, exo) in spec.exogenous.iter().enumerate() {
            for &o in &exo.offsets {
                row[j] = self.exogenous[at(o) * n_e + ch];
                j += 1;
            }
        }
    }

    /// The training target at time `t`.
    pub(crate) fn target(&self, spec: &FeatureSpec, t: usize) -> f64 {
        match spec.target {
            Target::Absolute => self.outputs[t + 1],
            Target::Increment => self.outputs[t + 1] - self.outputs[t],
        }
    }
}

/// Features and targets for fitting a NARX regressor.
#[derive(Clone, Debug, PartialEq)]
pub struct TrainingSet {
    /// One row per usable time step of every recording, columns named by the spec.
    pub features: FeatureMatrix,
    /// The target of each row (`y(t+1)` or `y(t+1) - y(t)`, per [`FeatureSpec::target`]).
    pub targets: Vec<f64>,
    /// `(recording index, time t)` of each row.
    pub origins: Vec<(usize, usize)>,
}

/// Builds the training matrix from recorded sequences: one row per time `t` of each recording with
/// `history_len() <= t` and `t + lookahead_len() < T`.
///
/// # Example
/// ```
/// use sampo_core::learned::{build_training_set, FeatureSpec, Recording, Signal, Target};
///
/// let spec = FeatureSpec {
///     output: Signal::lags("y", 2),
///     inputs: vec![Signal::lags("u", 1)],
///     exogenous: vec![],
///     target: Target::Absolute,
/// };
/// let y = [0.0, 1.0, 2.0, 3.0];
/// let u = [10.0, 11.0, 12.0, 13.0];
/// let set = build_training_set(&spec, &[Recording { outputs: &y, inputs: &u, exogenous: &[] }])
///     .unwrap();
/// // Rows at t = 1 and t = 2: [y(t), y(t-1), u(t)] -> y(t+1).
/// assert_eq!(set.features.as_slice(), [1.0, 0.0, 11.0, 2.0, 1.0, 12.0]);
/// assert_eq!(set.targets, [2.0, 3.0]);
/// ```
pub fn build_training_set(
    spec: &FeatureSpec,
    recordings: &[Recording<'_>],
) -> LearnedResult<TrainingSet> {
    let names = spec.feature_names()?;
    let n = names.len();
    let history = spec.history_len();
    let ahead = spec.lookahead_len();
    for rec in recordings {
        rec.validate(spec)?;
    }
    let rows: usize = recordings
        .iter()
        .map(|r| r.len().saturating_sub(history + ahead))
        .sum();
    if rows == 0 {
        return Err(LearnedError::NoTrainingRows {
            needed: history + ahead + 1,
        });
    }
    let mut values = vec![0.0; rows * n];
    let mut targets = Vec::with_capacity(rows);
    let mut origins = Vec::with_capacity(rows);
    let mut i = 0;
    for (r, rec) in recordings.iter().enumerate() {
        for t in history..rec.len().saturating_sub(ahead) {
            rec.write_row(spec, t, &mut values[i * n..(i + 1) * n]);
            targets.push(rec.target(spec, t));
            origins.push((r, t));
            i += 1;
        }
    }
    Ok(TrainingSet {
        features: FeatureMatrix::with_names(values, names)?,
        targets,
        origins,
    })
}
