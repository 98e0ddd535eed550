//! Integration tests of `inertial-platform` (one binary; modules by topic).

mod inertial_platform {
    mod cli;
    pub mod common;
    mod controllers;
    mod golden;
    mod noise;
    mod params;
    mod reference;
    mod vibration;
}
