//! The Lagrange dual of Section 3.2: one multiplier `nu_j >= 0` per constraint component.
//!
//! Samples are ranked by the dual cost `J(u) + sum_j nu_j max(C_j(u), 0)`, and after every
//! iteration `i` the multipliers take one ascent step with the step size `beta_i` of the
//! [`StepSchedule`], by the [`DualUpdate`] rule:
//! - [`DualUpdate::ProjectedMean`] (default): `nu_j <- clamp(nu_j + beta_i * mean_m C_j(u_m), 0,
//!   cap)`, projected ascent on the mean constraint value of the valid samples. It decreases
//!   again once the samples satisfy the constraint on average, and its step does not grow with
//!   `M_s`.
//! - [`DualUpdate::PaperSum`]: `nu_j <- nu_j + beta_i * sum_m max(C_j(u_m), 0)` (Algorithm 1,
//!   line 10), for reproducing the paper. It never decreases, its step grows with `M_s`
//!   (a violation `v` in every sample adds `beta * M_s * v`), and with the persistence across
//!   control steps it keeps growing for as long as any sample violates: measured, it leaves a
//!   rate-limited reach task far from its target (README, "Constraint handling").
//!
//! The multipliers persist across control steps (they are a property of the problem, not of one
//! step) and stay finite and in `[0, `[`DualSettings::max_multiplier`]`]`.
//!
//! Whether the samples are projected before their rollouts is the other half of constraint
//! handling ([`SampleHandling`](crate::SampleHandling)); with projected samples and a constraint
//! whose projection is exact (as [`BoxRate`](crate::BoxRate)'s), every sample is feasible and the
//! default rule keeps the multipliers at 0.

use crate::error::Result;
use crate::setting::check;

/// Step sizes `beta_i` of the multiplier update, indexed by the iteration `i` within a control
/// step (the paper's `{beta_{l,0}, beta_{l,1}, ...}`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum StepSchedule {
    /// `beta_i = beta`.
    Constant {
        /// The step size, finite and `>= 0` (0 freezes the multipliers).
        beta: f64,
    },
    /// `beta_i = beta0 / (i + 1)`.
    Harmonic {
        /// The first step size, finite and `>= 0`.
        beta0: f64,
    },
    /// `beta_i = beta0 * ratio^i`.
    Geometric {
        /// The first step size, finite and `>= 0`.
        beta0: f64,
        /// The ratio, finite and `>= 0`.
        ratio: f64,
    },
}

impl StepSchedule {
    /// The step size of iteration `i`.
    pub fn beta(&self, i: usize) -> f64 {
        match *self {
            Self::Constant { beta } => beta,
            Self::Harmonic { beta0 } => beta0 / (i as f64 + 1.0),
            Self::Geometric { beta0, ratio } => beta0 * ratio.powi(i.min(i32::MAX as usize) as i32),
        }
    }

    fn validate(&self) -> Result<()> {
        let check = |field: &'static str, value: f64| -> Result<()> {
            Ok(check::non_negative(field, value).map_err(|e| e.within("schedule"))?)
        };
        match *self {
            Self::Constant { beta } => check("beta", beta),
            Self::Harmonic { beta0 } => check("beta0", beta0),
            Self::Geometric { beta0, ratio } => {
                check("beta0", beta0)?;
                check("ratio", ratio)
            }
        }
    }
}

/// How the multipliers move after an iteration (see the [module docs](self)).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub enum DualUpdate {
    /// `nu_j <- clamp(nu_j + beta_i * mean_m C_j(u_m), 0, cap)` over the valid samples
    /// (default): can decrease, the step does not scale with `M_s`.
    #[default]
    ProjectedMean,
    /// The paper's `nu_j <- min(nu_j + beta_i * sum_m max(C_j(u_m), 0), cap)`: never decreases,
    /// the step scales with `M_s`.
    PaperSum,
}

/// Settings of the dual update.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DualSettings {
    /// The update rule; default [`DualUpdate::ProjectedMean`].
    pub update: DualUpdate,
    /// Step sizes; default `Constant { beta: 0.1 }`. The right scale depends on the cost: with
    /// [`DualUpdate::ProjectedMean`] a mean constraint value `v` moves `nu` by `beta * v` per
    /// iteration; with [`DualUpdate::PaperSum`] a violation `v` in all `M_s` samples raises it
    /// by `beta * M_s * v`.
    pub schedule: StepSchedule,
    /// Upper cap on every multiplier (finite, `> 0`); default `1e9`.
    pub max_multiplier: f64,
}

impl Default for DualSettings {
    /// `update = ProjectedMean`, `schedule = Constant { beta: 0.1 }`, `max_multiplier = 1e9`.
    fn default() -> Self {
        Self {
            update: DualUpdate::ProjectedMean,
            schedule: StepSchedule::Constant { beta: 0.1 },
            max_multiplier: 1e9,
        }
    }
}

