//! The crate's error type.
//!
//! Errors flow one way: the module errors it wraps ([`VibrationError`], [`ReportError`]) live in
//! leaf files that import nothing of the crate, and nothing here knows the command line, whose
//! own error (`cli::CliError`, feature `cli`) wraps this one.

use sampo_core::InvalidSetting;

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
    /// A setting or parameter violates its documented rule: the shared shape of the
    /// workspace, naming the field (dotted, e.g. `gyro.cutoff_hz`), the value and the rule.
    #[error("invalid value {} for `{}`: {}", .0.value, .0.field(), .0.rule)]
    InvalidSetting(#[from] InvalidSetting),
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
    /// A `[[faults]]` entry of a sensor-fault schedule is invalid (names the entry and field).
    #[error(transparent)]
    InvalidFault(#[from] crate::plant::InvalidFault),
    /// The vibration analysis failed (its settings or its input window).
    #[error(transparent)]
    Vibration(#[from] VibrationError),
    /// Writing or reading a result file failed.
    #[error(transparent)]
    Report(#[from] ReportError),
}

/// `Result` with this crate's [`Error`].
pub type Result<T> = std::result::Result<T, Error>;

/// Checks used by every `validate()` in the crate: thin wrappers over
/// [`sampo_core::setting::check`] that return this crate's [`Result`] and split a dotted field
/// (`gyro.cutoff_hz`) into the error's path, so `InvalidSetting::path` names each level.
pub(crate) mod check {
    use sampo_core::setting::check as shared;

    use super::{Error, Result};

    /// The shared check's outcome as this crate's, with the dotted field split into its path.
    fn lift(checked: shared::Checked) -> Result<()> {
        checked.map_err(|mut e| {
            e.path = e
                .path
                .iter()
                .flat_map(|segment| segment.split('.'))
                .collect();
            Error::InvalidSetting(e)
        })
    }

    /// The value must be finite.
    pub(crate) fn finite(field: &'static str, value: f64) -> Result<()> {
        lift(shared::finite(field, value))
    }

    /// The value must be finite and > 0.
    pub(crate) fn positive(field: &'static str, value: f64) -> Result<()> {
        finite(field, value)?;
        require(value > 0.0, field, value, "must be > 0")
    }

    /// The value must be finite and >= 0.
    pub(crate) fn non_negative(field: &'static str, value: f64) -> Result<()> {
        finite(field, value)?;
        require(value >= 0.0, field, value, "must be >= 0")
    }

    /// The value must be finite and strictly below `bound`.
    pub(crate) fn below(
        field: &'static str,
        value: f64,
        bound: f64,
        rule: &'static str,
    ) -> Result<()> {
        finite(field, value)?;
        require(value < bound, field, value, rule)
    }

    /// A rule that is not a simple bound.
    pub(crate) fn require(
        ok: bool,
        field: &'static str,
        value: f64,
        rule: &'static str,
    ) -> Result<()> {
        lift(shared::rule(field, value, ok, rule))
    }

    /// Each seed at most once: a seed given twice would repeat its runs exactly (a dataset
    /// with a repeated run is refused by `identify`; a mean over seeds would count one twice).
    /// The value named is the first repeated seed.
    pub(crate) fn distinct_seeds(field: &'static str, seeds: &[u64]) -> Result<()> {
        let repeated = first_repeated(seeds);
        require(
            repeated.is_none(),
            field,
            repeated.unwrap_or_default() as f64,
            REPEATED_SEED_RULE,
        )
    }

    /// The rule [`distinct_seeds`] states.
    pub(crate) const REPEATED_SEED_RULE: &str =
        "must list each seed at most once (a repeated seed repeats its runs exactly)";

    /// The first seed that appears a second time in `seeds`.
    pub(crate) fn first_repeated(seeds: &[u64]) -> Option<u64> {
        seeds
            .iter()
            .enumerate()
            .find_map(|(i, s)| seeds[..i].contains(s).then_some(*s))
    }

    /// A rule over several settings at once: `field` names the quantity the rule bounds (one
    /// no setting sets by itself, e.g. `collect.rows`), `involves` the dotted fields that
    /// make it, recorded in [`sampo_core::setting::InvalidSetting::involves`] (the CLI names
    /// their options).
    pub(crate) fn require_over(
        ok: bool,
        field: &'static str,
        value: f64,
        rule: &'static str,
        involves: &[&'static str],
    ) -> Result<()> {
        require(ok, field, value, rule).map_err(|e| match e {
            Error::InvalidSetting(setting) => Error::InvalidSetting(
                involves
                    .iter()
                    .fold(setting, |setting, other| setting.involving(other)),
            ),
            other => other,
        })
    }

    #[cfg(test)]
    mod tests {
        use super::*;

        #[test]
        fn dotted_fields_become_paths() {
            let Err(Error::InvalidSetting(e)) = positive("gyro.cutoff_hz", -1.0) else {
                panic!("expected InvalidSetting");
            };
            assert_eq!(e.path, ["gyro", "cutoff_hz"]);
            assert_eq!(e.field(), "gyro.cutoff_hz");
        }
    }
}
