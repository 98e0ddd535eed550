//! The sampling distribution over input sequences: the [`Policy`] trait and the Gaussian
//! policies [`FullGaussian`] (full covariance, the paper) and [`DiagonalGaussian`].
//!
//! A policy is a distribution over the whole input sequence, a vector of `dim = horizon * n_u`
//! elements, row-major (`u_0` first). Both Gaussians are kept positive definite: variances are
//! floored at `min_variance`, and a failed Cholesky factorisation is retried with growing jitter
//! and, as a last resort, replaced by the diagonal; failures are counted, never a panic.
//!
//! A fit whose variance of an element is not finite (the weighted spread overflowed `f64`, e.g.
//! samples `1e200` apart) knows nothing about that element's spread: both Gaussians replace
//! that variance by the element's initial variance (floored), and [`FullGaussian`] sets its
//! covariances with the other elements to 0, so the two agree and keep exploring as configured
//! (the floor instead would freeze the element).

use crate::error::{Error, Result};
use crate::rng::SampleRng;
use crate::setting::check;

/// How the tail of a shifted mean is filled (warm start for the next control step).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum TailFill<'a> {
    /// Repeat the last element of the old mean.
    RepeatLast,
    /// Use the given input (`n_u` values), e.g. the neutral input or a reference.
    Value(&'a [f64]),
}

/// What one fit reports.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FitReport {
    /// Effective sample size `(sum w)^2 / sum w^2` of the weights used.
    pub effective_samples: f64,
    /// The correction factor `H = sum w / ((sum w)^2 - sum w^2)` (paper eq. 9); `NaN` when the
    /// covariance was not updated.
    pub h_factor: f64,
    /// Failed Cholesky attempts during this fit.
    pub cholesky_failures: u32,
    /// The weights did not allow a covariance update (fewer than two positive weights); the
    /// covariance was kept (only the mean was updated if any weight was positive).
    pub degenerate: bool,
}

/// A sampling distribution over input sequences (`dim = horizon * n_u`).
///
/// Five methods are required: [`control_dim`](Policy::control_dim), [`mean`](Policy::mean),
/// [`mean_mut`](Policy::mean_mut), [`sample`](Policy::sample) and [`fit`](Policy::fit), plus
/// [`reset`](Policy::reset) to restore the initial distribution. The horizon follows from the
/// mean's length, and the warm start ([`shift_mean`](Policy::shift_mean), [`shift`](Policy::shift))
/// and [`reset_covariance`](Policy::reset_covariance) have provided versions for a policy whose
/// spread does not change along the horizon; a policy that adapts its spread overrides them.
///
/// Implemented for `&mut P` and `Box<P>` (also `Box<dyn Policy>`), forwarding every method.
///
/// # Example
/// AR(1) noise along the horizon (`e_k = rho e_{k-1} + sqrt(1 - rho^2) sigma z_k`) around a mean
/// refitted from the weights; the spread is fixed, so nothing else needs code.
/// ```
/// use sampo_core::{FitReport, Policy, SampleRng};
///
/// struct Ar1 {
///     mean: Vec<f64>,
///     initial: f64,
///     rho: f64,
///     sigma: f64,
/// }
///
/// impl Policy for Ar1 {
///     fn control_dim(&self) -> usize {
///         1
///     }
///     fn mean(&self) -> &[f64] {
///         &self.mean
///     }
///     fn mean_mut(&mut self) -> &mut [f64] {
///         &mut self.mean
///     }
///     fn sample(&self, rng: &mut SampleRng, out: &mut [f64]) {
///         let mut e = 0.0;
///         for (o, m) in out.iter_mut().zip(&self.mean) {
///             e = self.rho * e + (1.0 - self.rho * self.rho).sqrt() * self.sigma * rng.standard_normal();
///             *o = m + e;
///         }
///     }
///     fn fit(&mut self, samples: &[f64], weights: &[f64]) -> FitReport {
///         let total: f64 = weights.iter().sum();
///         if total > 0.0 {
///             self.mean.fill(0.0);
///             for (row, w) in samples.chunks_exact(self.mean.len()).zip(weights) {
///                 for (m, u) in self.mean.iter_mut().zip(row) {
///                     *m += w / total * u;
///                 }
///             }
///         }
///         FitReport { effective_samples: sampo_core::policy::effective_samples(weights), ..FitReport::default() }
///     }
///     fn reset(&mut self) {
///         self.mean.fill(self.initial);
///     }
/// }
///
/// let mut policy = Ar1 { mean: vec![0.0; 6], initial: 0.0, rho: 0.8, sigma: 0.5 };
/// assert_eq!((policy.horizon(), policy.dim()), (6, 6));
/// let mut out = [0.0; 6];
/// policy.sample(&mut SampleRng::from_seed_u64(7), &mut out);
/// policy.fit(&out, &[1.0]);
/// assert_eq!(policy.mean(), &out);
/// ```
pub trait Policy: Send + Sync {
    /// Inputs per step `n_u`.
    fn control_dim(&self) -> usize;

