//! [`Dataset`]: validated training data (features, targets, feature names).

use super::error::{Result, TrainError};

/// Largest target magnitude accepted: gradients stay far inside single precision, in which
/// LightGBM (and so the trainer) keeps them.
pub const MAX_TARGET: f64 = 1e30;

/// Largest feature magnitude accepted: thresholds lie just above midpoints of training values,
/// so within +-1e300 every written threshold routes the training rows as the binning does.
pub const MAX_FEATURE: f64 = 1e300;

/// Features and regression targets, checked once at construction.
///
/// Stored row-major. NaN features mean "missing" (see the module docs for how training treats
/// them); features beyond [`MAX_FEATURE`] (including infinities) and targets that are not finite
/// or beyond [`MAX_TARGET`] are rejected.
#[derive(Debug, Clone, PartialEq)]
pub struct Dataset {
    features: Vec<f64>,
    num_features: usize,
    targets: Vec<f64>,
    feature_names: Vec<String>,
}

impl Dataset {
    /// From a flat row-major buffer of `targets.len() * num_features` values.
    pub fn from_row_major(
        features: Vec<f64>,
        num_features: usize,
        targets: Vec<f64>,
    ) -> Result<Self> {
        if num_features == 0 {
            return Err(TrainError::NoFeatures);
        }
        if !features.len().is_multiple_of(num_features) {
            return Err(TrainError::FeatureBufferLength {
                len: features.len(),
                num_features,
            });
        }
        let rows = features.len() / num_features;
        if rows != targets.len() {
            return Err(TrainError::TargetCount {
                rows,
                targets: targets.len(),
            });
        }
        let dataset = Self {
            features,
            num_features,
            targets,
            feature_names: default_names(num_features),
        };
        dataset.check_values()?;
        Ok(dataset)
    }

    /// From rows of equal length.
    pub fn from_rows<R: AsRef<[f64]>>(rows: &[R], targets: Vec<f64>) -> Result<Self> {
        let Some(first) = rows.first() else {
            return Err(TrainError::NoRows);
        };
        let num_features = first.as_ref().len();
        if num_features == 0 {
            return Err(TrainError::NoFeatures);
        }
        let mut features = Vec::with_capacity(rows.len() * num_features);
        for (row, values) in rows.iter().enumerate() {
            let values = values.as_ref();
            if values.len() != num_features {
                return Err(TrainError::RaggedRow {
                    row,
                    expected: num_features,
                    found: values.len(),
                });
            }
            features.extend_from_slice(values);
        }
        Self::from_row_major(features, num_features, targets)
    }

    /// From feature columns of equal length (column-major).
    pub fn from_columns<C: AsRef<[f64]>>(columns: &[C], targets: Vec<f64>) -> Result<Self> {
        let Some(first) = columns.first() else {
            return Err(TrainError::NoFeatures);
        };
        let rows = first.as_ref().len();
        for (feature, column) in columns.iter().enumerate() {
            if column.as_ref().len() != rows {
                return Err(TrainError::RaggedColumn {
                    feature,
                    expected: rows,
                    found: column.as_ref().len(),
                });
            }
        }
        let mut features = Vec::with_capacity(rows * columns.len());
        for row in 0..rows {
            features.extend(columns.iter().map(|c| c.as_ref()[row]));
        }
        Self::from_row_major(features, columns.len(), targets)
    }

    /// Replace the default names (`Column_0`, `Column_1`, ... as LightGBM names them). A name
    /// must be non-empty and free of spaces, line breaks and NULs, so that a model file holds it
    /// ([`TrainError::InvalidFeatureName`] otherwise); tabs, `=` and non-ASCII characters are
    /// kept, as LightGBM keeps them.
    pub fn with_feature_names<S: Into<String>>(
        mut self,
        names: impl IntoIterator<Item = S>,
    ) -> Result<Self> {
        let names: Vec<String> = names.into_iter().map(Into::into).collect();
        if names.len() != self.num_features {
            return Err(TrainError::FeatureNameCount {
                expected: self.num_features,
                found: names.len(),
            });
        }
        if let Some((index, name)) = names
            .iter()
            .enumerate()
            .find(|(_, n)| !crate::lightgbm::is_writable_feature_name(n))
        {
            return Err(TrainError::InvalidFeatureName {
                index,
                name: name.clone(),
            });
        }
        self.feature_names = names;
        Ok(self)
    }

    fn check_values(&self) -> Result<()> {
        if self.targets.is_empty() {
            return Err(TrainError::NoRows);
        }
        if self.targets.len() > u32::MAX as usize {
            return Err(TrainError::TooManyRows {
                rows: self.targets.len(),
                limit: u32::MAX as usize,
            });
        }
        if let Some((row, &value)) = self
            .targets
            .iter()
            .enumerate()
            .find(|(_, t)| t.is_nan() || t.abs() > MAX_TARGET)
        {
            return Err(TrainError::TargetOutOfRange { row, value });
        }
        if let Some((i, &value)) = self
            .features
            .iter()
            .enumerate()
            .find(|(_, x)| x.abs() > MAX_FEATURE)
        {
            return Err(TrainError::FeatureOutOfRange {
                row: i / self.num_features,
                feature: i % self.num_features,
                value,
            });
        }
        Ok(())
    }

    /// Number of rows.
    #[inline]
    pub fn num_rows(&self) -> usize {
        self.targets.len()
    }

    /// Number of features per row.
    #[inline]
    pub fn num_features(&self) -> usize {
        self.num_features
    }

    /// The features of row `i`.
    ///
    /// # Panics
    /// If `i >= num_rows()`.
    #[inline]
    pub fn row(&self, i: usize) -> &[f64] {
        &self.features[i * self.num_features..(i + 1) * self.num_features]
    }

    /// Feature `feature` of row `row`.
    ///
    /// # Panics
    /// If either index is out of range.
    #[inline]
    pub fn value(&self, row: usize, feature: usize) -> f64 {
        assert!(feature < self.num_features, "feature index out of range");
        self.features[row * self.num_features + feature]
    }

    /// The targets, one per row.
    #[inline]
    pub fn targets(&self) -> &[f64] {
        &self.targets
    }

    /// The feature names, one per feature.
    #[inline]
    pub fn feature_names(&self) -> &[String] {
        &self.feature_names
    }
}

fn default_names(n: usize) -> Vec<String> {
    (0..n).map(|i| format!("Column_{i}")).collect()
}
