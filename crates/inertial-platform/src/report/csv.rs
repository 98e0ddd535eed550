//! CSV writers. Numbers are written with Rust's shortest round-trip formatting, so files are
//! byte-for-byte reproducible and parse back to the same `f64`.

use std::io::{self, Write};

use crate::control::{Fault, InconsistentWith, StepRecord};
use crate::experiments::Dataset;

/// Header of a trajectory file ([`write_trajectory`]).
pub const TRAJECTORY_HEADER: &str = "k,t_end_s,u_pwm,y_p_dps,y_b_dps,theta_deg,theta_base_deg,\
     gyro_angle_deg,command_source,hold_fault,bad_reading_gyro,bad_reading_kind,\
     bad_reading_inconsistent_with";

/// Header of a dataset file ([`write_dataset`]).
pub const DATASET_HEADER: &str =
    "t_end_s,k,u_pwm,y_p_dps,y_b_dps,amplitude_deg,frequency_hz,seed,theta_deg,theta_base_deg";

fn optional(value: Option<f64>) -> String {
    value.map(|v| v.to_string()).unwrap_or_default()
}

/// One row per control step: the command of step `k`, the readings and angles at its end
/// (`t_end_s = 0.02 (k + 1)`); unknown values are empty fields (e.g. the gyro angle while the
/// bias is being calibrated). Then what happened
/// ([`StepRecord::command_source`], [`StepRecord::hold_fault`],
/// [`StepRecord::reading_fault`]): which controller made the command (`primary`, `fallback`,
/// `hold`), why it was held (`non-finite-reading`, `bad-reading`, `non-finite-output`,
/// `late-result`; empty when it was not), and the first bad reading of the step's two (its
/// gyro, `platform` or `base`, and kind, [`ReadingFaultKind::name`](crate::control::ReadingFaultKind::name); empty when both were
/// good) and, for an inconsistent one, the prediction it disagreed with
/// ([`InconsistentWith::name`](crate::control::InconsistentWith::name)), which the next step's
/// command is made from.
///
/// # Errors
/// From the writer.
pub fn write_trajectory(out: &mut dyn Write, trajectory: &[StepRecord]) -> io::Result<()> {
    writeln!(out, "{TRAJECTORY_HEADER}")?;
    for r in trajectory {
        writeln!(
            out,
            "{},{},{},{},{},{},{},{},{},{},{},{},{}",
            r.k,
            r.t_s,
            r.u,
            r.y_p,
            r.y_b,
            optional(r.theta_deg),
            optional(r.theta_base_deg),
            optional(r.gyro_angle_deg),
            r.command_source.name(),
            r.hold_fault.map_or("", Fault::name),
            r.reading_fault.map_or("", |f| f.gyro.name()),
            r.reading_fault.map_or("", |f| f.kind.name()),
            r.reading_fault
                .and_then(|f| f.inconsistent_with)
                .map_or("", InconsistentWith::name),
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::{CommandSource, InconsistentWith, ReadingFault, ReadingFaultKind};
    use crate::plant::Gyro;

    /// The columns before `command_source` are the file's first eight as they always were;
    /// the new ones follow, empty for what did not happen.
    #[test]
    fn a_trajectory_row_says_who_commanded_why_it_held_and_which_reading_was_bad() {
        let record = StepRecord {
            k: 7,
            t_s: 0.16,
            u: 47.5,
            y_p: -1.25,
            y_b: f64::NAN,
            theta_deg: Some(0.5),
            theta_base_deg: None,
            gyro_angle_deg: Some(0.25),
            command_source: CommandSource::Hold,
            hold_fault: Some(Fault::BadReading),
            reading_fault: Some(ReadingFault {
                gyro: Gyro::Base,
                kind: ReadingFaultKind::NonFinite,
                inconsistent_with: None,
            }),
        };
        let inconsistent = StepRecord {
            reading_fault: Some(ReadingFault {
                gyro: Gyro::Platform,
                kind: ReadingFaultKind::Inconsistent,
                inconsistent_with: Some(InconsistentWith::ModelFree),
            }),
            ..record
        };
        let good = StepRecord {
            command_source: CommandSource::Fallback,
            hold_fault: None,
            reading_fault: None,
            ..record
        };
        let mut out = Vec::new();
        write_trajectory(&mut out, &[record, inconsistent, good]).unwrap();
        let text = String::from_utf8(out).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(
            lines,
            [
                "k,t_end_s,u_pwm,y_p_dps,y_b_dps,theta_deg,theta_base_deg,gyro_angle_deg,\
                 command_source,hold_fault,bad_reading_gyro,bad_reading_kind,\
                 bad_reading_inconsistent_with",
                "7,0.16,47.5,-1.25,NaN,0.5,,0.25,hold,bad-reading,base,non-finite,",
                "7,0.16,47.5,-1.25,NaN,0.5,,0.25,hold,bad-reading,platform,inconsistent,model-free",
                "7,0.16,47.5,-1.25,NaN,0.5,,0.25,fallback,,,,",
            ]
        );
    }
}
