//! Counter-based random streams: one independent generator per
//! (seed, control step, iteration, sample index).
//!
//! Every sample draws its numbers from its own stream, so a sample gets the same numbers whichever
//! thread evaluates it and in whatever order: results are bit-identical for any thread count.
//!
//! # The generator
//! The stream key is hashed with the SplitMix64 finaliser into a 64-bit stream seed; the stream's
//! `i`-th output is the SplitMix64 output for the counter `seed + (i + 1) * gamma` (Steele, Lea
//! and Flood, 2014). Setting up a sample's stream costs one hash round (the part shared by an
//! iteration is hashed once per batch) and each draw about a
//! nanosecond, with no buffer to refill. A first version seeded a ChaCha8 generator per sample:
//! in a `perf record` profile of the paper-settings benchmark its key setup and 256-byte block
//! refill took ~21 % of a control step (~65 ns per sample), a budget the whole per-sample work
//! cannot spare at 50 samples x 5 iterations per step. SplitMix64 passes BigCrush and
//! is ample for Monte-Carlo sampling; nothing here is meant for cryptography. The streams are
//! portable (pure integer arithmetic), so results are the same on every platform.
//!
//! # Normal draws
//! [`SampleRng::standard_normal`] is a 256-layer ziggurat whose tables are committed source
//! (`ziggurat_tables.rs`, written by `scripts/ziggurat_tables.py` in 60-digit arithmetic and
//! checked by the unit tests), so they do not depend on a platform's `exp` or `ln`; only the rare
//! wedge and tail cases (about 1 % of draws) call them.

use rand::RngCore;

mod ziggurat_tables;

/// The generator every sample draws from: a SplitMix64 counter stream.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SampleRng {
    state: u64,
}

impl SampleRng {
    /// A stream starting from a 64-bit seed (use [`StreamKey::rng`] for the optimizer's
    /// streams).
    pub fn from_seed_u64(seed: u64) -> Self {
        Self { state: seed }
    }

    /// The next 64 random bits. The same as [`RngCore::next_u64`], without importing `rand`: a
    /// plugin can draw with these plain methods whatever `rand` version it depends on (or
    /// use [`sampo_core::rand`](crate::rand), the version this type implements `RngCore` for).
    #[inline(always)]
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(GOLDEN_GAMMA);
        mix(self.state)
    }

    /// A uniform draw in `[0, 1)` from the top 53 bits (every multiple of `2^-53`).
    #[inline]
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }
}

impl SampleRng {
    /// A standard normal draw: the ziggurat method (Marsaglia and Tsang, 2000) with 256 layers,
    /// exact up to the `f64` rounding of its tables (`scripts/ziggurat_tables.py`).
    ///
    /// One 64-bit output gives the layer (8 bits) and a uniform in `[-1, 1)` (52 bits); about
    /// 99 % of draws end in the rectangle test, the rest take the out-of-line wedge or tail path.
    /// The policies draw their samples with it: at 6 draws per sample it is a large share of the
    /// optimizer's work, and this form keeps the common path short and branch-light.
    #[inline(always)]
    pub fn standard_normal(&mut self) -> f64 {
        use ziggurat_tables::X;
        let bits = self.next_u64();
        let layer = (bits & 0xff) as usize;
        let x = signed_unit(bits) * X[layer];
        if x.abs() < X[layer + 1] {
            return x;
        }
        // The state goes by value so that the hot path keeps it in a register (a `&mut self`
        // call would pin it to memory for every draw).
        let (z, state) = Self::normal_outside_rectangle(self.state, layer, x);
        self.state = state;
        z
    }

    /// The rare paths of [`SampleRng::standard_normal`]: the wedge test of `layer` for the
    /// candidate `x`, the tail of the base layer, or a new draw.
    #[cold]
    #[inline(never)]
    fn normal_outside_rectangle(state: u64, layer: usize, x: f64) -> (f64, u64) {
        let mut rng = Self { state };
        let z = rng.outside_rectangle(layer, x);
        (z, rng.state)
    }

    /// The body of [`SampleRng::normal_outside_rectangle`].
    fn outside_rectangle(&mut self, mut layer: usize, mut x: f64) -> f64 {
        use ziggurat_tables::{F, R, X};
        loop {
            if layer == 0 {
                // The tail beyond R (Marsaglia, 1964): exponential proposals, accepted with
                // probability exp(-t^2 / 2) relative to the normal tail.
                loop {
                    let t = -self.open_unit().ln() / R;
                    let e = -self.open_unit().ln();
                    if 2.0 * e >= t * t {
                        return if x < 0.0 { -(R + t) } else { R + t };
                    }
                }
            }
            // The wedge between the rectangle and the density.
            let height = F[layer + 1] + (F[layer] - F[layer + 1]) * self.open_unit();
            if height < (-0.5 * x * x).exp() {
                return x;
            }
            let bits = self.next_u64();
            layer = (bits & 0xff) as usize;
            x = signed_unit(bits) * X[layer];
            if x.abs() < X[layer + 1] {
                return x;
            }
        }
    }

    /// A uniform in the open interval (0, 1) from the top 53 bits.
    fn open_unit(&mut self) -> f64 {
        ((self.next_u64() >> 11) as f64 + 0.5) * (1.0 / (1u64 << 53) as f64)
    }
}