    /// Horizon `N`. The provided version is the mean's length over `n_u` (0 when `n_u == 0`).
    fn horizon(&self) -> usize {
        self.mean()
            .len()
            .checked_div(self.control_dim())
            .unwrap_or(0)
    }

    /// Length of one input sequence, `horizon * n_u`.
    fn dim(&self) -> usize {
        self.horizon() * self.control_dim()
    }

    /// The mean input sequence (`dim()` values, row-major, `u_0` first).
    fn mean(&self) -> &[f64];

    /// The mean input sequence, mutable (the provided warm start shifts it in place).
    fn mean_mut(&mut self) -> &mut [f64];

    /// Replaces the mean. The provided version copies `mean` into [`Policy::mean_mut`].
    ///
    /// # Panics
    /// If `mean.len() != dim()` (a programming error).
    fn set_mean(&mut self, mean: &[f64]) {
        self.mean_mut().copy_from_slice(mean);
    }

    /// Draws one input sequence into `out` (`out.len() == dim()`) from `rng`, the sample's own
    /// stream (keyed by seed, control step, iteration and sample index). Called from several
    /// threads at once (`&self`); a draw must depend on `rng` and `&self` alone, for results
    /// that do not depend on the thread count. A draw with a non-finite value is invalid (no
    /// weight, never the best), whatever the projection makes of it, in every
    /// [`SampleHandling`](crate::SampleHandling).
    fn sample(&self, rng: &mut SampleRng, out: &mut [f64]);

    /// Refits the distribution from weighted samples: `samples` is row-major
    /// `weights.len() x dim()` (`M_s` rows: the samples as drawn, or as projected with
    /// [`SampleHandling::ProjectAndFitProjected`](crate::SampleHandling)), weights are finite
    /// and `>= 0` (0 = ignore the sample; an invalid sample, e.g. one with a non-finite value,
    /// always has 0, so skip the rows of weight 0 rather than multiply them by 0:
    /// `0 * inf` is `NaN`), possibly all 0 (keep the distribution then).
    fn fit(&mut self, samples: &[f64], weights: &[f64]) -> FitReport;

    /// Shifts the mean one step forward (`u_1..u_{N-1}` become `u_0..u_{N-2}`) and fills the
    /// last step; the caller resets the spread right after (the controller's default warm
    /// start). The provided version shifts [`Policy::mean_mut`] in place.
    fn shift_mean(&mut self, tail: TailFill<'_>) {
        let n_u = self.control_dim();
        let mean = self.mean_mut();
        if n_u == 0 || mean.len() < n_u {
            return;
        }
        let last = mean.len() - n_u;
        mean.copy_within(n_u.., 0);
        match tail {
            // `copy_within` left the old last step in place.
            TailFill::RepeatLast => {}
            TailFill::Value(v) => {
                for (m, &v) in mean[last..].iter_mut().zip(v) {
                    *m = v;
                }
            }
        }
    }

    /// Shifts the mean as [`Policy::shift_mean`] does and the spread with it (the new last step
    /// gets its initial spread). The provided version only shifts the mean: right for a policy
    /// whose spread is the same at every step.
    fn shift(&mut self, tail: TailFill<'_>) {
        self.shift_mean(tail);
    }

    /// Restores the initial spread, keeping the mean. The provided version does nothing: right
    /// for a policy whose [`fit`](Policy::fit) leaves its spread as it is.
    fn reset_covariance(&mut self) {}

    /// Restores the initial mean and spread.
    fn reset(&mut self);
}

