//! The paper's compensation model (Section 3.3, Algorithm 2 steps 3-7): [`PaperSettings`] fit a
//! [`PaperCompensation`] from the main model's residuals at several training conditions.
//!
//! 1. The inputs (the paper: PWM values) of all conditions are clustered into `N_e` groups by
//!    optimal 1-D k-means ([`KMeans1d`]); `N_e` is fixed (default 20) or chosen by the paper's
//!    smallest-variance rule ([`ClusterCount::SmallestVariance`]).
//! 2. Per cluster and training condition, the residuals (measured minus model output) are
//!    summarised by a Gaussian: mean and (unbiased) variance.
//! 3. Per cluster, the means and the variances are each regressed on a polynomial basis of the
//!    condition's features ([`ConditionBasis`]; the paper: constant, first- and second-order
//!    terms, `K_mu * [b_A(A), b_w(w)]`).
//!
//! Online, [`PaperCompensation::evaluate`] gives every cluster's residual distribution at the
//! current condition; the [`Compensated`](crate::compensation::Compensated) wrapper adds it in
//! rollouts.
//!
//! Features are standardised over the training conditions before the basis is formed (the
//! span of the basis, and so the fit, is unchanged; the least squares is better conditioned).
//! Extrapolated variances are clamped at zero.

use nalgebra::{DMatrix, DVector};

use crate::compensation::error::{
    CompensationError, CompensationResult, check_finite, check_positive,
};
use crate::compensation::kmeans::KMeans1d;

/// The most condition features a compensation takes (keeps the online basis on the stack).
pub const MAX_CONDITION_FEATURES: usize = 8;

/// The longest basis: [`ConditionBasis::QuadraticWithCross`] of [`MAX_CONDITION_FEATURES`].
const MAX_BASIS: usize = ConditionBasis::QuadraticWithCross.len(MAX_CONDITION_FEATURES);

/// How many input clusters `N_e` to use.
#[derive(Clone, Debug, PartialEq)]
pub enum ClusterCount {
    /// Exactly this many (the paper's default is 20).
    Fixed(usize),
    /// The paper's rule: fit every candidate and keep the one whose Gaussians have the
    /// smallest pooled variance (sum over cells of `(n - 1) s^2` over the sum of `n - 1`);
    /// ties go to the smaller count. More clusters rarely raise the pooled variance, so bound
    /// the candidates to counts the data supports.
    SmallestVariance(Vec<usize>),
}

/// The polynomial basis in the (standardised) condition features `z_1..z_d`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[non_exhaustive]
pub enum ConditionBasis {
    /// `1, z_i`: `1 + d` coefficients.
    Linear,
    /// The paper: `1, z_i, z_i^2`: `1 + 2d` coefficients.
    #[default]
    Quadratic,
    /// `1, z_i, z_i^2, z_i z_j (i < j)`: `1 + 2d + d(d-1)/2` coefficients.
    QuadraticWithCross,
}

impl ConditionBasis {
    /// Number of basis functions for `d` features.
    pub const fn len(self, d: usize) -> usize {
        match self {
            Self::Linear => 1 + d,
            Self::Quadratic => 1 + 2 * d,
            Self::QuadraticWithCross => 1 + 2 * d + d * d.saturating_sub(1) / 2,
        }
    }

    /// Writes the basis of `z` into `out` (`out.len() == self.len(z.len())`).
    fn write(self, z: &[f64], out: &mut [f64]) {
        out[0] = 1.0;
        let d = z.len();
        out[1..=d].copy_from_slice(z);
        if self == Self::Linear {
            return;
        }
        for (o, &v) in out[1 + d..1 + 2 * d].iter_mut().zip(z) {
            *o = v * v;
        }
        if self == Self::QuadraticWithCross {
            let mut c = 1 + 2 * d;
            for i in 0..d {
                for j in i + 1..d {
                    out[c] = z[i] * z[j];
                    c += 1;
                }
            }
        }
    }
}