impl DualSettings {
    /// The paper's rule ([`DualUpdate::PaperSum`]) with the default step schedule and cap.
    pub fn paper() -> Self {
        Self {
            update: DualUpdate::PaperSum,
            ..Self::default()
        }
    }

    /// Checks every field; one error per violated field.
    pub fn validate(&self) -> Result<()> {
        self.schedule.validate()?;
        check::positive("max_multiplier", self.max_multiplier)?;
        Ok(())
    }
}

/// The multipliers and their update rule.
#[derive(Clone, Debug, PartialEq)]
pub struct Dual {
    settings: DualSettings,
    multipliers: Vec<f64>,
    any_positive: bool,
    /// Scratch for [`Dual::update`]: the per-component sums (all 0 between updates).
    violation_sums: Vec<f64>,
}

impl Dual {
    /// Zero multipliers for `components` constraint components.
    pub fn new(settings: DualSettings, components: usize) -> Result<Self> {
        settings.validate()?;
        Ok(Self {
            settings,
            multipliers: vec![0.0; components],
            any_positive: false,
            violation_sums: vec![0.0; components],
        })
    }

    /// The settings.
    pub fn settings(&self) -> &DualSettings {
        &self.settings
    }

    /// Replaces the settings from the next update on, keeping the multipliers (lowered to a
    /// smaller [`max_multiplier`](DualSettings::max_multiplier), so that they stay in
    /// `[0, max_multiplier]`); on an invalid setting nothing changes.
    pub fn set_settings(&mut self, settings: DualSettings) -> Result<()> {
        settings.validate()?;
        let cap = settings.max_multiplier;
        for nu in &mut self.multipliers {
            *nu = nu.min(cap);
        }
        self.any_positive = self.multipliers.iter().any(|nu| *nu > 0.0);
        self.settings = settings;
        Ok(())
    }

    /// The current multipliers (all finite and `>= 0`).
    pub fn multipliers(&self) -> &[f64] {
        &self.multipliers
    }

    /// The penalty and the total violation of one row (see [`penalty_and_violation`]).
    #[inline]
    pub(crate) fn penalty_and_violation(&self, row: &[f64]) -> (f64, f64) {
        penalty_and_violation(&self.multipliers, self.any_positive, row)
    }

    /// Sets all multipliers to 0.
    pub fn reset(&mut self) {
        self.multipliers.fill(0.0);
        self.any_positive = false;
    }

    /// The penalty `sum_j nu_j max(C_j, 0)` of one sample's constraint values; `NaN` values of
    /// `C` make the penalty `NaN` (the sample is then invalid).
    pub fn penalty(&self, constraint_values: &[f64]) -> f64 {
        if !self.any_positive {
            // All multipliers 0: only NaN detection remains.
            return if constraint_values.iter().any(|c| c.is_nan()) {
                f64::NAN
            } else {
                0.0
            };
        }
        let mut p = 0.0;
        for (nu, &c) in self.multipliers.iter().zip(constraint_values) {
            if c.is_nan() {
                return f64::NAN;
            }
            if c > 0.0 && *nu > 0.0 {
                p += nu * c;
            }
        }
        p
    }

