//! Counter-based random streams: one independent generator per
//! (seed, control step, iteration, sample index).
//!
//! Every sample draws its numbers from its own stream, so a sample gets the same numbers whichever
//! thread evaluates it and in whatever order: results are bit-identical for any thread count.
//! The stream key is hashed with SplitMix64 into the 256-bit key of a ChaCha8 generator.

use rand::SeedableRng;

/// The generator every sample draws from.
pub type SampleRng = rand_chacha::ChaCha8Rng;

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
        SampleRng::from_seed(self.key_bytes())
    }

    /// The 32-byte ChaCha key of this stream.
    pub fn key_bytes(&self) -> [u8; 32] {
        // Chain the fields through the mixer so that nearby keys give unrelated streams.
        let mut h = splitmix64(self.seed ^ 0x5EED_5A4D_0000_0001);
        h = splitmix64(h ^ self.control_step);
        h = splitmix64(h ^ ((u64::from(self.iteration) << 32) | u64::from(self.sample)));
        let mut bytes = [0u8; 32];
        let mut state = h;
        for chunk in bytes.chunks_exact_mut(8) {
            state = state.wrapping_add(GOLDEN_GAMMA);
            chunk.copy_from_slice(&mix(state).to_le_bytes());
        }
        bytes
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
