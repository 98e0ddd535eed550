//! Sines and cosines of angles that moved a little since the last exact evaluation.
//!
//! The RK4 stages and the half-substep base samples move their angles by tiny amounts (the
//! platform by about `omega dt`, the base phase by `2 pi f dt / 2`), so the substep loop
//! evaluates `sin`/`cos` exactly once and shifts them with the angle-addition formulas, using
//! Taylor series for the small shift. Below [`SMALL_ANGLE`] the truncated series are exact to
//! well under one ulp (remainders below 3e-19); larger shifts fall back to the library call.

/// Largest shift handled by the series, rad.
pub(crate) const SMALL_ANGLE: f64 = 0.1;

/// Below this shift the series stop after two terms (relative remainders below 1e-18), rad.
const TINY_ANGLE: f64 = 1e-4;

/// `(sin(x), cos(x) - 1)` for `|x| <= TINY_ANGLE`: sin to x^3, cos to x^4.
#[inline]
fn tiny_sin_cosm1(x: f64) -> (f64, f64) {
    let x2 = x * x;
    (x - x * x2 * (1.0 / 6.0), x2 * (-0.5 + x2 * (1.0 / 24.0)))
}

/// Below this shift the series stop after three terms (relative remainders below 1e-17), rad.
const MEDIUM_ANGLE: f64 = 5e-3;

/// `(sin(x), cos(x) - 1)` for `|x| <= MEDIUM_ANGLE`: sin to x^5, cos to x^6.
#[inline]
fn medium_sin_cosm1(x: f64) -> (f64, f64) {
    let x2 = x * x;
    (
        x + x * x2 * (-1.0 / 6.0 + x2 * (1.0 / 120.0)),
        x2 * (-0.5 + x2 * (1.0 / 24.0 + x2 * (-1.0 / 720.0))),
    )
}

/// `(sin(x), cos(x) - 1)` for `|x| <= SMALL_ANGLE` with the shortest series that is exact.
#[inline]
fn sin_cosm1(x: f64) -> (f64, f64) {
    let magnitude = x.abs();
    if magnitude <= TINY_ANGLE {
        tiny_sin_cosm1(x)
    } else if magnitude <= MEDIUM_ANGLE {
        medium_sin_cosm1(x)
    } else {
        small_sin_cosm1(x)
    }
}

/// `(sin(x), cos(x) - 1)` for `|x| <= SMALL_ANGLE`: Taylor polynomials in Horner form
/// (sin to x^9, cos to x^10), multiplications only.
#[inline]
pub(crate) fn small_sin_cosm1(x: f64) -> (f64, f64) {
    const S3: f64 = -1.0 / 6.0;
    const S5: f64 = 1.0 / 120.0;
    const S7: f64 = -1.0 / 5040.0;
    const S9: f64 = 1.0 / 362_880.0;
    const C2: f64 = -0.5;
    const C4: f64 = 1.0 / 24.0;
    const C6: f64 = -1.0 / 720.0;
    const C8: f64 = 1.0 / 40_320.0;
    const C10: f64 = -1.0 / 3_628_800.0;
    let x2 = x * x;
    let sin = x + x * x2 * (S3 + x2 * (S5 + x2 * (S7 + x2 * S9)));
    let cosm1 = x2 * (C2 + x2 * (C4 + x2 * (C6 + x2 * (C8 + x2 * C10))));
    (sin, cosm1)
}

/// `(sin(a + d), cos(a + d))` from `(sin(a), cos(a))`; `a_plus_d` is used when `d` is large.
#[inline]
pub(crate) fn shift(sin_a: f64, cos_a: f64, d: f64, a_plus_d: f64) -> (f64, f64) {
    if d.abs() <= SMALL_ANGLE {
        let (s, cm1) = sin_cosm1(d);
        (
            sin_a + (sin_a * cm1 + cos_a * s),
            cos_a + (cos_a * cm1 - sin_a * s),
        )
    } else {
        a_plus_d.sin_cos()
    }
}

/// `sin(a + d)` from `(sin(a), cos(a))`; `a_plus_d` is used when `d` is large.
#[inline]
pub(crate) fn shift_sin(sin_a: f64, cos_a: f64, d: f64, a_plus_d: f64) -> f64 {
    if d.abs() <= SMALL_ANGLE {
        let (s, cm1) = sin_cosm1(d);
        sin_a + (sin_a * cm1 + cos_a * s)
    } else {
        a_plus_d.sin()
    }
}

/// A fixed rotation by a small angle, applied repeatedly.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Rotation {
    sin: f64,
    cosm1: f64,
}

impl Rotation {
    /// The rotation by `angle`, if it is small enough for the series (else `None`).
    #[inline]
    pub fn new(angle: f64) -> Option<Self> {
        (angle.abs() <= SMALL_ANGLE).then(|| {
            let (sin, cosm1) = small_sin_cosm1(angle);
            Self { sin, cosm1 }
        })
    }

    /// `(sin(a + angle), cos(a + angle))` from `(sin(a), cos(a))`.
    #[inline]
    pub fn apply(&self, sin_a: f64, cos_a: f64) -> (f64, f64) {
        (
            sin_a + (sin_a * self.cosm1 + cos_a * self.sin),
            cos_a + (cos_a * self.cosm1 - sin_a * self.sin),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn series_match_the_library_to_an_ulp() {
        type Series = fn(f64) -> (f64, f64);
        let tiers: [(Series, f64); 4] = [
            (tiny_sin_cosm1, TINY_ANGLE),
            (medium_sin_cosm1, MEDIUM_ANGLE),
            (small_sin_cosm1, SMALL_ANGLE),
            (sin_cosm1, SMALL_ANGLE),
        ];
        for (series, limit) in tiers {
            for i in -2000..=2000 {
                // Dense near the limit and log-spaced down to 1e-12.
                let frac = i as f64 / 2000.0;
                for x in [
                    limit * frac,
                    limit * frac.signum() * 1e-8_f64.powf(1.0 - frac.abs()),
                ] {
                    let (s, cm1) = series(x);
                    let sin_err = (s - x.sin()).abs();
                    assert!(
                        sin_err <= 2.0 * f64::EPSILON * x.abs(),
                        "sin {x}: {sin_err:e}"
                    );
                    assert!((1.0 + cm1 - x.cos()).abs() <= 2.0 * f64::EPSILON, "cos {x}");
                }
            }
        }
    }

    #[test]
    fn shift_matches_direct_evaluation() {
        for &a in &[-3.0, -0.2, 0.0, 0.7, 2.5, 8.4] {
            for &d in &[
                -0.3, -0.05, -1e-3, -1e-6, 0.0, 3e-5, 9e-5, 1.1e-4, 0.09, 0.5,
            ] {
                let (sa, ca) = f64::sin_cos(a);
                let (s, c) = shift(sa, ca, d, a + d);
                // a + d itself is rounded to half an ulp of |a|.
                let tol = 4e-16 * (1.0 + a.abs());
                assert!((s - (a + d).sin()).abs() < tol, "sin {a} {d}");
                assert!((c - (a + d).cos()).abs() < tol, "cos {a} {d}");
            }
        }
    }
}
