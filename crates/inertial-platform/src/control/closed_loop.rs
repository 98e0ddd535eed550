//! Running a controller against a plant and scoring the result.

use std::time::Instant;

use super::{
    CommandSource, Controller, FallbackCounts, Fault, MeasurementPipeline, MeasurementSettings,
    ReadingFault,
};
use crate::error::{Result, check};
use crate::estimate::GyroEstimate;
use crate::plant::{CONTROL_STEP_S, PWM_MAX, PWM_MIN, Plant, SUBSTEP_S};

/// Longest accepted run, s (one hour, 180,000 control steps): bounds the memory of a recorded
/// trajectory (at most 96 bytes a [`StepRecord`], about 17 MB) and of the step-time samples.
pub const MAX_DURATION_S: f64 = 3600.0;

/// The time window the metrics cover: substeps (and control steps) whose end time lies in
/// `(start_s, end_s]`. Both ends are rounded to the nearest substep (0.1 ms).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MetricWindow {
    /// Start (exclusive), s. Default 5.
    pub start_s: f64,
    /// End (inclusive), s. Default 14.
    pub end_s: f64,
}

impl Default for MetricWindow {
    fn default() -> Self {
        Self {
            start_s: 5.0,
            end_s: 14.0,
        }
    }
}

impl MetricWindow {
    /// Checks: both finite, `start_s >= 0`, `end_s > start_s`.
    ///
    /// # Errors
    /// [`Error::InvalidSetting`](crate::Error::InvalidSetting) naming
    /// `metric_window.start_s` or `metric_window.end_s`.
    pub fn validate(&self) -> Result<()> {
        check::non_negative("metric_window.start_s", self.start_s)?;
        check::finite("metric_window.end_s", self.end_s)?;
        check::require(
            self.end_s > self.start_s,
            "metric_window.end_s",
            self.end_s,
            "must be > metric_window.start_s",
        )
    }

    /// Whether control step `k` (0-based; it ends at `0.02 (k + 1)` s) is in the window, as
    /// the run's metrics count it.
    pub fn contains_step(&self, k: usize) -> bool {
        let (lo, hi) = self.substep_bounds();
        let end = (k as u64 + 1) * crate::plant::SUBSTEPS as u64;
        end > lo && end <= hi
    }

    /// The window in substep-end indices: substep `n` (0-based since t = 0) ends at
    /// `(n + 1) * 0.1 ms` and counts when `lo < n + 1 <= hi`.
    fn substep_bounds(&self) -> (u64, u64) {
        (
            (self.start_s / SUBSTEP_S).round() as u64,
            (self.end_s / SUBSTEP_S).round() as u64,
        )
    }
}

/// Settings of [`run_closed_loop`].
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RunSettings {
    /// Length of the run, s (rounded to whole control steps), in [0.02, [`MAX_DURATION_S`] =
    /// 3600]. Default 14.
    pub duration_s: f64,
    /// Where the metrics are taken. Default [`MetricWindow::default`] = (5, 14] s.
    pub metric_window: MetricWindow,
    /// How the loop turns readings into the [`Measurement`](super::Measurement) every
    /// controller receives: the gyro calibration and integration (also behind
    /// `mean_abs_angle_gyro_deg`) and the vibration estimator. Default
    /// [`MeasurementSettings::default`] (bias from steps 0..93).
    pub measurement: MeasurementSettings,
    /// Keep one [`StepRecord`] per step. Default `true`.
    pub record_trajectory: bool,
}

impl Default for RunSettings {
    fn default() -> Self {
        Self {
            duration_s: 14.0,
            metric_window: MetricWindow::default(),
            measurement: MeasurementSettings::default(),
            record_trajectory: true,
        }
    }
}

