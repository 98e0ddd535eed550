//! Integration tests of `inertial-platform` (one binary; modules by topic).

mod inertial_platform {
    pub mod common;
    mod golden;
}