/// Forwards every method, so a policy can be lent to a controller (`&mut P`) or boxed.
macro_rules! forward_policy {
    ($($target:ty),*) => {$(
        impl<P: Policy + ?Sized> Policy for $target {
            fn control_dim(&self) -> usize {
                (**self).control_dim()
            }
            fn horizon(&self) -> usize {
                (**self).horizon()
            }
            fn dim(&self) -> usize {
                (**self).dim()
            }
            fn mean(&self) -> &[f64] {
                (**self).mean()
            }
            fn mean_mut(&mut self) -> &mut [f64] {
                (**self).mean_mut()
            }
            fn set_mean(&mut self, mean: &[f64]) {
                (**self).set_mean(mean);
            }
            #[inline]
            fn sample(&self, rng: &mut SampleRng, out: &mut [f64]) {
                (**self).sample(rng, out);
            }
            fn fit(&mut self, samples: &[f64], weights: &[f64]) -> FitReport {
                (**self).fit(samples, weights)
            }
            fn shift_mean(&mut self, tail: TailFill<'_>) {
                (**self).shift_mean(tail);
            }
            fn shift(&mut self, tail: TailFill<'_>) {
                (**self).shift(tail);
            }
            fn reset_covariance(&mut self) {
                (**self).reset_covariance();
            }
            fn reset(&mut self) {
                (**self).reset();
            }
        }
    )*};
}

forward_policy!(&mut P, Box<P>);

/// The effective sample size `(sum w)^2 / sum w^2` of `weights` (0 when no weight is
/// positive), as [`FitReport::effective_samples`] reports it.
pub fn effective_samples(weights: &[f64]) -> f64 {
    let (sum, sum_sq) = weights
        .iter()
        .filter(|w| **w > 0.0)
        .fold((0.0, 0.0), |(s, q), w| (s + w, q + w * w));
    effective_from_sums(sum, sum_sq)
}

/// `(sum w)^2 / sum w^2`, 0 without a positive weight.
fn effective_from_sums(sum: f64, sum_sq: f64) -> f64 {
    if sum_sq > 0.0 {
        sum * sum / sum_sq
    } else {
        0.0
    }
}

/// Settings of the Gaussian policies.
#[derive(Clone, Debug, PartialEq)]
pub struct GaussianSettings {
    /// Prediction horizon `N >= 1`; default 6 (paper).
    pub horizon: usize,
    /// Initial mean of each step's input (`n_u` values, repeated over the horizon); default
    /// `[0.0]`.
    pub initial_mean: Vec<f64>,
    /// Initial variance of each input (`n_u` positive values, in the input's units squared);
    /// default `[1.0]`. A value below `min_variance` is raised to it.
    pub initial_variance: Vec<f64>,
    /// Variance floor keeping the covariance positive definite (`> 0`, in the inputs' units
    /// squared); default `1e-9`. It is absolute: for inputs on a small scale (e.g. `1e-6`
    /// units, variances near `1e-12`) set it below the smallest variance you want explored,
    /// or it raises every variance, the initial ones included, to `1e-9`.
    pub min_variance: f64,
}

impl Default for GaussianSettings {
    /// `horizon = 6`, `initial_mean = [0.0]`, `initial_variance = [1.0]`, `min_variance = 1e-9`.
    fn default() -> Self {
        Self {
            horizon: 6,
            initial_mean: vec![0.0],
            initial_variance: vec![1.0],
            min_variance: 1e-9,
        }
    }
}

impl GaussianSettings {
    /// Checks every field; one error per violated field.
    pub fn validate(&self) -> Result<()> {
        if self.horizon == 0 {
            return Err(Error::ZeroHorizon);
        }
        if self.initial_mean.is_empty() {
            return Err(Error::ZeroControlDim);
        }
        if self.initial_variance.len() != self.initial_mean.len() {
            return Err(Error::DimensionMismatch {
                field: "initial_variance",
                expected: self.initial_mean.len(),
                found: self.initial_variance.len(),
            });
        }
        if let Some(index) = self.initial_mean.iter().position(|v| !v.is_finite()) {
            return Err(Error::NonFinite {
                field: "initial_mean",
                index,
            });
        }
        check::each_positive("initial_variance", &self.initial_variance)?;
        check::positive("min_variance", self.min_variance)?;
        self.dim()?;
        Ok(())
    }

    /// The policy's dimension `horizon * n_u`, or the error when that many values cannot exist.
    fn dim(&self) -> Result<usize> {
        Ok(check::value_count(
            "horizon",
            self.horizon,
            "initial_mean",
            self.initial_mean.len(),
            "horizon * n_u values exceed the address space",
        )?)
    }

    fn initial_mean_sequence(&self) -> Vec<f64> {
        self.initial_mean.repeat(self.horizon)
    }

    fn initial_variance_sequence(&self) -> Vec<f64> {
        self.initial_variance.repeat(self.horizon)
    }
}

/// Weighted sums shared by both fits.
struct WeightSums {
    sum: f64,
    sum_sq: f64,
    positive: usize,
}

