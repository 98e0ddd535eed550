//! Integration tests of the vibration analysis (`inertial_platform::vibration`).
//!
//! The base-gyro test signals come from the simulator (`inertial_platform::plant`) and from
//! `signal.rs`, a generator written from the spec (checked against the golden reference
//! trajectories in `golden.rs`) that can also change the vibration mid-run; `record.rs` puts
//! both behind one interface.
//! Run with `--nocapture` to see the measured errors.

mod record;
mod signal;

mod accuracy;
mod errors;
mod golden;
mod gyro;
mod imputed;
mod properties;
mod transients;

/// The paper's conditions (A deg, f Hz) the accuracy targets are stated for.
pub const CONDITIONS: [(f64, f64); 4] = [(8.0, 4.8), (6.0, 4.8), (5.0, 3.2), (10.0, 6.4)];
/// Seeds per condition (each run also draws its own phase, bias and scale factor).
pub const SEEDS_PER_CONDITION: u64 = 6;

/// Distinct seed per (condition, run).
pub fn seed(condition: usize, run: u64) -> u64 {
    1000 * condition as u64 + run + 1
}
