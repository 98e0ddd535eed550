//! Least-squares linear regression on the feature row plus optional fixed nonlinear features
//! (`tanh(s * x_j)`, cubes, pairwise products): [`LinearParams`] fits a [`LinearModel`].

use nalgebra::{DMatrix, DVector, SVD};

use crate::learned::error::{LearnedError, LearnedResult};
use crate::learned::features::FeatureMatrix;
use crate::learned::regressor::Regressor;

/// A fixed nonlinear function of the raw features, appended as an extra regression column.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum NonlinearFeature {
    /// `tanh(scale * x[feature])`: a smooth saturation, e.g. Coulomb-like friction.
    Tanh {
        /// Feature column.
        feature: usize,
        /// The scale `s` (finite, non-zero).
        scale: f64,
    },
    /// `x[feature]^3`.
    Cube {
        /// Feature column.
        feature: usize,
    },
    /// `x[a] * x[b]` (`a == b` gives a square).
    Product {
        /// First feature column.
        a: usize,
        /// Second feature column.
        b: usize,
    },
}

impl NonlinearFeature {
    /// `tanh(s * x[feature])` for each of `scales`.
    pub fn tanh_scales(feature: usize, scales: &[f64]) -> Vec<Self> {
        scales
            .iter()
            .map(|&scale| Self::Tanh { feature, scale })
            .collect()
    }

    /// The value of this feature for `row`.
    #[inline]
    ///
    /// A feature index beyond `row` reads NaN (never a panic); fitted models validate their
    /// indices, so this only happens with a row that is too short.
    pub fn eval(&self, row: &[f64]) -> f64 {
        let at = |j: usize| row.get(j).copied().unwrap_or(f64::NAN);
        match *self {
            Self::Tanh { feature, scale } => (scale * at(feature)).tanh(),
            Self::Cube { feature } => {
                let x = at(feature);
                x * x * x
            }
            Self::Product { a, b } => at(a) * at(b),
        }
    }

    /// A readable name given the raw feature names: `tanh(2*u(k))`, `y(k)^3`, `y(k)*u(k)`.
    pub fn name(&self, names: &[String]) -> String {
        let name = |j: usize| names.get(j).cloned().unwrap_or_else(|| format!("f{j}"));
        match *self {
            Self::Tanh { feature, scale } => format!("tanh({scale}*{})", name(feature)),
            Self::Cube { feature } => format!("{}^3", name(feature)),
            Self::Product { a, b } => format!("{}*{}", name(a), name(b)),
        }
    }

    fn validate(&self, index: usize, num_features: usize) -> LearnedResult<()> {
        let columns: &[usize] = match self {
            Self::Tanh { feature, .. } | Self::Cube { feature } => std::slice::from_ref(feature),
            Self::Product { a, b } => &[*a, *b],
        };
        if let Some(&feature) = columns.iter().find(|&&c| c >= num_features) {
            return Err(LearnedError::FeatureIndexOutOfRange {
                index,
                feature,
                num_features,
            });
        }
        if let Self::Tanh { scale, .. } = *self
            && (!scale.is_finite() || scale == 0.0)
        {
            return Err(LearnedError::InvalidScale { index, scale });
        }
        Ok(())
    }
}

/// Settings of the least-squares fit.
///
/// Minimises `||X w + b - y||^2 + ridge * ||w||^2` (the intercept `b` is not penalised) by a
/// singular value decomposition of the column-scaled design matrix, so collinear or constant
/// columns give the minimum-norm solution instead of a failure.
///
/// # Example
/// ```
/// use sampo_core::learned::{FeatureMatrix, LinearParams, Regressor};
///
/// // y = 1 + 2 x0 - 3 x1, noise-free.
/// let rows = vec![0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 2.0, 5.0];
/// let y: Vec<f64> = rows.chunks(2).map(|r| 1.0 + 2.0 * r[0] - 3.0 * r[1]).collect();
/// let x = FeatureMatrix::new(rows, 2).unwrap();
/// let model = LinearParams::default().fit(&x, &y).unwrap();
/// assert!((model.predict_row(&[3.0, 1.0]) - 4.0).abs() < 1e-9);
/// ```
#[derive(Clone, Debug, PartialEq)]
pub struct LinearParams {
    /// Ridge penalty `>= 0` on the coefficients (not the intercept). Default: `0` (plain least
    /// squares).
    pub ridge: f64,
    /// Fit an intercept. Default: `true`.
    pub intercept: bool,
    /// Fixed nonlinear features appended after the raw features. Default: none.
    pub nonlinear: Vec<NonlinearFeature>,
}