/// Collects the indices of the positive weights into `active` (branch-free: whether a weight
/// is positive is unpredictable) and sums them.
fn weight_sums(weights: &[f64], active: &mut Vec<usize>) -> WeightSums {
    if active.len() < weights.len() {
        active.resize(weights.len(), 0);
    }
    let mut s = WeightSums {
        sum: 0.0,
        sum_sq: 0.0,
        positive: 0,
    };
    for (m, &w) in weights.iter().enumerate() {
        active[s.positive] = m;
        let keep = w > 0.0;
        s.positive += usize::from(keep);
        let w = if keep { w } else { 0.0 };
        s.sum += w;
        s.sum_sq += w * w;
    }
    s
}

/// Calls `f::<D>(args)` for `D = d` when `d <= 12` (the sizes that get fully unrolled code);
/// otherwise evaluates to `false`.
macro_rules! by_size {
    ($d:expr, $f:ident, ($($arg:expr),*)) => {
        match $d {
            1 => $f::<1>($($arg),*),
            2 => $f::<2>($($arg),*),
            3 => $f::<3>($($arg),*),
            4 => $f::<4>($($arg),*),
            5 => $f::<5>($($arg),*),
            6 => $f::<6>($($arg),*),
            7 => $f::<7>($($arg),*),
            8 => $f::<8>($($arg),*),
            9 => $f::<9>($($arg),*),
            10 => $f::<10>($($arg),*),
            11 => $f::<11>($($arg),*),
            12 => $f::<12>($($arg),*),
            _ => false,
        }
    };
}

/// Weighted mean of the active rows of `samples` into `mean`.
fn weighted_mean(samples: &[f64], weights: &[f64], active: &[usize], sum: f64, mean: &mut [f64]) {
    let d = mean.len();
    if by_size!(
        d,
        weighted_mean_fixed,
        (samples, weights, active, sum, &mut *mean)
    ) {
        return;
    }
    mean.fill(0.0);
    for &m in active {
        let (row, w) = (&samples[m * d..(m + 1) * d], weights[m]);
        for (mu, &u) in mean.iter_mut().zip(row) {
            *mu += w * u;
        }
    }
    for mu in mean.iter_mut() {
        *mu /= sum;
    }
}

/// [`weighted_mean`] for a fixed size `D` (the same sums in the same order, in registers).
/// Returns `false` (and writes nothing) if a slice is too short.
#[inline(always)]
fn weighted_mean_fixed<const D: usize>(
    samples: &[f64],
    weights: &[f64],
    active: &[usize],
    sum: f64,
    mean: &mut [f64],
) -> bool {
    let Some(mean) = mean.get_mut(..D) else {
        return false;
    };
    let mut acc = [0.0; D];
    for &m in active {
        let (Some(row), Some(&w)) = (samples.get(m * D..(m + 1) * D), weights.get(m)) else {
            return false;
        };
        for (a, &u) in acc.iter_mut().zip(row) {
            *a += w * u;
        }
    }
    for (mu, a) in mean.iter_mut().zip(acc) {
        *mu = a / sum;
    }
    true
}

/// The paper's `H = sum w / ((sum w)^2 - sum w^2)`, or `None` when it is undefined (fewer than
/// two effective samples).
pub fn h_factor(sum: f64, sum_sq: f64) -> Option<f64> {
    let denom = sum * sum - sum_sq;
    (denom > 1e-12 * sum * sum && denom.is_finite()).then(|| sum / denom)
}

/// The start of both Gaussians' fit (eq. 9): weight sums, effective sample size, the weighted
/// mean (written into `mean`) and the H factor. `Ok((report, h, positive))` carries on with the
/// covariance over the `positive` indices now at the front of `active`; `Err(report)` is a
/// degenerate fit (no usable weight, or fewer than two), whose mean is left as it was or as
/// far as it could be updated.
fn fit_mean(
    samples: &[f64],
    weights: &[f64],
    active: &mut Vec<usize>,
    mean: &mut [f64],
) -> std::result::Result<(FitReport, f64, usize), FitReport> {
    let sums = weight_sums(weights, active);
    let mut report = FitReport {
        effective_samples: effective_from_sums(sums.sum, sums.sum_sq),
        h_factor: f64::NAN,
        ..FitReport::default()
    };
    if sums.positive == 0 || !sums.sum.is_finite() {
        report.degenerate = true;
        return Err(report);
    }
    weighted_mean(samples, weights, &active[..sums.positive], sums.sum, mean);
    let Some(h) = h_factor(sums.sum, sums.sum_sq).filter(|_| sums.positive >= 2) else {
        report.degenerate = true;
        return Err(report);
    };
    report.h_factor = h;
    Ok((report, h, sums.positive))
}

