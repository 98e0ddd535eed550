//! One shape for an invalid setting, shared by the crates: [`InvalidSetting`] names the field
//! (dotted for nested settings, e.g. `optimizer.samples`), the value given ([`SettingValue`]) and
//! the rule it breaks; the [`check`] helpers build it. A command line or a config reader maps an
//! error to its option by the field alone.

use std::fmt;

/// The value of an invalid setting, as given.
#[derive(Clone, Debug, PartialEq)]
pub enum SettingValue {
    /// A real number.
    Real(f64),
    /// An integer (counts, sizes, indices; saturated at `i128`'s range).
    Integer(i128),
    /// Anything else, as text.
    Text(String),
}

impl fmt::Display for SettingValue {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SettingValue::Real(v) => write!(f, "{v}"),
            SettingValue::Integer(v) => write!(f, "{v}"),
            SettingValue::Text(v) => write!(f, "{v:?}"),
        }
    }
}

impl From<f64> for SettingValue {
    fn from(v: f64) -> Self {
        SettingValue::Real(v)
    }
}

impl From<f32> for SettingValue {
    fn from(v: f32) -> Self {
        SettingValue::Real(f64::from(v))
    }
}

macro_rules! integer_values {
    ($($t:ty),*) => {$(
        impl From<$t> for SettingValue {
            fn from(v: $t) -> Self {
                SettingValue::Integer(i128::try_from(v).unwrap_or(i128::MAX))
            }
        }
    )*};
}

integer_values!(u8, u16, u32, u64, usize, i8, i16, i32, i64, isize);

impl From<bool> for SettingValue {
    fn from(v: bool) -> Self {
        SettingValue::Text(v.to_string())
    }
}

impl From<&str> for SettingValue {
    fn from(v: &str) -> Self {
        SettingValue::Text(v.to_owned())
    }
}

impl From<String> for SettingValue {
    fn from(v: String) -> Self {
        SettingValue::Text(v)
    }
}

impl From<std::time::Duration> for SettingValue {
    fn from(v: std::time::Duration) -> Self {
        SettingValue::Real(v.as_secs_f64())
    }
}

/// A setting that breaks its rule: `field` (dotted for nested settings, with `[i]` for an
/// element, e.g. `initial_variance[1]`), the `value` given and the `rule`.
///
/// # Example
/// ```
/// use sampo_core::setting::{InvalidSetting, SettingValue, check};
///
/// let error = check::positive("learning_rate", -0.1).unwrap_err();
/// assert_eq!(error.field(), "learning_rate");
/// assert_eq!(error.value, SettingValue::Real(-0.1));
/// assert_eq!(error.to_string(), "learning_rate = -0.1: must be finite and > 0");
/// // Nested settings prefix their parent's field.
/// assert_eq!(error.within("trees").field(), "trees.learning_rate");
/// ```
#[derive(Clone, Debug, PartialEq)]
pub struct InvalidSetting {
    /// The field path, outermost first (`["optimizer", "samples"]` is `optimizer.samples`).
    pub path: Vec<&'static str>,
    /// The element of a list-valued field, if the rule is per element.
    pub index: Option<usize>,
    /// The value given.
    pub value: SettingValue,
    /// The rule it breaks, e.g. `must be at least 2`.
    pub rule: &'static str,
}

impl InvalidSetting {
    /// `field = value` breaks `rule`.
    pub fn new(field: &'static str, value: impl Into<SettingValue>, rule: &'static str) -> Self {
        Self {
            path: vec![field],
            index: None,
            value: value.into(),
            rule,
        }
    }

    /// Element `index` of the list `field` breaks `rule`.
    pub fn element(
        field: &'static str,
        index: usize,
        value: impl Into<SettingValue>,
        rule: &'static str,
    ) -> Self {
        Self {
            index: Some(index),
            ..Self::new(field, value, rule)
        }
    }

    /// The same error one level down: the field becomes `parent.field`.
    pub fn within(mut self, parent: &'static str) -> Self {
        self.path.insert(0, parent);
        self
    }

    /// The dotted field, with the element index if any: `optimizer.samples`,
    /// `initial_variance[1]`.
    pub fn field(&self) -> String {
        let mut field = self.path.join(".");
        if let Some(index) = self.index {
            field.push_str(&format!("[{index}]"));
        }
        field
    }
}

impl fmt::Display for InvalidSetting {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} = {}: {}", self.field(), self.value, self.rule)
    }
}

impl std::error::Error for InvalidSetting {}

/// Checks that build an [`InvalidSetting`] naming the field, the value and the rule.
pub mod check {
    use super::InvalidSetting;

    /// `Ok` or the error.
    pub type Checked = Result<(), InvalidSetting>;

    /// `value >= min`.
    pub fn at_least<T>(field: &'static str, value: T, min: T, rule: &'static str) -> Checked
    where
        T: PartialOrd + Into<super::SettingValue>,
    {
        if value >= min {
            Ok(())
        } else {
            Err(InvalidSetting::new(field, value, rule))
        }
    }

    /// `value <= max`.
    pub fn at_most<T>(field: &'static str, value: T, max: T, rule: &'static str) -> Checked
    where
        T: PartialOrd + Into<super::SettingValue>,
    {
        if value <= max {
            Ok(())
        } else {
            Err(InvalidSetting::new(field, value, rule))
        }
    }

    /// `value` is finite and `> 0`.
    pub fn positive(field: &'static str, value: f64) -> Checked {
        rule(
            field,
            value,
            value.is_finite() && value > 0.0,
            "must be finite and > 0",
        )
    }

    /// `value` is finite and `>= 0`.
    pub fn non_negative(field: &'static str, value: f64) -> Checked {
        rule(
            field,
            value,
            value.is_finite() && value >= 0.0,
            "must be finite and >= 0",
        )
    }

    /// `value` is finite.
    pub fn finite(field: &'static str, value: f64) -> Checked {
        rule(field, value, value.is_finite(), "must be finite")
    }

    /// `value` is not NaN.
    pub fn not_nan(field: &'static str, value: f64) -> Checked {
        rule(field, value, !value.is_nan(), "must not be NaN")
    }

    /// `value` lies in `[min, max]` (NaN never does).
    pub fn in_range(
        field: &'static str,
        value: f64,
        min: f64,
        max: f64,
        text: &'static str,
    ) -> Checked {
        rule(field, value, value >= min && value <= max, text)
    }

    /// Every element is finite and `> 0`; the error names the first that is not.
    pub fn each_positive(field: &'static str, values: &[f64]) -> Checked {
        match values.iter().position(|v| !(v.is_finite() && *v > 0.0)) {
            Some(i) => Err(InvalidSetting::element(
                field,
                i,
                values[i],
                "must be finite and > 0",
            )),
            None => Ok(()),
        }
    }

    /// `holds`, else `field = value` breaks `text`.
    pub fn rule<T: Into<super::SettingValue>>(
        field: &'static str,
        value: T,
        holds: bool,
        text: &'static str,
    ) -> Checked {
        if holds {
            Ok(())
        } else {
            Err(InvalidSetting::new(field, value, text))
        }
    }
}
