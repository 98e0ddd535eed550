//! The gyro signal chain: error model, 2nd-order Butterworth low-pass, quantisation, clipping.

use super::params::GyroParams;

/// Gyro sampling rate, Hz (one sample every 10 substeps).
pub const GYRO_RATE_HZ: f64 = 1000.0;

/// Coefficients of the bilinear 2nd-order Butterworth low-pass (direct form I).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ButterworthCoefficients {
    /// Numerator `c0, c1, c2`.
    pub numerator: [f64; 3],
    /// Denominator `a1, a2` (the leading 1 omitted).
    pub denominator: [f64; 2],
}

impl ButterworthCoefficients {
    /// The low-pass with cut-off `cutoff_hz` at sampling rate `sample_hz`, as in the spec:
    /// `K = tan(pi fc / fs)`, `norm = 1 / (1 + sqrt(2) K + K^2)`, `c0 = K^2 norm`,
    /// `c1 = 2 c0`, `c2 = c0`, `a1 = 2 (K^2 - 1) norm`, `a2 = (1 - sqrt(2) K + K^2) norm`.
    pub fn low_pass(cutoff_hz: f64, sample_hz: f64) -> Self {
        let k = (std::f64::consts::PI * cutoff_hz / sample_hz).tan();
        let sqrt2 = std::f64::consts::SQRT_2;
        let norm = 1.0 / (1.0 + sqrt2 * k + k * k);
        let c0 = k * k * norm;
        Self {
            numerator: [c0, 2.0 * c0, c0],
            denominator: [2.0 * (k * k - 1.0) * norm, (1.0 - sqrt2 * k + k * k) * norm],
        }
    }
}

/// One gyro: its drawn errors and its filter state.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub(crate) struct GyroChannel {
    /// Turn-on bias, deg/s.
    pub bias0: f64,
    /// Scale-factor error.
    pub scale_factor: f64,
    /// Current Gauss-Markov drift, deg/s.
    pub drift: f64,
    /// Filter inputs r[n-1], r[n-2].
    inputs: [f64; 2],
    /// Filter outputs y[n-1], y[n-2].
    outputs: [f64; 2],
}

impl GyroChannel {
    /// Takes one 1 kHz sample of `rate_dps` with white noise `noise` and returns the filtered
    /// value.
    #[inline]
    pub fn sample(&mut self, rate_dps: f64, noise: f64, c: &ButterworthCoefficients) -> f64 {
        let r = (1.0 + self.scale_factor) * rate_dps + self.bias0 + self.drift + noise;
        let y =
            c.numerator[0] * r + c.numerator[1] * self.inputs[0] + c.numerator[2] * self.inputs[1]
                - c.denominator[0] * self.outputs[0]
                - c.denominator[1] * self.outputs[1];
        self.inputs = [r, self.inputs[0]];
        self.outputs = [y, self.outputs[0]];
        y
    }

    /// The last filtered sample.
    #[inline]
    pub fn filtered(&self) -> f64 {
        self.outputs[0]
    }
}

/// Quantises `y` to the gyro's step (`q round(y / q)`, ties to even as numpy does) and clips it
/// to its range.
#[inline]
pub fn quantise(y: f64, gyro: &GyroParams) -> f64 {
    let q = gyro.quantum;
    (q * (y / q).round_ties_even()).clamp(-gyro.range, gyro.range)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn butterworth_has_unit_dc_gain_and_minus_3db_at_cutoff() {
        let c = ButterworthCoefficients::low_pass(42.0, 1000.0);
        let dc = c.numerator.iter().sum::<f64>() / (1.0 + c.denominator[0] + c.denominator[1]);
        assert!((dc - 1.0).abs() < 1e-12);
        // |H(e^{jw})| at the cut-off is 1/sqrt(2) for the bilinear design.
        let w = std::f64::consts::TAU * 42.0 / 1000.0;
        let z1 = num_complex(-w);
        let z2 = num_complex(-2.0 * w);
        let num = add(
            add((c.numerator[0], 0.0), scale(z1, c.numerator[1])),
            scale(z2, c.numerator[2]),
        );
        let den = add(
            add((1.0, 0.0), scale(z1, c.denominator[0])),
            scale(z2, c.denominator[1]),
        );
        let gain = (abs2(num) / abs2(den)).sqrt();
        assert!(
            (gain - std::f64::consts::FRAC_1_SQRT_2).abs() < 1e-9,
            "{gain}"
        );
    }

    fn num_complex(phase: f64) -> (f64, f64) {
        (phase.cos(), phase.sin())
    }
    fn scale(z: (f64, f64), s: f64) -> (f64, f64) {
        (z.0 * s, z.1 * s)
    }
    fn add(a: (f64, f64), b: (f64, f64)) -> (f64, f64) {
        (a.0 + b.0, a.1 + b.1)
    }
    fn abs2(z: (f64, f64)) -> f64 {
        z.0 * z.0 + z.1 * z.1
    }

    #[test]
    fn quantise_rounds_and_clips() {
        let g = GyroParams::default();
        assert_eq!(quantise(0.0, &g), 0.0);
        assert_eq!(quantise(0.6 / 65.5, &g), 1.0 / 65.5);
        assert_eq!(quantise(1e4, &g), 500.0);
        assert_eq!(quantise(-1e4, &g), -500.0);
    }
}