impl RunSettings {
    /// Checks: `duration_s` finite, at least one control step and at most
    /// [`MAX_DURATION_S`], a valid window that holds at least one control step end of the run,
    /// valid measurement settings.
    ///
    /// # Errors
    /// [`Error::InvalidSetting`](crate::Error::InvalidSetting) naming the field.
    pub fn validate(&self) -> Result<()> {
        check::finite("duration_s", self.duration_s)?;
        check::require(
            self.steps() >= 1,
            "duration_s",
            self.duration_s,
            "must be at least one control step (0.02 s)",
        )?;
        check::require(
            self.duration_s <= MAX_DURATION_S,
            "duration_s",
            self.duration_s,
            "must be <= 3600 s",
        )?;
        self.metric_window.validate()?;
        check::require(
            self.metric_window.start_s < self.steps() as f64 * CONTROL_STEP_S,
            "metric_window.start_s",
            self.metric_window.start_s,
            "must be before the end of the run",
        )?;
        check::require(
            self.window_steps() >= 1,
            "metric_window.start_s",
            self.metric_window.start_s,
            "must leave at least one control step end in the window (after rounding to 0.1 ms)",
        )?;
        self.measurement.validate()
    }

    /// Number of control steps whose end lies in the metric window (and in the run).
    pub fn window_steps(&self) -> usize {
        let (lo, hi) = self.metric_window.substep_bounds();
        let per_step = crate::plant::SUBSTEPS as u64;
        let run_end = self.steps() as u64 * per_step;
        // Step `k` ends at substep `(k + 1) * per_step`; count those in `(lo, min(hi, end)]`.
        let last = hi.min(run_end) / per_step;
        let first = lo / per_step;
        last.saturating_sub(first) as usize
    }

    /// Number of control steps of the run.
    pub fn steps(&self) -> usize {
        let steps = (self.duration_s / CONTROL_STEP_S).round();
        if steps.is_finite() && steps > 0.0 {
            steps as usize
        } else {
            0
        }
    }
}

/// One control step of a run.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct StepRecord {
    /// Step index `k`.
    pub k: usize,
    /// End time of the step `0.02 (k + 1)`, s: when the readings and the angle are taken.
    pub t_s: f64,
    /// The command applied during the step (clamped to [40, 60]).
    pub u: f64,
    /// Platform gyro reading at the end of the step, deg/s.
    pub y_p: f64,
    /// Relative gyro reading at the end of the step, deg/s.
    pub y_b: f64,
    /// True platform angle at the end of the step, deg (`None` if the plant does not know it).
    pub theta_deg: Option<f64>,
    /// Base angle at the end of the step, deg (`None` if the plant does not know it).
    pub theta_base_deg: Option<f64>,
    /// Gyro-integrated platform angle, deg (`None` while calibrating).
    pub gyro_angle_deg: Option<f64>,
    /// Which controller made `u` ([`ControlOutput::source`](super::ControlOutput::source)):
    /// the controller's own law (under a supervisor its primary, the EM-MPC's optimisation),
    /// a supervisor's fallback (the PID), or a hold of the last safe command.
    pub command_source: CommandSource,
    /// Why `u` is a held command: the fault the controller reported
    /// ([`ControlOutput::fault`](super::ControlOutput::fault)); `None` for a command it
    /// decided.
    pub hold_fault: Option<Fault>,
    /// The first bad one of this step's readings `y_p`, `y_b` (the platform gyro's before
    /// the base gyro's; [`Measurement::reading_fault`](super::Measurement::reading_fault)),
    /// `None` when both passed the measurement's validation. The command these readings
    /// affect is the next step's.
    pub reading_fault: Option<ReadingFault>,
}

/// Scores of one run; everything except the step times is taken over the metric window.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct RunMetrics {
    /// Mean |true angle| over the window's substeps, deg (`None` if the plant does not know it).
    pub mean_abs_angle_deg: Option<f64>,
    /// Largest |true angle| over the window's substeps, deg (`None` if the plant does not know
    /// it); a quick instability check.
    pub max_abs_angle_deg: Option<f64>,
    /// Mean |gyro-integrated angle| over the window's steps, deg.
    pub mean_abs_angle_gyro_deg: f64,
    /// Smallest command in the window.
    pub pwm_min: f64,
    /// Largest command in the window.
    pub pwm_max: f64,
    /// Fraction of the window's commands at 40 or 60.
    pub saturated_fraction: f64,
    /// Median time of one controller call, microseconds (`None` for a one-step run).
    pub step_time_us_median: Option<f64>,
    /// 99th percentile (nearest rank) of the controller call time, microseconds.
    pub step_time_us_p99: Option<f64>,
    /// Control steps in the window.
    pub window_steps: usize,
    /// Faults the controller reported over the run.
    pub faults: usize,
    /// What a supervising [`Fallback`](super::Fallback) counted over the run (`None` for an
    /// unsupervised controller).
    pub fallback: Option<FallbackCounts>,
}