/// Settings of the paper's compensation fit.
#[derive(Clone, Debug, PartialEq)]
pub struct PaperSettings {
    /// Number of input clusters `N_e`; default `Fixed(20)` (the paper).
    pub clusters: ClusterCount,
    /// Basis of the regression over conditions; default [`ConditionBasis::Quadratic`] (paper).
    pub basis: ConditionBasis,
    /// Residuals a (cluster, condition) cell needs to enter the regression (`>= 2`); default 5.
    pub min_points: usize,
    /// Ridge penalty on the non-constant coefficients (finite, `>= 0`); default 0 (plain least
    /// squares, as the paper). With `ridge > 0` a cluster seen at fewer conditions than the
    /// basis has coefficients is still fitted (shrunk towards its mean) instead of an error.
    pub ridge: f64,
}

impl Default for PaperSettings {
    /// `clusters = Fixed(20)`, `basis = Quadratic`, `min_points = 5`, `ridge = 0`.
    fn default() -> Self {
        Self {
            clusters: ClusterCount::Fixed(20),
            basis: ConditionBasis::Quadratic,
            min_points: 5,
            ridge: 0.0,
        }
    }
}

impl PaperSettings {
    /// Checks every field.
    ///
    /// # Errors
    /// [`CompensationError::InvalidSetting`] naming the field.
    pub fn validate(&self) -> CompensationResult<()> {
        let candidates: &[usize] = match &self.clusters {
            ClusterCount::Fixed(n) => std::slice::from_ref(n),
            ClusterCount::SmallestVariance(c) => c,
        };
        if candidates.is_empty() {
            return Err(crate::setting::InvalidSetting::new(
                "clusters",
                0usize,
                "needs at least one candidate",
            )
            .into());
        }
        if let Some(&n) = candidates.iter().find(|&&n| n == 0) {
            return Err(
                crate::setting::InvalidSetting::new("clusters", n, "must be at least 1").into(),
            );
        }
        if self.min_points < 2 {
            return Err(crate::setting::InvalidSetting::new(
                "min_points",
                self.min_points,
                "must be at least 2 (a variance needs two residuals)",
            )
            .into());
        }
        if !(self.ridge.is_finite() && self.ridge >= 0.0) {
            return Err(crate::setting::InvalidSetting::new(
                "ridge",
                self.ridge,
                "must be finite and >= 0",
            )
            .into());
        }
        Ok(())
    }

