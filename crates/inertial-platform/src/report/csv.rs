//! CSV writers. Numbers are written with Rust's shortest round-trip formatting, so files are
//! byte-for-byte reproducible and parse back to the same `f64`.

use std::io::{self, Write};

use crate::control::StepRecord;
use crate::experiments::Dataset;

/// Header of a trajectory file ([`write_trajectory`]).
pub const TRAJECTORY_HEADER: &str =
    "k,t_end_s,u_pwm,y_p_dps,y_b_dps,theta_deg,theta_base_deg,gyro_angle_deg";

/// Header of a dataset file ([`write_dataset`]).
pub const DATASET_HEADER: &str =
    "t_end_s,k,u_pwm,y_p_dps,y_b_dps,amplitude_deg,frequency_hz,seed,theta_deg,theta_base_deg";

fn optional(value: Option<f64>) -> String {
    value.map(|v| v.to_string()).unwrap_or_default()
}

/// One row per control step: the command of step `k`, the readings and angles at its end
/// (`t_end_s = 0.02 (k + 1)`); unknown values are empty fields (e.g. the gyro angle while the
/// bias is being calibrated).
///
/// # Errors
/// From the writer.
pub fn write_trajectory(out: &mut dyn Write, trajectory: &[StepRecord]) -> io::Result<()> {
    writeln!(out, "{TRAJECTORY_HEADER}")?;
    for r in trajectory {
        writeln!(
            out,
            "{},{},{},{},{},{},{},{}",
            r.k,
            r.t_s,
            r.u,
            r.y_p,
            r.y_b,
            optional(r.theta_deg),
            optional(r.theta_base_deg),
            optional(r.gyro_angle_deg),
        )?;
    }
    Ok(())
}

/// One row per control step of every run, runs in the dataset's order (condition, then seed).
///
/// # Errors
/// From the writer.
pub fn write_dataset(out: &mut dyn Write, dataset: &Dataset) -> io::Result<()> {
    writeln!(out, "{DATASET_HEADER}")?;
    for run in &dataset.runs {
        for r in &run.trajectory {
            writeln!(
                out,
                "{},{},{},{},{},{},{},{},{},{}",
                r.t_s,
                r.k,
                r.u,
                r.y_p,
                r.y_b,
                run.condition.amplitude_deg,
                run.condition.frequency_hz,
                run.seed,
                optional(r.theta_deg),
                optional(r.theta_base_deg),
            )?;
        }
    }
    Ok(())
}