/// The weighted scatter `H sum_m w_m (u_m - mean)(u_m - mean)^T` of the active rows into the
/// row-major `D x D` matrix `out` (both triangles), for a fixed `D`. Returns `false` (and writes
/// nothing) if a slice is too short.
#[inline(always)]
fn weighted_scatter<const D: usize>(
    samples: &[f64],
    weights: &[f64],
    active: &[usize],
    mean: &[f64],
    h: f64,
    out: &mut [f64],
) -> bool {
    let (Some(mean), Some(out)) = (mean.get(..D), out.get_mut(..D * D)) else {
        return false;
    };
    let mut acc = [[0.0; D]; D];
    for &m in active {
        let (Some(row), Some(&w)) = (samples.get(m * D..(m + 1) * D), weights.get(m)) else {
            return false;
        };
        let mut dev = [0.0; D];
        for i in 0..D {
            dev[i] = row[i] - mean[i];
        }
        // Whole rows (vectorisable); only the lower triangle is read below, each entry summed
        // over the samples in the same order.
        for i in 0..D {
            let wi = w * dev[i];
            for j in 0..D {
                acc[i][j] += wi * dev[j];
            }
        }
    }
    for i in 0..D {
        for j in 0..=i {
            let v = h * acc[i][j];
            out[i * D + j] = v;
            out[j * D + i] = v;
        }
    }
    true
}

/// [`weighted_scatter`] for any size (the same sums in the same order).
fn weighted_scatter_any(
    samples: &[f64],
    weights: &[f64],
    active: &[usize],
    mean: &[f64],
    h: f64,
    out: &mut [f64],
) {
    let d = mean.len();
    out.fill(0.0);
    for &m in active {
        let (row, w) = (&samples[m * d..(m + 1) * d], weights[m]);
        for i in 0..d {
            let wi = w * (row[i] - mean[i]);
            for j in 0..=i {
                out[i * d + j] += wi * (row[j] - mean[j]);
            }
        }
    }
    for i in 0..d {
        for j in 0..=i {
            let v = h * out[i * d + j];
            out[i * d + j] = v;
            out[j * d + i] = v;
        }
    }
}

/// Gaussian over the input sequence with a full `dim x dim` covariance (the paper).
#[derive(Clone, Debug)]
pub struct FullGaussian {
    settings: GaussianSettings,
    mean: Vec<f64>,
    covariance: Vec<f64>,
    cholesky: Vec<f64>,
    /// The rows of the lower Cholesky factor back to back (`dim (dim + 1) / 2` values): the
    /// sampler reads them without skipping the zeros above the diagonal.
    packed_cholesky: Vec<f64>,
    scratch: Vec<f64>,
    active: Vec<usize>,
    cholesky_failures: u64,
}

impl FullGaussian {
    /// A policy with mean `initial_mean` and covariance `diag(initial_variance)` (floored at
    /// `min_variance`) on every step.
    pub fn new(settings: GaussianSettings) -> Result<Self> {
        settings.validate()?;
        // The covariance and its factors hold `dim^2` values each.
        let d = settings.dim()?;
        let fits = d
            .checked_mul(d)
            .is_some_and(|n| n <= isize::MAX as usize / std::mem::size_of::<f64>());
        check::rule(
            "horizon",
            settings.horizon,
            fits,
            "the covariance's (horizon * n_u)^2 values exceed the address space",
        )
        .map_err(|e| e.involving("initial_mean"))?;
        let mean = settings.initial_mean_sequence();
        let mut policy = Self {
            mean,
            covariance: vec![0.0; d * d],
            cholesky: vec![0.0; d * d],
            packed_cholesky: vec![0.0; d * (d + 1) / 2],
            scratch: vec![0.0; d * d],
            active: Vec::new(),
            cholesky_failures: 0,
            settings,
        };
        policy.reset_covariance();
        Ok(policy)
    }

    /// The settings this policy was built from.
    pub fn settings(&self) -> &GaussianSettings {
        &self.settings
    }

    /// The covariance, `dim x dim` row-major.
    pub fn covariance(&self) -> &[f64] {
        &self.covariance
    }

    /// Replaces the covariance (`dim x dim`, row-major, symmetrised and floored here).
    pub fn set_covariance(&mut self, covariance: &[f64]) -> Result<()> {
        let d = self.mean.len();
        if covariance.len() != d * d {
            return Err(Error::DimensionMismatch {
                field: "covariance",
                expected: d * d,
                found: covariance.len(),
            });
        }
        if let Some(index) = covariance.iter().position(|v| !v.is_finite()) {
            return Err(Error::NonFinite {
                field: "covariance",
                index,
            });
        }
        self.scratch.copy_from_slice(covariance);
        self.install_scratch();
        Ok(())
    }

