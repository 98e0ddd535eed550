//! Least-squares fit of `a cos(w s) + b sin(w s) + c` to a window, and Gauss-Newton refinement of
//! `w` (the four-parameter sine fit).
//!
//! Time `s` is measured from the window's centre, which decorrelates the frequency from the
//! phase and keeps the normal equations well conditioned.

use nalgebra::{Matrix3, Matrix4, Vector3, Vector4};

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
    /// Sum of squared residuals.
    pub sse: f64,
}

/// `(s_i, sin(omega s_i), cos(omega s_i))` for the samples of an `n`-sample window, `s_i`
/// measured from the window's centre. One `sin_cos` per window; the rest by rotation, whose
/// rounding error grows only linearly with the window length.
fn phasors(n: usize, sample_period_s: f64, omega: f64) -> impl Iterator<Item = (f64, f64, f64)> {
    let first = -0.5 * (n - 1) as f64 * sample_period_s;
    let (mut sin, mut cos) = (omega * first).sin_cos();
    let (step_sin, step_cos) = (omega * sample_period_s).sin_cos();
    (0..n).map(move |i| {
        let item = (first + i as f64 * sample_period_s, sin, cos);
        (sin, cos) = (
            sin * step_cos + cos * step_sin,
            cos * step_cos - sin * step_sin,
        );
        item
    })
}

/// Linear least squares for `(a, b, c)` at a fixed `omega`; `None` if the normal equations are
/// singular or the window's values overflow.
pub(crate) fn fit_at(window: &[f64], sample_period_s: f64, omega: f64) -> Option<SineFit> {
    let n = window.len();
    let mut gram = Matrix3::<f64>::zeros();
    let mut rhs = Vector3::<f64>::zeros();
    for (&y, (_, sin, cos)) in window.iter().zip(phasors(n, sample_period_s, omega)) {
        let row = Vector3::new(cos, sin, 1.0);
        gram += row * row.transpose();
        rhs += row * y;
    }
    let coef = gram.cholesky()?.solve(&rhs);
    let (a, b, c) = (coef[0], coef[1], coef[2]);
    let mut sse = 0.0;
    for (&y, (_, sin, cos)) in window.iter().zip(phasors(n, sample_period_s, omega)) {
        let r = y - (a * cos + b * sin + c);
        sse += r * r;
    }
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

    /// One Gauss-Newton step on all four parameters; returns the proposed frequency change.
    fn gauss_newton_step(&self, window: &[f64], sample_period_s: f64) -> Option<f64> {
        let n = window.len();
        let (a, b, c) = (self.cos_coef, self.sin_coef, self.offset);
        let mut gram = Matrix4::<f64>::zeros();
        let mut rhs = Vector4::<f64>::zeros();
        for (&y, (s, sin, cos)) in window.iter().zip(phasors(n, sample_period_s, self.omega)) {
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
    window: &[f64],
    sample_period_s: f64,
    start: SineFit,
    iterations: usize,
    max_step: f64,
    omega_min: f64,
    omega_max: f64,
) -> (SineFit, usize) {
    let mut best = start;
    for accepted in 0..iterations {
        let Some(step) = best.gauss_newton_step(window, sample_period_s) else {
            return (best, accepted);
        };
        if step.abs() <= 1e-12 * best.omega {
            return (best, accepted);
        }
        let omega = (best.omega + step.clamp(-max_step, max_step)).clamp(omega_min, omega_max);
        match fit_at(window, sample_period_s, omega) {
            Some(next) if next.sse < best.sse => best = next,
            // No further decrease: at the minimum up to rounding (or at the band's edge).
            _ => return (best, accepted),
        }
    }
    (best, iterations)
}
