//! Least-squares fit of `a cos(w s) + b sin(w s) + c` to a window, and Gauss-Newton refinement of
//! `w` (the four-parameter sine fit).
//!
//! Time `s` is measured from the window's centre, which decorrelates the frequency from the
//! phase and keeps the normal equations well conditioned. Samples at or beyond the gyro's range
//! (clipped readings) and imputed samples (predictions standing in for bad readings) are left
//! out of every sum: the sinusoid still describes the others.

use nalgebra::{Matrix3, Matrix4, Vector3, Vector4};

/// The samples a fit uses.
#[derive(Debug, Clone, Copy)]
pub(crate) struct FitWindow<'a> {
    /// Samples, oldest first.
    pub values: &'a [f64],
    /// Time between samples, s.
    pub sample_period_s: f64,
    /// Samples with `|y| >= clip_level` are ignored (`f64::INFINITY` keeps all).
    pub clip_level: f64,
    /// Per sample, whether it was imputed (ignored); empty when none was.
    pub imputed: &'a [bool],
}

impl FitWindow<'_> {
    /// `(s, sin(omega s), cos(omega s), y)` for every used sample, `s` measured from the window's
    /// centre. One `sin_cos` per window; the rest by rotation, whose rounding error grows only
    /// linearly with the window length.
    fn samples(&self, omega: f64) -> impl Iterator<Item = (f64, f64, f64, f64)> + '_ {
        let ts = self.sample_period_s;
        let first = -0.5 * (self.values.len() - 1) as f64 * ts;
        let (mut sin, mut cos) = (omega * first).sin_cos();
        let (step_sin, step_cos) = (omega * ts).sin_cos();
        self.values
            .iter()
            .enumerate()
            .map(move |(i, &y)| {
                let item = (first + i as f64 * ts, sin, cos, y);
                (sin, cos) = (
                    sin * step_cos + cos * step_sin,
                    cos * step_cos - sin * step_sin,
                );
                (i, item)
            })
            .filter(move |&(i, (.., y))| self.uses(i, y))
            .map(|(_, item)| item)
    }

    /// Whether the fit uses sample `i` of value `y`: not clipped, not imputed.
    fn uses(&self, i: usize, y: f64) -> bool {
        y.abs() < self.clip_level && !self.imputed.get(i).copied().unwrap_or(false)
    }

    /// Number of samples the fit uses.
    pub fn used(&self) -> usize {
        self.values
            .iter()
            .enumerate()
            .filter(|&(i, &y)| self.uses(i, y))
            .count()
    }

    /// The same window restricted to `range` (for fits to part of the window).
    pub fn part(&self, range: std::ops::Range<usize>) -> Self {
        Self {
            values: &self.values[range.clone()],
            imputed: self.imputed.get(range).unwrap_or(&[]),
            ..*self
        }
    }
}

/// A sinusoid-plus-offset fitted at one angular frequency.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct SineFit {
    /// Angular frequency, rad/s.
    pub omega: f64,
    /// Cosine coefficient.
    pub cos_coef: f64,
    /// Sine coefficient.
    pub sin_coef: f64,
    /// Constant offset.
    pub offset: f64,
    /// Sum of squared residuals over the used samples.
    pub sse: f64,
}

/// Linear least squares for `(a, b, c)` at a fixed `omega`; `None` if the normal equations are
/// singular (too few used samples) or the window's values overflow.
pub(crate) fn fit_at(window: &FitWindow<'_>, omega: f64) -> Option<SineFit> {
    let mut gram = Matrix3::<f64>::zeros();
    let mut rhs = Vector3::<f64>::zeros();
    for (_, sin, cos, y) in window.samples(omega) {
        let row = Vector3::new(cos, sin, 1.0);
        gram += row * row.transpose();
        rhs += row * y;
    }
    let coef = gram.cholesky()?.solve(&rhs);
    let (a, b, c) = (coef[0], coef[1], coef[2]);
    let sse = window
        .samples(omega)
        .map(|(_, sin, cos, y)| (y - (a * cos + b * sin + c)).powi(2))
        .sum();
    let fit = SineFit {
        omega,
        cos_coef: a,
        sin_coef: b,
        offset: c,
        sse,
    };
    fit.is_finite().then_some(fit)
}

impl SineFit {
    fn is_finite(&self) -> bool {
        self.omega.is_finite()
            && self.cos_coef.is_finite()
            && self.sin_coef.is_finite()
            && self.offset.is_finite()
            && self.sse.is_finite()
    }

    /// Amplitude `hypot(a, b)` of the fitted sinusoid.
    pub fn amplitude(&self) -> f64 {
        self.cos_coef.hypot(self.sin_coef)
    }

    /// One Gauss-Newton step on all four parameters; returns the proposed frequency change.
    fn gauss_newton_step(&self, window: &FitWindow<'_>) -> Option<f64> {
        let (a, b, c) = (self.cos_coef, self.sin_coef, self.offset);
        let mut gram = Matrix4::<f64>::zeros();
        let mut rhs = Vector4::<f64>::zeros();
        for (s, sin, cos, y) in window.samples(self.omega) {
            let row = Vector4::new(cos, sin, 1.0, s * (b * cos - a * sin));
            gram += row * row.transpose();
            rhs += row * (y - (a * cos + b * sin + c));
        }
        let step = gram.cholesky()?.solve(&rhs)[3];
        step.is_finite().then_some(step)
    }
}

/// Refines `start` by up to `iterations` Gauss-Newton steps, each limited to `max_step` rad/s,
/// kept inside `omega_min..=omega_max` and accepted only if it lowers the residual. Returns the
/// best fit and the number of accepted steps.
pub(crate) fn refine(
    window: &FitWindow<'_>,
    start: SineFit,
    iterations: usize,
    max_step: f64,
    (omega_min, omega_max): (f64, f64),
) -> (SineFit, usize) {
    let mut best = start;
    for accepted in 0..iterations {
        let Some(step) = best.gauss_newton_step(window) else {
            return (best, accepted);
        };
        if step.abs() <= 1e-12 * best.omega {
            return (best, accepted);
        }
        let omega = (best.omega + step.clamp(-max_step, max_step)).clamp(omega_min, omega_max);
        match fit_at(window, omega) {
            Some(next) if next.sse < best.sse => best = next,
            // No further decrease: at the minimum up to rounding (or at the band's edge).
            _ => return (best, accepted),
        }
    }
    (best, iterations)
}