    /// The lower Cholesky factor of the covariance, `dim x dim` row-major.
    pub fn cholesky(&self) -> &[f64] {
        &self.cholesky
    }

    /// Failed Cholesky attempts since construction.
    pub fn cholesky_failures(&self) -> u64 {
        self.cholesky_failures
    }

    /// Symmetrises and floors `scratch`, factorises it (with jitter on failure) and installs it
    /// as the covariance. Returns the number of failed attempts.
    ///
    /// A non-finite variance (an overflowed fit) is replaced by the element's initial variance
    /// (floored) and its covariances by 0, as [`DiagonalGaussian`] replaces it; a non-finite
    /// covariance between finite variances becomes 0. Finite entries are untouched by this.
    fn install_scratch(&mut self) -> u32 {
        let d = self.mean.len();
        let floor = self.settings.min_variance;
        let initial = &self.settings.initial_variance;
        for i in 0..d {
            let v = self.scratch[i * d + i];
            if v.is_finite() {
                self.scratch[i * d + i] = v.max(floor);
            } else {
                for j in 0..d {
                    self.scratch[i * d + j] = 0.0;
                    self.scratch[j * d + i] = 0.0;
                }
                self.scratch[i * d + i] = initial[i % initial.len()].max(floor);
            }
        }
        for i in 0..d {
            for j in 0..i {
                let s = 0.5 * (self.scratch[i * d + j] + self.scratch[j * d + i]);
                let s = if s.is_finite() { s } else { 0.0 };
                self.scratch[i * d + j] = s;
                self.scratch[j * d + i] = s;
            }
        }
        let mut failures = 0;
        let mut jitter = 0.0;
        loop {
            if cholesky_lower(&self.scratch, jitter, &mut self.cholesky, d) {
                break;
            }
            failures += 1;
            if failures > 12 {
                // Last resort: keep only the (floored) diagonal, which always factorises.
                for i in 0..d {
                    for j in 0..d {
                        if i != j {
                            self.scratch[i * d + j] = 0.0;
                        }
                    }
                }
                jitter = 0.0;
                let ok = cholesky_lower(&self.scratch, 0.0, &mut self.cholesky, d);
                debug_assert!(ok, "a positive diagonal always factorises");
                break;
            }
            jitter = floor * 10f64.powi(failures as i32);
        }
        for i in 0..d {
            self.scratch[i * d + i] += jitter;
        }
        self.covariance.copy_from_slice(&self.scratch);
        let mut start = 0;
        for (i, row) in self.cholesky.chunks_exact(d).enumerate() {
            self.packed_cholesky[start..=start + i].copy_from_slice(&row[..=i]);
            start += i + 1;
        }
        self.cholesky_failures += u64::from(failures);
        failures
    }
}

/// Cholesky `A + jitter I = L L^T` of a row-major `d x d` matrix into `l` (lower, row-major).
/// Returns `false` when the matrix is not (numerically) positive definite.
fn cholesky_lower(a: &[f64], jitter: f64, l: &mut [f64], d: usize) -> bool {
    let mut ok = false;
    if by_size!(d, cholesky_fixed, (a, jitter, l, &mut ok)) {
        return ok;
    }
    l.fill(0.0);
    for i in 0..d {
        for j in 0..=i {
            let mut s = a[i * d + j];
            if i == j {
                s += jitter;
            }
            for k in 0..j {
                s -= l[i * d + k] * l[j * d + k];
            }
            if i == j {
                if !(s > 0.0 && s.is_finite()) {
                    return false;
                }
                l[i * d + i] = s.sqrt();
            } else {
                l[i * d + j] = s / l[j * d + j];
            }
        }
    }
    true
}

/// `out = mean + L z` for `z = out` (length `D`), `L` lower triangular with its rows packed
/// back to back. Each row sums `l_i0 z_0 + l_i1 z_1 + ...` from the left, in that order.
#[inline(always)]
fn add_lower_times<const D: usize>(packed: &[f64], mean: &[f64], out: &mut [f64]) -> bool {
    let (Some(packed), Some(mean), Some(out)) = (
        packed.get(..D * (D + 1) / 2),
        mean.get(..D),
        out.get_mut(..D),
    ) else {
        return false;
    };
    let mut z = [0.0; D];
    z.copy_from_slice(out);
    let mut start = 0;
    for i in 0..D {
        // Starting from the first product saves an add per row. The loop for larger sizes
        // starts from 0.0: the same bits, since `0.0 + x == x` for every `x` but `-0.0`, and
        // the diagonal term `l_ii z_i` is nonzero unless the draw `z_i` is exactly zero.
        let mut acc = packed[start] * z[0];
        for j in 1..=i {
            acc += packed[start + j] * z[j];
        }
        out[i] = mean[i] + acc;
        start += i + 1;
    }
    true
}