    /// Fits the compensation from the main model's residuals at each training condition.
    ///
    /// # Errors
    /// Invalid settings; no condition, features of different lengths or more than
    /// [`MAX_CONDITION_FEATURES`]; inputs and residuals of different lengths; non-finite data;
    /// too few distinct inputs for the clusters; a cluster without enough residuals
    /// ([`CompensationError::EmptyCluster`]); an under-determined regression
    /// ([`CompensationError::DegenerateRegression`]). With
    /// [`ClusterCount::SmallestVariance`], candidates that fail are skipped
    /// ([`CompensationError::NoCandidate`] if all do).
    pub fn fit(&self, conditions: &[ConditionData<'_>]) -> CompensationResult<PaperCompensation> {
        self.validate()?;
        let d = check_conditions(conditions)?;
        let pooled: Vec<f64> = conditions
            .iter()
            .flat_map(|c| c.inputs.iter().copied())
            .collect();
        match &self.clusters {
            ClusterCount::Fixed(n) => self.fit_with(conditions, d, &pooled, *n),
            ClusterCount::SmallestVariance(candidates) => {
                let mut best: Option<PaperCompensation> = None;
                let mut scores = Vec::with_capacity(candidates.len());
                let mut last = None;
                for &n in candidates {
                    match self.fit_with(conditions, d, &pooled, n) {
                        Ok(fit) => {
                            scores.push(CandidateScore {
                                clusters: n,
                                pooled_variance: fit.pooled_variance,
                            });
                            let better = best.as_ref().is_none_or(|b| {
                                fit.pooled_variance < b.pooled_variance
                                    || (fit.pooled_variance == b.pooled_variance
                                        && fit.num_clusters() < b.num_clusters())
                            });
                            if better {
                                best = Some(fit);
                            }
                        }
                        Err(e) => last = Some(e),
                    }
                }
                match best {
                    Some(mut fit) => {
                        fit.selection = scores;
                        Ok(fit)
                    }
                    None => Err(CompensationError::NoCandidate {
                        last: Box::new(last.expect("a candidate exists and failed")),
                    }),
                }
            }
        }
    }

    fn fit_with(
        &self,
        conditions: &[ConditionData<'_>],
        d: usize,
        pooled: &[f64],
        n_clusters: usize,
    ) -> CompensationResult<PaperCompensation> {
        let clusters = KMeans1d::fit(pooled, n_clusters)?;
        let n_cond = conditions.len();
        // Per (cluster, condition): count, mean and M2 (Welford).
        let mut stats = vec![(0usize, 0.0f64, 0.0f64); n_clusters * n_cond];
        for (c, cond) in conditions.iter().enumerate() {
            for (&u, &r) in cond.inputs.iter().zip(cond.residuals) {
                let (n, mean, m2) = &mut stats[clusters.assign(u) * n_cond + c];
                *n += 1;
                let delta = r - *mean;
                *mean += delta / *n as f64;
                *m2 += delta * (r - *mean);
            }
        }
        let (center, scale) = standardisation(conditions, d);
        let p = self.basis.len(d);
        let mut z = vec![0.0; d];
        let mut row = vec![0.0; p];
        let mut mean_coef = Vec::with_capacity(n_clusters * p);
        let mut var_coef = Vec::with_capacity(n_clusters * p);
        let (mut pooled_num, mut pooled_den) = (0.0, 0.0);
        for j in 0..n_clusters {
            let cells: Vec<(usize, f64, f64)> = (0..n_cond)
                .filter(|&c| stats[j * n_cond + c].0 >= self.min_points)
                .map(|c| {
                    let (n, mean, m2) = stats[j * n_cond + c];
                    pooled_num += m2;
                    pooled_den += (n - 1) as f64;
                    (c, mean, m2 / (n - 1) as f64)
                })
                .collect();
            if cells.is_empty() {
                return Err(CompensationError::EmptyCluster {
                    cluster: j,
                    min_points: self.min_points,
                });
            }
            let mut x = DMatrix::zeros(cells.len(), p);
            for (i, &(c, _, _)) in cells.iter().enumerate() {
                standardise(conditions[c].features, &center, &scale, &mut z);
                self.basis.write(&z, &mut row);
                for (col, &v) in row.iter().enumerate() {
                    x[(i, col)] = v;
                }
            }
            let means = DVector::from_iterator(cells.len(), cells.iter().map(|c| c.1));
            let vars = DVector::from_iterator(cells.len(), cells.iter().map(|c| c.2));
            let (bm, bv) = regress(&x, &means, &vars, self.ridge).map_err(|rank| {
                CompensationError::DegenerateRegression {
                    cluster: j,
                    conditions: cells.len(),
                    rank,
                    coefficients: p,
                }
            })?;
            mean_coef.extend_from_slice(bm.as_slice());
            var_coef.extend_from_slice(bv.as_slice());
        }
        Ok(PaperCompensation {
            clusters,
            basis: self.basis,
            center,
            scale,
            mean_coef,
            var_coef,
            pooled_variance: if pooled_den > 0.0 {
                pooled_num / pooled_den
            } else {
                f64::NAN
            },
            selection: Vec::new(),
        })
    }
}

/// The data of one training condition: its features (e.g. vibration amplitude and frequency),
/// the inputs (the clustered channel, e.g. PWM) and the main model's residuals (measured minus
/// predicted output) at the same time steps.
#[derive(Clone, Copy, Debug)]
pub struct ConditionData<'a> {
    /// The condition's features (the same length for every condition, at most
    /// [`MAX_CONDITION_FEATURES`]).
    pub features: &'a [f64],
    /// The input value of each residual.
    pub inputs: &'a [f64],
    /// The residuals, `residuals.len() == inputs.len()`.
    pub residuals: &'a [f64],
}

/// One candidate of [`ClusterCount::SmallestVariance`] and its pooled residual variance.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CandidateScore {
    /// The cluster count `N_e`.
    pub clusters: usize,
    /// The pooled within-cell residual variance.
    pub pooled_variance: f64,
}

/// A cluster's residual distribution at one condition.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ClusterResidual {
    /// Mean residual.
    pub mean: f64,
    /// Standard deviation (the regressed variance clamped at zero, square-rooted).
    pub std_dev: f64,
}

