//! The paper's application: a simulated single-axis inertially stabilised platform on a
//! vibrating base, its gyros, and the controllers that hold it level.
//!
//! - [`plant`]: the [`Plant`](plant::Plant) trait and the reference [`Simulator`](plant::Simulator)
//!   (LuGre friction, cable, unbalance, cogging, voltage-mode motor, command latency, 200 RK4
//!   substeps per 20 ms step, gyro model).
//! - [`estimate`]: gyro-bias calibration and integrated angles.
//! - [`control`]: the [`Controller`](control::Controller) trait, the
//!   [`MeasurementPipeline`](control::MeasurementPipeline) every controller reads through, the
//!   PID baseline, a constant command, the paper's [`EmMpc`](control::EmMpc) on a learned model
//!   with its compensation and supervisor, the [`SafetyGuard`](control::SafetyGuard), and
//!   [`run_closed_loop`](control::run_closed_loop).
//! - [`vibration`]: estimate the base vibration (frequency, amplitude, phase) from the base gyro
//!   and forecast the base angle and rate over the MPC horizon.
//! - [`identify`]: read `collect` datasets (or take runs you recorded,
//!   [`LoadedDataset::from_runs`](identify::LoadedDataset::from_runs)), fit a platform model
//!   (formulations `paper`, `narx-trees`, `hybrid`) and the paper's compensation, and read and
//!   write model directories (an EM-MPC from one: [`EmMpc::from_loaded`](control::EmMpc::from_loaded)).
//! - [`experiments`]: one closed-loop run, data collection with a seeded PWM excitation over
//!   conditions and seeds, the `tune-pid` gain search, the
//!   [`generalisation`](mod@experiments::generalisation) experiment, the sensor and controller
//!   [`faults`](mod@experiments::faults) experiment, and a run's
//!   [`diagnostics`](mod@experiments::diagnostics) and
//!   [`angle_offset`](mod@experiments::angle_offset).
//! - [`report`]: CSV, JSON and dataset-metadata writers and SVG/PNG plots, written atomically.
//! - `reproduce` (feature `plots`): every experiment of the paper from scratch in one report,
//!   as a job list that can be split into shards and merged.
//! - `cli`: the `inertial-platform` command (clap, TOML config, progress bars).
//!
//! Cargo features (both default): `cli` (the `cli` module and the binary) and `plots` (SVG/PNG
//! plots, `report::plot`). A library user who wants the simulator, controllers and analysis
//! alone takes `default-features = false` and compiles neither clap nor plotters. Errors flow
//! one way: the library's [`Error`] knows nothing of the command line.
//!
//! ```
//! use inertial_platform::control::{Pid, RunSettings, run_closed_loop};
//! use inertial_platform::plant::{NoiseSettings, PlantParams, Simulator, VibrationCondition};
//!
//! let condition = VibrationCondition::new(6.0, 4.8);
//! let mut plant = Simulator::new(PlantParams::default(), condition, NoiseSettings::ON, 7)?;
//! let mut pid = Pid::default();
//! let settings = RunSettings { duration_s: 6.0, ..RunSettings::default() };
//! let run = run_closed_loop(&mut plant, &mut pid, &settings)?;
//! let mean = run.metrics.mean_abs_angle_deg.unwrap();
//! assert!(mean > 0.0 && mean < 3.0);
//! # Ok::<(), inertial_platform::Error>(())
//! ```
#![forbid(unsafe_code)]

#[cfg(feature = "cli")]
pub mod cli;
pub mod control;
pub mod error;
pub mod estimate;
pub mod experiments;
pub mod identify;
pub mod plant;
pub mod report;
#[cfg(feature = "plots")]
pub mod reproduce;
pub mod vibration;

pub use error::{Error, Result};
