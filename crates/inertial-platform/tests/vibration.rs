//! Test binary for the vibration analysis until it joins the crate's single test binary
//! (`tests/inertial_platform.rs`, as `mod vibration;` inside its `inertial_platform` module).

mod inertial_platform {
    mod vibration;
}
