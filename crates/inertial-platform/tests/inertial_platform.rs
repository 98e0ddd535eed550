//! Integration tests of `inertial-platform` (one binary; modules by topic).

mod inertial_platform {
    // The command line's tests run the binary, which needs both features.
    #[cfg(all(feature = "cli", feature = "plots"))]
    mod cli;
    pub mod common;
    mod controllers;
    mod fallback;
    mod golden;
    mod library_user;
    mod measurement;
    mod noise;
    mod outside_loop;
    mod params;
    mod reference;
    // `reproduce` writes figures, which need the plots.
    #[cfg(feature = "plots")]
    mod reproduce;
    mod vibration;
}
