//! inertial-platform
#![forbid(unsafe_code)]