/// The result of [`run_closed_loop`].
#[derive(Debug, Clone, PartialEq)]
pub struct RunOutput {
    /// One record per step (empty unless `record_trajectory`).
    pub trajectory: Vec<StepRecord>,
    /// The scores.
    pub metrics: RunMetrics,
}

/// Runs `controller` against `plant` for `settings.duration_s`.
///
/// The controller is reset first; the plant is used as it is (reset it for a fresh run). Step
/// 0 applies [`Controller::first_command`], step `k >= 1` the output of
/// [`Controller::control`] on the [`Measurement`](super::Measurement) a
/// [`MeasurementPipeline`] makes, once per step, from the readings of step `k - 1` (with what
/// [`Controller::needs`] asks for). The step time is that of the measurement and the control
/// call together, measured with [`Instant`]. Commands are clamped to [40, 60] before they
/// reach the plant (an infinite one to 40 or 60; wrap a controller of your own in a
/// [`SafetyGuard`](super::SafetyGuard) to hold its last safe command instead).
///
/// # Errors
/// From [`RunSettings::validate`] and from [`Plant::step`]: a NaN command (a controller of
/// your own; the shipped ones never return one) stops the run with
/// [`Error::NonFiniteCommand`](crate::Error::NonFiniteCommand), a diverging simulation with
/// [`Error::NonFiniteState`](crate::Error::NonFiniteState).
pub fn run_closed_loop<P, C>(
    plant: &mut P,
    controller: &mut C,
    settings: &RunSettings,
) -> Result<RunOutput>
where
    P: Plant + ?Sized,
    C: Controller + ?Sized,
{
    settings.validate()?;
    controller.reset();
    let steps = settings.steps();
    let (lo, hi) = settings.metric_window.substep_bounds();
    let measurement = settings.measurement.for_plant(plant);
    let mut pipeline = MeasurementPipeline::new(measurement, controller.needs())?;
    let mut trajectory = Vec::with_capacity(if settings.record_trajectory { steps } else { 0 });
    let mut step_times_us = Vec::with_capacity(steps.saturating_sub(1));

    let mut angle_sum = 0.0;
    let mut angle_count = 0_u64;
    let mut angle_max = 0.0_f64;
    let mut knows_truth = true;
    let mut gyro_sum = 0.0;
    let (mut pwm_min, mut pwm_max) = (f64::INFINITY, f64::NEG_INFINITY);
    let mut saturated = 0_usize;
    let mut window_steps = 0_usize;

    // The measurement of the readings that closed the previous step, and the time it took.
    let mut measured_us = None;
    for _ in 0..steps {
        let k = plant.steps_taken();
        let output = match measured_us {
            None => controller.first_command(),
            Some(measure_us) => {
                let started = Instant::now();
                let out = controller.control(pipeline.measurement());
                step_times_us.push(measure_us + started.elapsed().as_secs_f64() * 1e6);
                out
            }
        };
        let u = if output.pwm.is_nan() {
            output.pwm
        } else {
            output.pwm.clamp(PWM_MIN, PWM_MAX)
        };
        pipeline.note_command(u);
        let r = plant.step(u)?;
        let started = Instant::now();
        let measurement = pipeline.update_predicted(
            r,
            plant.sample_freshness(),
            k + 1,
            controller.predicted_platform_rate(),
        );
        measured_us = Some(started.elapsed().as_secs_f64() * 1e6);
        let reading_fault = measurement.reading_fault;
        let gyro_angle_deg = match measurement.platform {
            GyroEstimate::Calibrating => None,
            GyroEstimate::Tracking { angle_deg, .. } => Some(angle_deg),
        };

        let substeps_before = k as u64 * crate::plant::SUBSTEPS as u64;
        let truth = plant.truth();
        match truth {
            Some(truth) => {
                for (j, theta) in truth.substep_angles_deg.iter().enumerate() {
                    let end = substeps_before + j as u64 + 1;
                    if end > lo && end <= hi {
                        angle_sum += theta.abs();
                        angle_max = angle_max.max(theta.abs());
                        angle_count += 1;
                    }
                }
            }
            None => knows_truth = false,
        }
        if settings.metric_window.contains_step(k) {
            window_steps += 1;
            gyro_sum += gyro_angle_deg.unwrap_or(0.0).abs();
            pwm_min = pwm_min.min(u);
            pwm_max = pwm_max.max(u);
            if u <= PWM_MIN || u >= PWM_MAX {
                saturated += 1;
            }
        }
        if settings.record_trajectory {
            trajectory.push(StepRecord {
                k,
                t_s: (k + 1) as f64 * CONTROL_STEP_S,
                u,
                y_p: r.y_p,
                y_b: r.y_b,
                theta_deg: truth.map(|t| t.theta_deg),
                theta_base_deg: truth.map(|t| t.theta_base_deg),
                gyro_angle_deg,
                command_source: output.source,
                hold_fault: output.fault,
                reading_fault,
            });
        }
    }

    let (median, p99) = percentiles(&mut step_times_us);
    let per_window_step = |x: f64| {
        if window_steps > 0 {
            x / window_steps as f64
        } else {
            0.0
        }
    };
    let metrics = RunMetrics {
        mean_abs_angle_deg: (knows_truth && angle_count > 0)
            .then(|| angle_sum / angle_count as f64),
        max_abs_angle_deg: (knows_truth && angle_count > 0).then_some(angle_max),
        mean_abs_angle_gyro_deg: per_window_step(gyro_sum),
        pwm_min,
        pwm_max,
        saturated_fraction: per_window_step(saturated as f64),
        step_time_us_median: median,
        step_time_us_p99: p99,
        window_steps,
        faults: controller.fault_count(),
        fallback: controller.fallback_counts(),
    };
    Ok(RunOutput {
        trajectory,
        metrics,
    })
}