/// A uniform in `[-1, 1)` from the top 52 bits of `bits`: the exponent of `[2, 4)` and a
/// subtraction, no integer-to-float conversion.
#[inline(always)]
fn signed_unit(bits: u64) -> f64 {
    f64::from_bits((bits >> 12) | 0x4000_0000_0000_0000) - 3.0
}

impl RngCore for SampleRng {
    fn next_u32(&mut self) -> u32 {
        (SampleRng::next_u64(self) >> 32) as u32
    }

    fn next_u64(&mut self) -> u64 {
        SampleRng::next_u64(self)
    }

    fn fill_bytes(&mut self, dest: &mut [u8]) {
        for chunk in dest.chunks_mut(8) {
            let bytes = SampleRng::next_u64(self).to_le_bytes();
            chunk.copy_from_slice(&bytes[..chunk.len()]);
        }
    }
}

/// Identifies one random stream.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct StreamKey {
    /// The user's seed.
    pub seed: u64,
    /// Control step of the receding-horizon loop (0-based).
    pub control_step: u64,
    /// Optimizer iteration within the control step (0-based).
    pub iteration: u32,
    /// Sample index within the iteration (0-based).
    pub sample: u32,
}

impl StreamKey {
    /// The generator of this stream.
    pub fn rng(&self) -> SampleRng {
        SampleRng::from_seed_u64(self.stream_seed())
    }

    /// The 64-bit seed of this stream: the fields chained through the mixer, so that nearby keys
    /// give unrelated streams.
    pub fn stream_seed(&self) -> u64 {
        Self::sample_seed(self.iteration_base(), self.sample)
    }

    /// The part of the stream seed shared by all samples of one iteration (the optimizer hashes
    /// it once per batch instead of once per sample).
    pub fn iteration_base(&self) -> u64 {
        let mut h = splitmix64(self.seed ^ 0x5EED_5A4D_0000_0001);
        h = splitmix64(h ^ self.control_step);
        h ^ (u64::from(self.iteration) << 32)
    }

    /// The stream seed of `sample` from its [`StreamKey::iteration_base`].
    pub fn sample_seed(iteration_base: u64, sample: u32) -> u64 {
        splitmix64(iteration_base ^ u64::from(sample))
    }
}

const GOLDEN_GAMMA: u64 = 0x9E37_79B9_7F4A_7C15;

/// One SplitMix64 step: advance by the golden gamma and mix.
pub fn splitmix64(x: u64) -> u64 {
    mix(x.wrapping_add(GOLDEN_GAMMA))
}

fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

#[cfg(test)]
mod tests {
    use super::ziggurat_tables::{F, R, V, X};
    use super::*;

    fn density(x: f64) -> f64 {
        (-0.5 * x * x).exp()
    }

    #[test]
    fn ziggurat_layers_have_equal_areas() {
        assert_eq!((X[1], X[256], F[256]), (R, 0.0, 1.0));
        assert!((X[0] * density(R) - V).abs() < 1e-15, "base strip");
        for i in 1..256 {
            assert!(X[i + 1] < X[i], "edges decrease at {i}");
            assert!((F[i] - density(X[i])).abs() < 1e-15, "f at {i}");
            let area = X[i] * (F[i + 1] - F[i]);
            assert!((area - V).abs() < 1e-14, "layer {i}: area {area}, V {V}");
        }
    }

    #[test]
    fn standard_normal_moments_and_tails() {
        let n = 400_000;
        let (mut sum, mut sum2, mut sum4) = (0.0, 0.0, 0.0);
        let (mut inside_one, mut beyond_r, mut beyond_two) = (0usize, 0usize, 0usize);
        let mut positive = 0usize;
        for sample in 0..n {
            let mut rng = StreamKey {
                seed: 11,
                control_step: 3,
                iteration: 1,
                sample,
            }
            .rng();
            let z = rng.standard_normal();
            assert!(z.is_finite());
            sum += z;
            sum2 += z * z;
            sum4 += z * z * z * z;
            inside_one += usize::from(z.abs() < 1.0);
            beyond_two += usize::from(z.abs() > 2.0);
            beyond_r += usize::from(z.abs() > R);
            positive += usize::from(z > 0.0);
        }
        let nf = n as f64;
        let frac = |count: usize| count as f64 / nf;
        // Standard errors: mean 0.0016, variance 0.0022, kurtosis ~0.01; 5 sigma tolerances.
        assert!((sum / nf).abs() < 0.008, "mean {}", sum / nf);
        assert!((sum2 / nf - 1.0).abs() < 0.012, "variance {}", sum2 / nf);
        assert!(
            (sum4 / nf - 3.0).abs() < 0.06,
            "fourth moment {}",
            sum4 / nf
        );
        // P(|Z| < 1) = 0.682689, P(|Z| > 2) = 0.045500, P(|Z| > R) = 2.5807e-4.
        assert!((frac(inside_one) - 0.682_689).abs() < 0.004);
        assert!((frac(beyond_two) - 0.045_500).abs() < 0.0017);
        assert!(
            (frac(beyond_r) - 2.5807e-4).abs() < 1.3e-4,
            "tail {}",
            frac(beyond_r)
        );
        assert!((frac(positive) - 0.5).abs() < 0.004);
    }
}