/// The fitted compensation: the input clusters and, per cluster, the regressions of the
/// residual mean and variance on the condition's features.
#[derive(Clone, Debug, PartialEq)]
pub struct PaperCompensation {
    clusters: KMeans1d,
    basis: ConditionBasis,
    center: Vec<f64>,
    scale: Vec<f64>,
    /// `N_e x p`, row-major.
    mean_coef: Vec<f64>,
    /// `N_e x p`, row-major.
    var_coef: Vec<f64>,
    pooled_variance: f64,
    selection: Vec<CandidateScore>,
}

/// The fitted numbers of a [`PaperCompensation`], for storing it (e.g. as JSON beside a model)
/// and rebuilding it with [`PaperCompensation::from_parts`].
#[derive(Clone, Debug, PartialEq)]
pub struct PaperCompensationParts {
    /// The cluster centres, strictly increasing (`N_e` of them).
    pub centers: Vec<f64>,
    /// The regression basis.
    pub basis: ConditionBasis,
    /// Per condition feature, the mean over the training conditions (subtracted first).
    pub feature_center: Vec<f64>,
    /// Per condition feature, the standard deviation over the training conditions (`> 0`).
    pub feature_scale: Vec<f64>,
    /// `N_e x p` coefficients of the residual means, row-major (`p = basis.len(d)`).
    pub mean_coefficients: Vec<f64>,
    /// `N_e x p` coefficients of the residual variances, row-major.
    pub variance_coefficients: Vec<f64>,
}

impl PaperCompensation {
    /// The fitted numbers (see [`PaperCompensation::from_parts`]).
    pub fn to_parts(&self) -> PaperCompensationParts {
        PaperCompensationParts {
            centers: self.clusters.centers().to_vec(),
            basis: self.basis,
            feature_center: self.center.clone(),
            feature_scale: self.scale.clone(),
            mean_coefficients: self.mean_coef.clone(),
            variance_coefficients: self.var_coef.clone(),
        }
    }

    /// Rebuilds a compensation from stored numbers; it evaluates exactly as the one they came
    /// from (training diagnostics, the pooled variance and the selection, are not stored).
    ///
    /// # Errors
    /// Centres that are not finite and strictly increasing; more than
    /// [`MAX_CONDITION_FEATURES`] features; lengths that disagree; a non-finite number or a
    /// scale that is not `> 0`.
    pub fn from_parts(parts: PaperCompensationParts) -> CompensationResult<Self> {
        let clusters = KMeans1d::from_centers(parts.centers)?;
        let d = parts.feature_center.len();
        if d > MAX_CONDITION_FEATURES {
            return Err(CompensationError::DimensionMismatch {
                field: "feature_center (at most MAX_CONDITION_FEATURES)",
                expected: MAX_CONDITION_FEATURES,
                found: d,
            });
        }
        let p = parts.basis.len(d);
        let n = clusters.len() * p;
        for (field, expected, found) in [
            ("feature_scale", d, parts.feature_scale.len()),
            ("mean_coefficients", n, parts.mean_coefficients.len()),
            (
                "variance_coefficients",
                n,
                parts.variance_coefficients.len(),
            ),
        ] {
            if found != expected {
                return Err(CompensationError::DimensionMismatch {
                    field,
                    expected,
                    found,
                });
            }
        }
        check_finite("feature_center", None, &parts.feature_center)?;
        check_finite("mean_coefficients", None, &parts.mean_coefficients)?;
        check_finite("variance_coefficients", None, &parts.variance_coefficients)?;
        for &s in &parts.feature_scale {
            check_positive("feature_scale", s)?;
        }
        Ok(Self {
            clusters,
            basis: parts.basis,
            center: parts.feature_center,
            scale: parts.feature_scale,
            mean_coef: parts.mean_coefficients,
            var_coef: parts.variance_coefficients,
            pooled_variance: f64::NAN,
            selection: Vec::new(),
        })
    }

    /// The input clusters.
    pub fn clusters(&self) -> &KMeans1d {
        &self.clusters
    }

    /// Number of clusters `N_e`.
    pub fn num_clusters(&self) -> usize {
        self.clusters.len()
    }

    /// Number of condition features.
    pub fn num_features(&self) -> usize {
        self.center.len()
    }

    /// The pooled within-cell residual variance of the training data (the score of the
    /// smallest-variance rule).
    pub fn pooled_variance(&self) -> f64 {
        self.pooled_variance
    }

    /// The candidates tried by [`ClusterCount::SmallestVariance`] and their scores (empty for
    /// a fixed count).
    pub fn selection(&self) -> &[CandidateScore] {
        &self.selection
    }