/// Median and 99th percentile (nearest rank) of `values`; sorts them in place.
fn percentiles(values: &mut [f64]) -> (Option<f64>, Option<f64>) {
    if values.is_empty() {
        return (None, None);
    }
    values.sort_by(f64::total_cmp);
    let n = values.len();
    let median = if n % 2 == 1 {
        values[n / 2]
    } else {
        0.5 * (values[n / 2 - 1] + values[n / 2])
    };
    let rank = ((0.99 * n as f64).ceil() as usize).clamp(1, n);
    (Some(median), Some(values[rank - 1]))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::Pid;
    use crate::plant::{NoiseSettings, PlantParams, Simulator, VibrationCondition};

    #[test]
    fn a_step_record_takes_at_most_the_bytes_the_duration_bound_is_stated_with() {
        assert!(std::mem::size_of::<StepRecord>() <= 96);
    }

    /// A PID run without faults: every record is the PID's own command, none held, no bad
    /// reading; the records serialise with the new fields by name.
    #[test]
    fn a_run_without_faults_records_the_controllers_own_commands_and_no_bad_reading() {
        let mut plant = Simulator::new(
            PlantParams::default(),
            VibrationCondition::new(8.0, 4.8),
            NoiseSettings::default(),
            1,
        )
        .unwrap();
        let settings = RunSettings {
            duration_s: 4.0,
            metric_window: MetricWindow {
                start_s: 2.0,
                end_s: 4.0,
            },
            ..RunSettings::default()
        };
        let run = run_closed_loop(&mut plant, &mut Pid::default(), &settings).unwrap();
        assert_eq!(run.trajectory.len(), 200);
        for r in &run.trajectory {
            assert_eq!(
                (r.command_source, r.hold_fault, r.reading_fault),
                (CommandSource::Primary, None, None),
                "step {}",
                r.k
            );
        }
        let json = serde_json::to_value(run.trajectory[150]).unwrap();
        assert_eq!(json["command_source"], "primary");
        assert!(json["hold_fault"].is_null() && json["reading_fault"].is_null());
    }
}
