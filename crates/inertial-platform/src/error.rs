//! The crate's error type.
//!
//! Errors flow one way: the module errors it wraps ([`VibrationError`], [`ReportError`]) live in
//! leaf files that import nothing of the crate, and nothing here knows the command line, whose
//! own error (`cli::CliError`, feature `cli`) wraps this one.

use crate::report::ReportError;
use crate::vibration::VibrationError;

/// Everything that can go wrong in the `inertial-platform` library.
///
/// Invalid settings name the offending field (dotted path, e.g. `gyro.cutoff_hz`), its value and
/// the rule it broke, so the message can be shown to a user as is. The module errors
/// ([`VibrationError`], [`ReportError`]) convert into it with `?`, so a caller of several
/// modules needs only this one type.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A setting or parameter violates its documented rule.
    #[error("invalid value {value} for `{field}`: {rule}")]
    InvalidParameter {
        /// Dotted name of the field, e.g. `inertia` or `gyro.cutoff_hz`.
        field: &'static str,
        /// The rejected value.
        value: f64,
        /// The rule that was violated, e.g. `must be > 0`.
        rule: &'static str,
    },
    /// A plant was asked to apply a non-finite PWM command.
    #[error("non-finite PWM command {value}")]
    NonFiniteCommand {
        /// The rejected command.
        value: f64,
    },
    /// The simulated state or a reading became non-finite (a diverging simulation); the run
    /// is stopped rather than producing NaN results.
    #[error("the simulation diverged at control step {step}: `{quantity}` is {value}")]
    NonFiniteState {
        /// The control step (0-based) at whose end the value was found.
        step: usize,
        /// Which quantity, e.g. `theta` or `y_p`.
        quantity: &'static str,
        /// The non-finite value.
        value: f64,
    },
    /// The vibration analysis failed (its settings or its input window).
    #[error(transparent)]
    Vibration(#[from] VibrationError),
    /// Writing or reading a result file failed.
    #[error(transparent)]
    Report(#[from] ReportError),
}

/// `Result` with this crate's [`Error`].
pub type Result<T> = std::result::Result<T, Error>;

/// Checks used by every `validate()` in the crate.
pub(crate) mod check {
    use super::{Error, Result};

    fn fail(field: &'static str, value: f64, rule: &'static str) -> Result<()> {
        Err(Error::InvalidParameter { field, value, rule })
    }

    /// The value must be finite.
    pub(crate) fn finite(field: &'static str, value: f64) -> Result<()> {
        if value.is_finite() {
            Ok(())
        } else {
            fail(field, value, "must be finite")
        }
    }

    /// The value must be finite and > 0.
    pub(crate) fn positive(field: &'static str, value: f64) -> Result<()> {
        finite(field, value)?;
        if value > 0.0 {
            Ok(())
        } else {
            fail(field, value, "must be > 0")
        }
    }

    /// The value must be finite and >= 0.
    pub(crate) fn non_negative(field: &'static str, value: f64) -> Result<()> {
        finite(field, value)?;
        if value >= 0.0 {
            Ok(())
        } else {
            fail(field, value, "must be >= 0")
        }
    }

    /// The value must be finite and strictly below `bound`.
    pub(crate) fn below(
        field: &'static str,
        value: f64,
        bound: f64,
        rule: &'static str,
    ) -> Result<()> {
        finite(field, value)?;
        if value < bound {
            Ok(())
        } else {
            fail(field, value, rule)
        }
    }

    /// A rule that is not a simple bound.
    pub(crate) fn require(
        ok: bool,
        field: &'static str,
        value: f64,
        rule: &'static str,
    ) -> Result<()> {
        if ok { Ok(()) } else { fail(field, value, rule) }
    }
}
