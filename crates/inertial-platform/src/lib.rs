//! inertial-platform: the simulated single-axis inertial platform on a vibrating base, and the
//! pieces an MPC needs around it.
//!
//! - [`vibration`]: estimate the base vibration (frequency, amplitude, phase) from the base gyro
//!   and forecast the base angle and rate over the MPC horizon.
#![forbid(unsafe_code)]

pub mod vibration;