impl Default for LinearParams {
    fn default() -> Self {
        Self {
            ridge: 0.0,
            intercept: true,
            nonlinear: Vec::new(),
        }
    }
}

impl LinearParams {
    /// Checks `ridge` (finite, `>= 0`) and each nonlinear feature against `num_features` columns.
    pub fn validate(&self, num_features: usize) -> LearnedResult<()> {
        if !self.ridge.is_finite() || self.ridge < 0.0 {
            return Err(LearnedError::InvalidRidge { value: self.ridge });
        }
        for (index, f) in self.nonlinear.iter().enumerate() {
            f.validate(index, num_features)?;
        }
        Ok(())
    }

    /// Fits the model to rows `x` and targets `y` (`y.len() == x.num_rows()`, all values finite).
    pub fn fit(&self, x: &FeatureMatrix, y: &[f64]) -> LearnedResult<LinearModel> {
        let n_raw = x.num_features();
        self.validate(n_raw)?;
        let rows = x.num_rows();
        if y.len() != rows {
            return Err(LearnedError::DimensionMismatch {
                field: "targets",
                expected: rows,
                found: y.len(),
            });
        }
        if rows == 0 {
            return Err(LearnedError::DimensionMismatch {
                field: "feature rows",
                expected: 1,
                found: 0,
            });
        }
        if let Some(index) = x.as_slice().iter().position(|v| !v.is_finite()) {
            return Err(LearnedError::NonFinite {
                field: "features",
                index,
            });
        }
        if let Some(index) = y.iter().position(|v| !v.is_finite()) {
            return Err(LearnedError::NonFinite {
                field: "targets",
                index,
            });
        }

        // Columns: raw features, nonlinear features, then the intercept.
        let n_terms = n_raw + self.nonlinear.len();
        let n_cols = n_terms + usize::from(self.intercept);
        let ridge_rows = if self.ridge > 0.0 { n_terms } else { 0 };
        let mut a = DMatrix::<f64>::zeros(rows + ridge_rows, n_cols);
        let mut b = DVector::<f64>::zeros(rows + ridge_rows);
        let mut terms = vec![0.0; n_terms];
        for (i, row) in x.rows().enumerate() {
            self.write_terms(row, &mut terms);
            if let Some(j) = terms[n_raw..].iter().position(|v| !v.is_finite()) {
                // A cube or product overflowed.
                return Err(LearnedError::NonFinite {
                    field: "nonlinear features",
                    index: i * self.nonlinear.len() + j,
                });
            }
            for (j, &v) in terms.iter().enumerate() {
                a[(i, j)] = v;
            }
            if self.intercept {
                a[(i, n_terms)] = 1.0;
            }
            b[i] = y[i];
        }
        let sqrt_ridge = self.ridge.sqrt();
        for j in 0..ridge_rows {
            a[(rows + j, j)] = sqrt_ridge;
        }
        // Scale columns to a largest magnitude of 1 (never overflows, unlike the norm) so the
        // rank threshold treats all columns alike and the SVD works on moderate numbers.
        let mut scales = vec![1.0; n_cols];
        for (j, scale) in scales.iter_mut().enumerate() {
            let largest = a.column(j).amax();
            if largest > 0.0 {
                *scale = largest;
                a.column_mut(j).unscale_mut(largest);
            }
        }
        // Bounded iterations: the decomposition of finite, scaled data converges in a few sweeps
        // per column; the bound only guards against a hang.
        let max_iterations = 1000 * n_cols.max(1);
        let svd = SVD::try_new(a, true, true, f64::EPSILON, max_iterations)
            .ok_or(LearnedError::NonFiniteFit)?;
        let largest = svd.singular_values.max();
        let tolerance = largest * (rows + ridge_rows).max(n_cols) as f64 * f64::EPSILON;
        let solution = svd
            .solve(&b, tolerance)
            .map_err(|_| LearnedError::NonFiniteFit)?;
        let mut coefficients: Vec<f64> = (0..n_terms).map(|j| solution[j] / scales[j]).collect();
        let intercept = if self.intercept {
            solution[n_terms] / scales[n_terms]
        } else {
            0.0
        };
        if !intercept.is_finite() || coefficients.iter().any(|c| !c.is_finite()) {
            return Err(LearnedError::NonFiniteFit);
        }
        let nonlinear_coefficients = coefficients.split_off(n_raw);
        Ok(LinearModel {
            coefficients,
            nonlinear: self.nonlinear.clone(),
            nonlinear_coefficients,
            intercept,
        })
    }