/// [`cholesky_lower`] for a fixed size `D` (the same operations in the same order), the result
/// in `ok`. Returns `false` (and does nothing) if a slice is too short.
#[inline(always)]
fn cholesky_fixed<const D: usize>(a: &[f64], jitter: f64, l: &mut [f64], ok: &mut bool) -> bool {
    let (Some(a), Some(out)) = (a.get(..D * D), l.get_mut(..D * D)) else {
        return false;
    };
    let mut f = [[0.0; D]; D];
    *ok = true;
    'rows: for i in 0..D {
        for j in 0..=i {
            let mut s = a[i * D + j];
            if i == j {
                s += jitter;
            }
            for k in 0..j {
                s -= f[i][k] * f[j][k];
            }
            if i == j {
                if !(s > 0.0 && s.is_finite()) {
                    *ok = false;
                    break 'rows;
                }
                f[i][i] = s.sqrt();
            } else {
                f[i][j] = s / f[j][j];
            }
        }
    }
    for (row, f) in out.chunks_exact_mut(D).zip(&f) {
        row.copy_from_slice(f);
    }
    true
}

impl Policy for FullGaussian {
    fn control_dim(&self) -> usize {
        self.settings.initial_mean.len()
    }

    fn horizon(&self) -> usize {
        self.settings.horizon
    }

    fn mean(&self) -> &[f64] {
        &self.mean
    }

    fn mean_mut(&mut self) -> &mut [f64] {
        &mut self.mean
    }

    #[inline]
    fn sample(&self, rng: &mut SampleRng, out: &mut [f64]) {
        let d = self.mean.len();
        for z in out.iter_mut() {
            *z = rng.standard_normal();
        }
        // out = mean + L z. Fixed sizes unroll completely (no loop or bounds-check overhead in
        // the optimizer's hottest loop); every size sums each row in the same order.
        let (packed, mean) = (&self.packed_cholesky[..], &self.mean[..]);
        if !by_size!(d, add_lower_times, (packed, mean, out)) {
            // In place: row i of L only reads z_0..z_i, so go from the last row up.
            let mut end = packed.len();
            for i in (0..d).rev() {
                let start = end - (i + 1);
                let mut acc = 0.0;
                for (l, z) in packed[start..end].iter().zip(&out[..=i]) {
                    acc += l * z;
                }
                out[i] = mean[i] + acc;
                end = start;
            }
        }
    }

    fn fit(&mut self, samples: &[f64], weights: &[f64]) -> FitReport {
        let d = self.mean.len();
        let (mut report, h, positive) =
            match fit_mean(samples, weights, &mut self.active, &mut self.mean) {
                Ok(fitted) => fitted,
                Err(degenerate) => return degenerate,
            };
        let active = &self.active[..positive];
        let (mean, scratch) = (&self.mean[..], &mut self.scratch[..]);
        let scattered = by_size!(
            d,
            weighted_scatter,
            (samples, weights, active, mean, h, scratch)
        );
        if !scattered {
            weighted_scatter_any(samples, weights, active, mean, h, scratch);
        }
        report.cholesky_failures = self.install_scratch();
        report
    }

    fn shift(&mut self, tail: TailFill<'_>) {
        self.shift_mean(tail);
        let n_u = self.control_dim();
        let d = self.mean.len();
        let last = d - n_u;
        // Shift the covariance blocks up-left; the new last step gets its initial variance.
        self.scratch.fill(0.0);
        for i in 0..last {
            for j in 0..last {
                self.scratch[i * d + j] = self.covariance[(i + n_u) * d + j + n_u];
            }
        }
        for i in 0..n_u {
            self.scratch[(last + i) * d + last + i] = self.settings.initial_variance[i];
        }
        self.install_scratch();
    }

    fn reset_covariance(&mut self) {
        // Diagonal: written directly, with the values `install_scratch` would compute (floored
        // variances, their square roots as the factor), without a factorisation.
        let d = self.mean.len();
        let n_u = self.control_dim();
        let floor = self.settings.min_variance;
        self.covariance.fill(0.0);
        self.cholesky.fill(0.0);
        let mut diagonal = 0;
        for i in 0..d {
            let v = self.settings.initial_variance[i % n_u].max(floor);
            self.covariance[i * d + i] = v;
            self.cholesky[i * d + i] = v.sqrt();
            self.packed_cholesky[diagonal..=diagonal + i].fill(0.0);
            self.packed_cholesky[diagonal + i] = v.sqrt();
            diagonal += i + 1;
        }
    }

