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

use rand::RngCore;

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
}

impl RngCore for SampleRng {
    fn next_u32(&mut self) -> u32 {
        (self.next_u64() >> 32) as u32
    }

    fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(GOLDEN_GAMMA);
        mix(self.state)
    }

    fn fill_bytes(&mut self, dest: &mut [u8]) {
        for chunk in dest.chunks_mut(8) {
            let bytes = self.next_u64().to_le_bytes();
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
