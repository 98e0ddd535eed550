//! One shape for an invalid setting, shared by the crates: [`InvalidSetting`] names the field
//! (dotted for nested settings, e.g. `optimizer.samples`), the value given ([`SettingValue`]) and
//! the rule it breaks, and the other settings a rule over several of them involves
//! ([`InvalidSetting::involves`]); the [`check`] helpers build it. A command line or a config
//! reader maps an error to its options by these fields alone, never by the rule's text.

use std::fmt;

/// The value of an invalid setting, as given. Shown as Rust shows the number, except beyond
/// `[1e-6, 1e16)` in magnitude (not 0, finite or not): there in exponent form (`1e308`,
/// `1e-300`, `inf`).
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
            // Plain decimals print every digit (1e308 as 309 of them, 1e-300 as 300 zeros
            // and a 1): the extremes in exponent form, as given.
            SettingValue::Real(v) if *v != 0.0 && !(1e-6..1e16).contains(&v.abs()) => {
                write!(f, "{v:e}")
            }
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
/// element, e.g. `initial_variance[1]`), the `value` given and the `rule`; for a rule over
/// several settings, the others it `involves`.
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
///
/// // A rule over two settings names the other one as data, not only in its text.
/// let error = InvalidSetting::new("end_step", 3_u64, "must be > start_step").involving("start_step");
/// assert_eq!(error.involved_fields(), ["start_step"]);
/// assert_eq!(error.within("window").involved_fields(), ["window.start_step"]);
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
    /// The other settings the rule involves, each a field path like `path` (in the same
    /// settings, and nested with it by [`within`](Self::within)): `samples` for the rule
    /// `ceil(alpha * samples) must be at least 2` on `alpha`. Empty for a rule on this setting
    /// alone. A reader maps them to its own options as it maps `path`.
    pub involves: Involved,
}

/// The other settings a rule involves ([`InvalidSetting::involves`]): field paths, outermost
/// first, in the order given. Held behind one pointer (an empty list allocates nothing), so
/// that the errors that carry an [`InvalidSetting`] stay small.
#[derive(Clone, Debug, Default, PartialEq)]
// A thin pointer on purpose: a `Vec` (three words) or a boxed slice (two) would make
// `sampo_core::Error` too large to return by value (clippy's `result_large_err`).
#[allow(clippy::box_collection)]
pub struct Involved(Option<Box<Vec<Vec<&'static str>>>>);

impl Involved {
    /// No other setting.
    pub fn none() -> Self {
        Self(None)
    }

    /// Adds the setting at `path` (outermost first).
    pub fn push(&mut self, path: Vec<&'static str>) {
        self.0.get_or_insert_default().push(path);
    }

    /// The paths, in the order given.
    pub fn iter(&self) -> impl Iterator<Item = &[&'static str]> {
        self.0
            .iter()
            .flat_map(|paths| paths.iter().map(Vec::as_slice))
    }

    /// How many settings.
    pub fn len(&self) -> usize {
        self.0.as_ref().map_or(0, |paths| paths.len())
    }

    /// Whether the rule involves no other setting.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Every path one level down, under `parent`.
    fn nest(&mut self, parent: &'static str) {
        for path in self.0.iter_mut().flat_map(|paths| paths.iter_mut()) {
            path.insert(0, parent);
        }
    }
}

impl InvalidSetting {
    /// `field = value` breaks `rule`.
    pub fn new(field: &'static str, value: impl Into<SettingValue>, rule: &'static str) -> Self {
        Self {
            path: vec![field],
            index: None,
            value: value.into(),
            rule,
            involves: Involved::none(),
        }
    }

    /// The same error with `other` (a field of the same settings) among the settings its rule
    /// involves.
    pub fn involving(mut self, other: &'static str) -> Self {
        self.involves.push(vec![other]);
        self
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
        self.involved_within(parent)
    }

    /// The involved settings one level down, the field itself left as it is: for a rule whose
    /// field belongs to one part and whose other settings to a nested part `parent` (the
    /// weighting's `alpha` and the optimizer's `samples` in
    /// [`RecedingHorizon::new`](crate::RecedingHorizon::new): `optimizer.samples`).
    pub fn involved_within(mut self, parent: &'static str) -> Self {
        self.involves.nest(parent);
        self
    }

    /// The involved settings as dotted fields (`optimizer.samples`), in the order given.
    pub fn involved_fields(&self) -> Vec<String> {
        self.involves.iter().map(|path| path.join(".")).collect()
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

    /// `Ok(count * factor)` when that many `f64` values can be held in one buffer (the product
    /// does not overflow and its bytes stay within `isize::MAX`, as `Vec` requires), else
    /// `field = count` breaks `text`, involving `other` (the setting `factor` comes from). A
    /// size that no machine can allocate is a typed error, never a wrapped product or a
    /// "capacity overflow" panic.
    pub fn value_count(
        field: &'static str,
        count: usize,
        other: &'static str,
        factor: usize,
        text: &'static str,
    ) -> Result<usize, InvalidSetting> {
        match count.checked_mul(factor) {
            Some(n) if n <= isize::MAX as usize / std::mem::size_of::<f64>() => Ok(n),
            _ => Err(InvalidSetting::new(field, count, text).involving(other)),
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