    /// One ascent step with the step size of `iteration`, by the [`DualUpdate`] rule:
    /// `constraint_values` holds one row of `C` per sample (row-major); rows with
    /// `valid[m] == false` are skipped. Each multiplier moves once and stays finite, in
    /// `[0, `[`DualSettings::max_multiplier`]`]`, whatever the values:
    /// - `NaN` (unknown) and `+inf` components count 0 (in the optimizer a sample with one is
    ///   invalid and skipped whole; here they cannot make a multiplier NaN or infinite).
    /// - `-inf` is satisfied by an unbounded amount: under [`DualUpdate::PaperSum`] its
    ///   positive part is 0, so it does not raise the multiplier; under
    ///   [`DualUpdate::ProjectedMean`] the mean of the component is `-inf` and its multiplier
    ///   drops to 0, as it does for a very large finite margin (the limit, not a jump back to
    ///   "on the boundary").
    /// - Sums that overflow end at the cap (`+inf`) or at 0 (`-inf`, or `NaN` when a finite sum
    ///   overflowing to `+inf` meets a `-inf`).
    pub fn update(&mut self, iteration: usize, constraint_values: &[f64], valid: &[bool]) {
        let n_c = self.multipliers.len();
        if n_c == 0 {
            return;
        }
        let beta = self.settings.schedule.beta(iteration);
        if !(beta > 0.0 && beta.is_finite()) {
            return;
        }
        let rule = self.settings.update;
        let sums = &mut self.violation_sums;
        let mut rows = 0usize;
        for (row, _) in constraint_values
            .chunks_exact(n_c)
            .zip(valid)
            .filter(|(_, ok)| **ok)
        {
            rows += 1;
            // Independent per component (vectorisable). NaN and +inf components count 0; -inf
            // adds 0 to the paper's positive parts and -inf to the mean's sum.
            match rule {
                DualUpdate::PaperSum => {
                    for (sum, &c) in sums.iter_mut().zip(row) {
                        *sum += if c.is_finite() { c.max(0.0) } else { 0.0 };
                    }
                }
                DualUpdate::ProjectedMean => {
                    for (sum, &c) in sums.iter_mut().zip(row) {
                        // `c < inf` is false for NaN and +inf.
                        *sum += if c < f64::INFINITY { c } else { 0.0 };
                    }
                }
            }
        }
        if rows == 0 {
            return;
        }
        // The sum's step for the paper; the mean's otherwise (independent of `M_s`).
        let scale = match rule {
            DualUpdate::PaperSum => beta,
            DualUpdate::ProjectedMean => beta / rows as f64,
        };
        let cap = self.settings.max_multiplier;
        let mut any = false;
        for (nu, sum) in self.multipliers.iter_mut().zip(sums.iter_mut()) {
            let next = *nu + scale * *sum;
            // `max` first: it maps a NaN sum (an overflow to +inf meeting a -inf) and -inf to
            // 0, and the clamp keeps the multiplier in [0, cap].
            *nu = next.max(0.0).min(cap);
            any |= *nu > 0.0;
            *sum = 0.0;
        }
        self.any_positive = any;
    }
}

/// The penalty `sum_j nu_j max(C_j, 0)` and the total violation `sum_j max(C_j, 0)` of one
/// row in one pass; both `NaN` if any component is NaN.
#[inline]
pub(crate) fn penalty_and_violation(
    multipliers: &[f64],
    any_positive: bool,
    row: &[f64],
) -> (f64, f64) {
    // Branch-free: near a bound, whether a sample violates is a coin flip for the predictor.
    // Two interleaved sums (combined in a fixed order) fill the two lanes of a vector. A
    // NaN component shows up in the plain sum of the row (`max` would swallow it); that sum is
    // NaN without any NaN component only when the row holds both infinities, and then the
    // violation is infinite and the sample invalid all the same.
    let mut penalty = [0.0; LANES];
    let mut violation = [0.0; LANES];
    let mut plain = [0.0; LANES];
    let mut rows = row.chunks_exact(LANES);
    if any_positive {
        // Component `i` goes to lane `i % LANES`; four per trip halves the loop overhead.
        let n = row.len().min(multipliers.len());
        let (row, nus) = (&row[..n], &multipliers[..n]);
        let mut quads = row.chunks_exact(2 * LANES);
        let mut nu_quads = nus.chunks_exact(2 * LANES);
        for (c, nu) in quads.by_ref().zip(nu_quads.by_ref()) {
            for i in 0..2 * LANES {
                let v = c[i].max(0.0);
                violation[i % LANES] += v;
                penalty[i % LANES] += nu[i] * v;
                plain[i % LANES] += c[i];
            }
        }
        for (i, (&c, nu)) in quads
            .remainder()
            .iter()
            .zip(nu_quads.remainder())
            .enumerate()
        {
            let v = c.max(0.0);
            violation[i % LANES] += v;
            penalty[i % LANES] += nu * v;
            plain[i % LANES] += c;
        }
    } else {
        for c in rows.by_ref() {
            for l in 0..LANES {
                violation[l] += c[l].max(0.0);
                plain[l] += c[l];
            }
        }
        for (l, &c) in rows.remainder().iter().enumerate() {
            violation[l] += c.max(0.0);
            plain[l] += c;
        }
    }
    let total = |a: [f64; LANES]| a[0] + a[1];
    if total(plain).is_nan() {
        (f64::NAN, f64::NAN)
    } else {
        (total(penalty), total(violation))
    }
}

/// Interleaved partial sums in [`penalty_and_violation`].
const LANES: usize = 2;

/// Total positive part `sum_j max(C_j, 0)` of one constraint row.
///
/// A component of `-inf` is satisfied (by an unbounded amount, e.g. `lower - u` overflowing
/// for bounds near `f64::MAX`) and adds 0; `+inf` is an infinite violation (the total is
/// `+inf`); `NaN` is unknown and makes the total `NaN`, whatever the other components.
pub fn total_violation(constraint_values: &[f64]) -> f64 {
    let mut v = 0.0;
    for &c in constraint_values {
        if c.is_nan() {
            return f64::NAN;
        }
        if c > 0.0 {
            v += c;
        }
    }
    v
}
