//! Tests of the `inertial-platform` command (runs the built binary).

mod collect;
pub mod common;
mod config;
mod crash;
mod em_mpc;
mod errors;
mod experiments;
mod generalisation;
mod simulate;
mod simulate_faults;
mod tune_pid;
