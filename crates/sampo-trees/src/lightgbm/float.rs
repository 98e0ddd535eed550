//! C's `%.17g` formatting of an f64, the way LightGBM writes thresholds and leaf values.

use std::fmt;

/// Displays an f64 like C's `printf("%.17g", x)`: 17 significant digits (so the text parses back
/// to the same bits), trailing zeros removed, exponent form below `1e-4` or from `1e17` on.
/// NaN and infinities print as `nan`, `inf`, `-inf`.
///
/// ```
/// use sampo_trees::lightgbm::G17;
/// assert_eq!(G17(0.1).to_string(), "0.10000000000000001");
/// assert_eq!(G17(-2.5).to_string(), "-2.5");
/// assert_eq!(G17(1e-35_f32 as f64).to_string(), "1.0000000180025095e-35");
/// assert_eq!(G17(1e20).to_string(), "1e+20");
/// ```
#[derive(Debug, Clone, Copy)]
pub struct G17(pub f64);

impl fmt::Display for G17 {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let x = self.0;
        if x.is_nan() {
            return f.write_str("nan");
        }
        if x.is_infinite() {
            return f.write_str(if x > 0.0 { "inf" } else { "-inf" });
        }
        if x == 0.0 {
            return f.write_str(if x.is_sign_negative() { "-0" } else { "0" });
        }
        // Rust's `{:.16e}` is exactly rounded like glibc's printf: `d.dddddddddddddddde<exp>`.
        let scientific = format!("{:.16e}", x.abs());
        let (mantissa, exponent) = scientific
            .split_once('e')
            .expect("`{:e}` output always has an exponent");
        let exponent: i32 = exponent.parse().expect("`{:e}` exponent is an integer");
        let digits: String = mantissa.chars().filter(|c| *c != '.').collect();
        if x < 0.0 {
            f.write_str("-")?;
        }
        if !(-4..17).contains(&exponent) {
            let fraction = digits[1..].trim_end_matches('0');
            f.write_str(&digits[..1])?;
            if !fraction.is_empty() {
                write!(f, ".{fraction}")?;
            }
            let sign = if exponent < 0 { '-' } else { '+' };
            write!(f, "e{sign}{:02}", exponent.unsigned_abs())
        } else if exponent >= 0 {
            let point = exponent as usize + 1;
            let fraction = digits[point..].trim_end_matches('0');
            f.write_str(&digits[..point])?;
            if !fraction.is_empty() {
                write!(f, ".{fraction}")?;
            }
            Ok(())
        } else {
            let zeros = (-exponent - 1) as usize;
            write!(f, "0.{}{}", "0".repeat(zeros), digits.trim_end_matches('0'))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::G17;

    #[test]
    fn matches_c_printf_on_boundary_cases() {
        let cases = [
            (1.0, "1"),
            (100.0, "100"),
            (0.0001, "0.0001"),
            (0.00001, "1.0000000000000001e-05"),
            (123456789012345678.0, "1.2345678901234568e+17"),
            (12345678901234567.0, "12345678901234568"),
            (-0.5, "-0.5"),
            (f64::MAX, "1.7976931348623157e+308"),
            (f64::MIN_POSITIVE, "2.2250738585072014e-308"),
            (5e-324, "4.9406564584124654e-324"),
            (-0.0, "-0"),
            // Exact ties at the 17th digit round half to even, as glibc does.
            // 5245 / 2^19 = 0.0100040435791015625 and 3 / 2^25 = 8.94069671630859375e-08.
            (5245.0 / 524_288.0, "0.010004043579101562"),
            (3.0 / 33_554_432.0, "8.9406967163085938e-08"),
            (f64::NEG_INFINITY, "-inf"),
        ];
        for (x, want) in cases {
            assert_eq!(G17(x).to_string(), want, "{x:e}");
        }
    }

    #[test]
    fn round_trips() {
        let mut x = 0.1_f64;
        for _ in 0..2000 {
            x = x * -1.7 + 0.3;
            if !x.is_finite() {
                x = 0.37;
            }
            let text = G17(x).to_string();
            assert_eq!(
                text.parse::<f64>().unwrap().to_bits(),
                x.to_bits(),
                "{text}"
            );
        }
    }
}
