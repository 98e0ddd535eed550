//! Helpers shared by the test modules.

use inertial_platform::plant::{NoiseSettings, PlantParams, Simulator, VibrationCondition};

/// The seed used where a test needs one fixed seed.
pub const SEED: u64 = 20_241_129;

/// A simulator with default parameters.
pub fn simulator(amplitude: f64, frequency: f64, noise: NoiseSettings, seed: u64) -> Simulator {
    Simulator::new(
        PlantParams::default(),
        VibrationCondition::new(amplitude, frequency),
        noise,
        seed,
    )
    .expect("valid settings")
}