    fn write_terms(&self, row: &[f64], terms: &mut [f64]) {
        let n_raw = row.len();
        terms[..n_raw].copy_from_slice(row);
        for (t, f) in terms[n_raw..].iter_mut().zip(&self.nonlinear) {
            *t = f.eval(row);
        }
    }
}

/// A fitted linear model:
/// `f(x) = intercept + sum_j w_j x_j + sum_i v_i phi_i(x)`, summed in this order.
#[derive(Clone, Debug, PartialEq)]
pub struct LinearModel {
    coefficients: Vec<f64>,
    nonlinear: Vec<NonlinearFeature>,
    nonlinear_coefficients: Vec<f64>,
    intercept: f64,
}

impl LinearModel {
    /// A model from explicit coefficients (`nonlinear_coefficients.len() == nonlinear.len()`,
    /// nonlinear features referring to existing columns, every value finite).
    pub fn new(
        coefficients: Vec<f64>,
        intercept: f64,
        nonlinear: Vec<NonlinearFeature>,
        nonlinear_coefficients: Vec<f64>,
    ) -> LearnedResult<Self> {
        if nonlinear_coefficients.len() != nonlinear.len() {
            return Err(LearnedError::DimensionMismatch {
                field: "nonlinear_coefficients",
                expected: nonlinear.len(),
                found: nonlinear_coefficients.len(),
            });
        }
        for (index, f) in nonlinear.iter().enumerate() {
            f.validate(index, coefficients.len())?;
        }
        if let Some(index) = coefficients.iter().position(|v| !v.is_finite()) {
            return Err(LearnedError::NonFinite {
                field: "coefficients",
                index,
            });
        }
        if let Some(index) = nonlinear_coefficients.iter().position(|v| !v.is_finite()) {
            return Err(LearnedError::NonFinite {
                field: "nonlinear_coefficients",
                index,
            });
        }
        if !intercept.is_finite() {
            return Err(LearnedError::NonFinite {
                field: "intercept",
                index: 0,
            });
        }
        Ok(Self {
            coefficients,
            nonlinear,
            nonlinear_coefficients,
            intercept,
        })
    }

    /// Coefficients of the raw features.
    pub fn coefficients(&self) -> &[f64] {
        &self.coefficients
    }

    /// The nonlinear features and their coefficients.
    pub fn nonlinear(&self) -> impl Iterator<Item = (&NonlinearFeature, f64)> {
        self.nonlinear
            .iter()
            .zip(self.nonlinear_coefficients.iter().copied())
    }

    /// The intercept (0 when fitted without one).
    pub fn intercept(&self) -> f64 {
        self.intercept
    }
}

impl Regressor for LinearModel {
    fn num_features(&self) -> usize {
        self.coefficients.len()
    }

    #[inline]
    fn predict_row(&self, row: &[f64]) -> f64 {
        let mut acc = self.intercept;
        for (w, x) in self.coefficients.iter().zip(row) {
            acc += w * x;
        }
        for (f, v) in self.nonlinear.iter().zip(&self.nonlinear_coefficients) {
            acc += v * f.eval(row);
        }
        acc
    }
}