    /// Every cluster's residual distribution at the condition `features`, into `out`
    /// (`out.len() == num_clusters()`). Allocates nothing. A non-finite mean or deviation (a
    /// feature so far out that the polynomial overflows) is written as 0.
    ///
    /// # Errors
    /// [`CompensationError::ConditionDimension`], [`CompensationError::DimensionMismatch`] for
    /// `out`, [`CompensationError::NonFinite`] for a feature.
    pub fn evaluate(
        &self,
        features: &[f64],
        out: &mut [ClusterResidual],
    ) -> CompensationResult<()> {
        let d = self.num_features();
        if features.len() != d {
            return Err(CompensationError::ConditionDimension {
                expected: d,
                found: features.len(),
            });
        }
        if out.len() != self.num_clusters() {
            return Err(CompensationError::DimensionMismatch {
                field: "out",
                expected: self.num_clusters(),
                found: out.len(),
            });
        }
        check_finite("features", None, features)?;
        let p = self.basis.len(d);
        let mut z = [0.0; MAX_CONDITION_FEATURES];
        let mut row = [0.0; MAX_BASIS];
        standardise(features, &self.center, &self.scale, &mut z[..d]);
        self.basis.write(&z[..d], &mut row[..p]);
        let row = &row[..p];
        let dot = |coef: &[f64]| coef.iter().zip(row).map(|(a, b)| a * b).sum::<f64>();
        for (j, o) in out.iter_mut().enumerate() {
            let mean = dot(&self.mean_coef[j * p..(j + 1) * p]);
            let var = dot(&self.var_coef[j * p..(j + 1) * p]).max(0.0);
            *o = ClusterResidual {
                mean: if mean.is_finite() { mean } else { 0.0 },
                std_dev: if var.is_finite() { var.sqrt() } else { 0.0 },
            };
        }
        Ok(())
    }
}