    fn reset(&mut self) {
        for step in self.mean.chunks_exact_mut(self.settings.initial_mean.len()) {
            step.copy_from_slice(&self.settings.initial_mean);
        }
        self.reset_covariance();
    }
}

/// Gaussian over the input sequence with a diagonal covariance (independent inputs).
#[derive(Clone, Debug)]
pub struct DiagonalGaussian {
    settings: GaussianSettings,
    mean: Vec<f64>,
    variance: Vec<f64>,
    std_dev: Vec<f64>,
    active: Vec<usize>,
}

impl DiagonalGaussian {
    /// A policy with mean `initial_mean` and variance `initial_variance` (floored at
    /// `min_variance`, as [`Policy::reset`] restores it) on every step.
    pub fn new(settings: GaussianSettings) -> Result<Self> {
        settings.validate()?;
        let mean = settings.initial_mean_sequence();
        let variance = settings.initial_variance_sequence();
        let std_dev = vec![0.0; variance.len()];
        let mut policy = Self {
            settings,
            mean,
            variance,
            std_dev,
            active: Vec::new(),
        };
        // The variances `reset` restores (floored at `min_variance`), from the start.
        policy.reset_covariance();
        Ok(policy)
    }

    /// The settings this policy was built from.
    pub fn settings(&self) -> &GaussianSettings {
        &self.settings
    }

    /// The variances (`dim`).
    pub fn variance(&self) -> &[f64] {
        &self.variance
    }

    fn set_variance_at(&mut self, i: usize, v: f64) {
        set_variance(&self.settings, &mut self.variance, &mut self.std_dev, i, v);
    }
}

/// Stores a floored variance (non-finite: the initial one, floored) and its square root.
fn set_variance(
    settings: &GaussianSettings,
    variance: &mut [f64],
    std_dev: &mut [f64],
    i: usize,
    v: f64,
) {
    let v = if v.is_finite() {
        v
    } else {
        settings.initial_variance[i % settings.initial_variance.len()]
    }
    .max(settings.min_variance);
    variance[i] = v;
    std_dev[i] = v.sqrt();
}

impl Policy for DiagonalGaussian {
    fn control_dim(&self) -> usize {
        self.settings.initial_mean.len()
    }

    fn horizon(&self) -> usize {
        self.settings.horizon
    }

    fn mean(&self) -> &[f64] {
        &self.mean
    }

    fn mean_mut(&mut self) -> &mut [f64] {
        &mut self.mean
    }

    fn sample(&self, rng: &mut SampleRng, out: &mut [f64]) {
        for ((o, m), s) in out.iter_mut().zip(&self.mean).zip(&self.std_dev) {
            *o = m + s * rng.standard_normal();
        }
    }

    fn fit(&mut self, samples: &[f64], weights: &[f64]) -> FitReport {
        let d = self.mean.len();
        let (report, h, positive) =
            match fit_mean(samples, weights, &mut self.active, &mut self.mean) {
                Ok(fitted) => fitted,
                Err(degenerate) => return degenerate,
            };
        let active = &self.active[..positive];
        for i in 0..d {
            let mut acc = 0.0;
            for &m in active {
                let e = samples[m * d + i] - self.mean[i];
                acc += weights[m] * e * e;
            }
            set_variance(
                &self.settings,
                &mut self.variance,
                &mut self.std_dev,
                i,
                h * acc,
            );
        }
        report
    }

    fn shift(&mut self, tail: TailFill<'_>) {
        let n_u = self.control_dim();
        let d = self.mean.len();
        let last = d - n_u;
        self.shift_mean(tail);
        self.variance.copy_within(n_u.., 0);
        self.std_dev.copy_within(n_u.., 0);
        for i in 0..n_u {
            self.set_variance_at(last + i, self.settings.initial_variance[i]);
        }
    }

    fn reset_covariance(&mut self) {
        for i in 0..self.mean.len() {
            self.set_variance_at(i, self.settings.initial_variance[i % self.control_dim()]);
        }
    }

    fn reset(&mut self) {
        for step in self.mean.chunks_exact_mut(self.settings.initial_mean.len()) {
            step.copy_from_slice(&self.settings.initial_mean);
        }
        self.reset_covariance();
    }
}
