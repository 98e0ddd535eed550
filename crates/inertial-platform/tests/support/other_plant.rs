//! The other plant of the integration tests (and of `configs/other-plant.toml`, which
//! `tests/any_plant.rs` compares with it), shared by the test crates that include this file.

use inertial_platform::plant::PlantParams;

/// Lighter (2/3 of the inertia), a 1.5 times stiffer cable, twice the cogging torque.
pub fn other_plant() -> PlantParams {
    let default = PlantParams::default();
    PlantParams {
        inertia: default.inertia * 2.0 / 3.0,
        cable_stiffness: default.cable_stiffness * 1.5,
        cogging_torque: default.cogging_torque * 2.0,
        ..default
    }
}