/// Checks the conditions and returns the number of features.
fn check_conditions(conditions: &[ConditionData<'_>]) -> CompensationResult<usize> {
    let first = conditions.first().ok_or(CompensationError::TooFewPoints {
        what: "training conditions",
        needed: 1,
        found: 0,
    })?;
    let d = first.features.len();
    if d > MAX_CONDITION_FEATURES {
        return Err(CompensationError::DimensionMismatch {
            field: "conditions[0].features (at most MAX_CONDITION_FEATURES)",
            expected: MAX_CONDITION_FEATURES,
            found: d,
        });
    }
    for (c, cond) in conditions.iter().enumerate() {
        if cond.features.len() != d {
            return Err(CompensationError::ConditionDimension {
                expected: d,
                found: cond.features.len(),
            });
        }
        if cond.residuals.len() != cond.inputs.len() {
            return Err(CompensationError::DimensionMismatch {
                field: "conditions[..].residuals (one per input)",
                expected: cond.inputs.len(),
                found: cond.residuals.len(),
            });
        }
        check_finite("conditions[..].features", Some(c), cond.features)?;
        check_finite("conditions[..].inputs", Some(c), cond.inputs)?;
        check_finite("conditions[..].residuals", Some(c), cond.residuals)?;
    }
    Ok(d)
}

/// Mean and standard deviation of each feature over the conditions (deviation 1 for a feature
/// that does not vary).
fn standardisation(conditions: &[ConditionData<'_>], d: usize) -> (Vec<f64>, Vec<f64>) {
    let n = conditions.len() as f64;
    let mut center = vec![0.0; d];
    let mut scale = vec![0.0; d];
    for c in conditions {
        for (m, &f) in center.iter_mut().zip(c.features) {
            *m += f / n;
        }
    }
    for c in conditions {
        for ((s, &m), &f) in scale.iter_mut().zip(&center).zip(c.features) {
            *s += (f - m).powi(2) / n;
        }
    }
    for (s, &m) in scale.iter_mut().zip(&center) {
        *s = s.sqrt();
        if s.is_nan() || *s <= 1e-12 * (1.0 + m.abs()) {
            *s = 1.0;
        }
    }
    (center, scale)
}

fn standardise(features: &[f64], center: &[f64], scale: &[f64], z: &mut [f64]) {
    for (((z, &f), &m), &s) in z.iter_mut().zip(features).zip(center).zip(scale) {
        *z = (f - m) / s;
    }
}

/// Least squares (ridge on the non-constant columns) of `y1` and `y2` on `x`; `Err(rank)` when
/// plain least squares is under-determined.
fn regress(
    x: &DMatrix<f64>,
    y1: &DVector<f64>,
    y2: &DVector<f64>,
    ridge: f64,
) -> Result<(DVector<f64>, DVector<f64>), usize> {
    let p = x.ncols();
    if ridge > 0.0 {
        let mut gram = x.transpose() * x;
        for i in 1..p {
            gram[(i, i)] += ridge;
        }
        // The constant column alone can still be missing when there is no row at all; the
        // caller guarantees at least one row, so the Gram matrix is positive definite.
        let chol = gram.cholesky().ok_or(0usize)?;
        return Ok((
            chol.solve(&(x.transpose() * y1)),
            chol.solve(&(x.transpose() * y2)),
        ));
    }
    let svd = x.clone().svd(true, true);
    let max_sv = svd.singular_values.iter().copied().fold(0.0, f64::max);
    let tol = 1e-10 * max_sv * (x.nrows().max(p) as f64);
    let rank = svd.singular_values.iter().filter(|&&s| s > tol).count();
    if rank < p {
        return Err(rank);
    }
    let solve = |y: &DVector<f64>| svd.solve(y, tol).map_err(|_| rank);
    Ok((solve(y1)?, solve(y2)?))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Residuals `r = a + b A + c A^2` (plus a cluster offset) at conditions `A`.
    fn data(amplitudes: &[f64]) -> Vec<(Vec<f64>, Vec<f64>, Vec<f64>)> {
        amplitudes
            .iter()
            .map(|&a| {
                let inputs: Vec<f64> = (0..200).map(|i| f64::from(i % 2) * 10.0).collect();
                let residuals = inputs
                    .iter()
                    .enumerate()
                    .map(|(i, &u)| {
                        let jitter = if i % 4 < 2 { 0.1 } else { -0.1 };
                        0.5 + 0.2 * a - 0.05 * a * a + 0.1 * u + jitter
                    })
                    .collect();
                (vec![a], inputs, residuals)
            })
            .collect()
    }

    fn conditions(data: &[(Vec<f64>, Vec<f64>, Vec<f64>)]) -> Vec<ConditionData<'_>> {
        data.iter()
            .map(|(f, u, r)| ConditionData {
                features: f,
                inputs: u,
                residuals: r,
            })
            .collect()
    }

    #[test]
    fn recovers_a_quadratic_dependence_on_the_condition() {
        let d = data(&[1.0, 2.0, 4.0, 6.0]);
        let settings = PaperSettings {
            clusters: ClusterCount::Fixed(2),
            ..PaperSettings::default()
        };
        let fit = settings.fit(&conditions(&d)).unwrap();
        let mut out = [ClusterResidual::default(); 2];
        for a in [3.0, 5.0, 8.0] {
            fit.evaluate(&[a], &mut out).unwrap();
            let base = 0.5 + 0.2 * a - 0.05 * a * a;
            assert!((out[0].mean - base).abs() < 1e-9, "a {a}: {out:?}");
            assert!((out[1].mean - (base + 1.0)).abs() < 1e-9);
            // Jitter +-0.1 in equal halves: variance 0.01 * n / (n - 1).
            assert!((out[0].std_dev - 0.1).abs() < 1e-3);
        }
    }

    #[test]
    fn parts_round_trip_and_are_checked() {
        let d = data(&[1.0, 2.0, 4.0, 6.0]);
        let settings = PaperSettings {
            clusters: ClusterCount::Fixed(2),
            ..PaperSettings::default()
        };
        let fit = settings.fit(&conditions(&d)).unwrap();
        let back = PaperCompensation::from_parts(fit.to_parts()).unwrap();
        let (mut a, mut b) = (
            [ClusterResidual::default(); 2],
            [ClusterResidual::default(); 2],
        );
        fit.evaluate(&[3.3], &mut a).unwrap();
        back.evaluate(&[3.3], &mut b).unwrap();
        assert_eq!(a, b);
        let mut bad = fit.to_parts();
        bad.mean_coefficients.pop();
        assert!(matches!(
            PaperCompensation::from_parts(bad),
            Err(CompensationError::DimensionMismatch {
                field: "mean_coefficients",
                ..
            })
        ));
        let mut bad = fit.to_parts();
        bad.feature_scale[0] = 0.0;
        assert!(PaperCompensation::from_parts(bad).is_err());
        let mut bad = fit.to_parts();
        bad.variance_coefficients[1] = f64::NAN;
        assert!(PaperCompensation::from_parts(bad).is_err());
        let mut bad = fit.to_parts();
        bad.centers.reverse();
        assert!(PaperCompensation::from_parts(bad).is_err());
    }

    #[test]
    fn too_few_conditions_is_degenerate_unless_ridged() {
        let d = data(&[1.0, 2.0]);
        let settings = PaperSettings {
            clusters: ClusterCount::Fixed(2),
            ..PaperSettings::default()
        };
        assert!(matches!(
            settings.fit(&conditions(&d)),
            Err(CompensationError::DegenerateRegression {
                conditions: 2,
                coefficients: 3,
                ..
            })
        ));
        let ridged = PaperSettings {
            ridge: 1e-3,
            ..settings
        };
        let fit = ridged.fit(&conditions(&d)).unwrap();
        let mut out = [ClusterResidual::default(); 2];
        fit.evaluate(&[1.5], &mut out).unwrap();
        assert!(
            out.iter()
                .all(|o| o.mean.is_finite() && o.std_dev.is_finite())
        );
    }

    #[test]
    fn smallest_variance_prefers_the_count_that_separates_the_inputs() {
        let d = data(&[1.0, 2.0, 4.0, 6.0]);
        let settings = PaperSettings {
            clusters: ClusterCount::SmallestVariance(vec![1, 2]),
            ..PaperSettings::default()
        };
        let fit = settings.fit(&conditions(&d)).unwrap();
        assert_eq!(fit.num_clusters(), 2);
        assert_eq!(fit.selection().len(), 2);
        assert!(fit.selection()[1].pooled_variance < fit.selection()[0].pooled_variance);
        // Three clusters need three distinct inputs: that candidate is skipped.
        let settings = PaperSettings {
            clusters: ClusterCount::SmallestVariance(vec![3, 2]),
            ..PaperSettings::default()
        };
        assert_eq!(settings.fit(&conditions(&d)).unwrap().num_clusters(), 2);
    }

    #[test]
    fn bad_data_and_settings_are_typed_errors() {
        let mut d = data(&[1.0, 2.0, 4.0]);
        let ok = PaperSettings {
            clusters: ClusterCount::Fixed(2),
            ..PaperSettings::default()
        };
        d[1].2[7] = f64::NAN;
        assert!(matches!(
            ok.fit(&conditions(&d)),
            Err(CompensationError::NonFinite {
                condition: Some(1),
                index: 7,
                ..
            })
        ));
        d[1].2.pop();
        assert!(matches!(
            ok.fit(&conditions(&d)),
            Err(CompensationError::DimensionMismatch { .. })
        ));
        assert!(ok.fit(&[]).is_err());
        for bad in [
            PaperSettings {
                min_points: 1,
                ..ok.clone()
            },
            PaperSettings {
                ridge: -1.0,
                ..ok.clone()
            },
            PaperSettings {
                clusters: ClusterCount::SmallestVariance(vec![]),
                ..ok.clone()
            },
            PaperSettings {
                clusters: ClusterCount::Fixed(0),
                ..ok.clone()
            },
        ] {
            assert!(matches!(
                bad.validate(),
                Err(CompensationError::InvalidSetting(_))
            ));
        }
        let d = data(&[1.0, 2.0, 4.0]);
        let fit = ok.fit(&conditions(&d)).unwrap();
        let mut out = [ClusterResidual::default(); 2];
        assert!(fit.evaluate(&[1.0, 2.0], &mut out).is_err());
        assert!(fit.evaluate(&[f64::INFINITY], &mut out).is_err());
        assert!(fit.evaluate(&[1.0], &mut out[..1]).is_err());
        // Far out, the polynomial overflows: the result stays finite.
        fit.evaluate(&[1e300], &mut out).unwrap();
        assert!(
            out.iter()
                .all(|o| o.mean.is_finite() && o.std_dev.is_finite())
        );
    }
}
