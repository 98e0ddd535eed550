//! Tests of the `inertial-platform` command (runs the built binary).

mod collect;
pub mod common;
mod config;
mod crash;
mod crash_sets;
mod em_mpc;
mod errors;
mod experiments;
mod generalisation;
mod help;
mod simulate;
mod simulate_faults;
mod special_files;
mod threads;
mod training_data;
mod tune_pid;
mod unwritable;
