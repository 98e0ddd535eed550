//! One-ulp steps for the random test models and rows, shared by the test binaries and benches
//! (`f64::next_up` / `next_down` need Rust 1.86, newer than the workspace's minimum).
#![allow(dead_code)] // each includer uses part of it

/// The smallest `f64` above `x` (`x` itself for NaN and +inf).
pub fn next_up(x: f64) -> f64 {
    if x.is_nan() || x == f64::INFINITY {
        x
    } else if x == 0.0 {
        f64::from_bits(1)
    } else if x > 0.0 {
        f64::from_bits(x.to_bits() + 1)
    } else {
        f64::from_bits(x.to_bits() - 1)
    }
}

/// The largest `f64` below `x` (`x` itself for NaN and -inf).
pub fn next_down(x: f64) -> f64 {
    -next_up(-x)
}
