//! Where a run's angle offset comes from (docs/inertial-platform.md, "Why some seeds are hard").
//!
//! Every controller regulates the gyro-integrated platform angle; the metric is the true one.
//! Their difference, the *offset* (true minus integrated), is split into four parts by
//! replaying the run's commands open loop on the same plant, condition and seed (the plant's
//! motion does not depend on the gyros, so the replay reproduces the run's true angles; this
//! is checked) and integrating the platform gyro's readings with a plain [`GyroIntegrator`]:
//!
//! - [`AngleOffset::calibration_deg`]: the bias calibration's error from the gyro's errors (the
//!   mean of the calibration readings minus the platform gyro's true bias over them, turn-on
//!   bias plus drift, minus the same mean without gyro errors) integrated from the end of the
//!   calibration;
//! - [`AngleOffset::sampling_deg`]: the offset of a replay with every gyro error off (no white
//!   noise, bias, scale factor or drift): what integrating one filtered, quantised rate reading
//!   per control step misses of the motion within the steps;
//! - [`AngleOffset::rest_deg`]: the remainder of the plain integration's offset (the white
//!   noise's angle random walk, the drift after the calibration, the scale factor and their
//!   interaction with the motion);
//! - [`AngleOffset::measurement_deg`]: the plain integration minus the run's own integrated
//!   angle: 0 unless the run's measurement rejected readings (not integrated, or bridged with
//!   a prediction; [`ReadingValidation`](crate::control::ReadingValidation)), which
//!   [`AngleOffset::measurement_steps`] counts.
//!
//! Each is a mean over the metric window's steps that have an integrated angle; the four sum
//! to [`AngleOffset::offset_deg`]. `simulate --angle-offset` prints them under the JSON key
//! `angle_offset`.
//!
//! ```
//! use inertial_platform::experiments::angle_offset::angle_offset;
//! use inertial_platform::experiments::simulate::{SimulateSettings, simulate};
//! use inertial_platform::plant::PlantSchedule;
//!
//! let mut settings = SimulateSettings::default(); // PID at (8 deg, 4.8 Hz), seed 1, noise on
//! settings.run.duration_s = 8.0;
//! settings.run.metric_window.end_s = 8.0;
//! let result = simulate(&settings)?;
//! let split = angle_offset(&settings, &PlantSchedule::default(), &result)?.expect("a window");
//! let sum = split.calibration_deg + split.sampling_deg + split.rest_deg + split.measurement_deg;
//! assert!((sum - split.offset_deg).abs() < 1e-12);
//! # Ok::<(), inertial_platform::Error>(())
//! ```

use serde::{Deserialize, Serialize};

use super::simulate::{SimulateResult, SimulateSettings};
use crate::error::{Result, check};
use crate::estimate::{GyroEstimate, GyroIntegrator};
use crate::plant::{
    CONTROL_STEP_S, NoiseSettings, Plant, PlantSchedule, ScheduledSimulator, Simulator,
};

/// How closely the replay must reproduce the run's recorded angles, deg.
const REPLAY_TOLERANCE_DEG: f64 = 1e-9;

/// The split of one run's angle offset (see the module docs); all angles in deg, means over
/// the metric window's steps with an integrated angle.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AngleOffset {
    /// Steps the means cover.
    pub window_steps: usize,
    /// Mean of the true minus the gyro-integrated platform angle.
    pub offset_deg: f64,
    /// The bias calibration's part: `bias_error_dps` times the time since the calibration's
    /// end, averaged.
    pub calibration_deg: f64,
    /// The rate sampling's part: the offset of the replay without any gyro error.
    pub sampling_deg: f64,
    /// The rest of the plain integration's offset (see the module docs).
    pub rest_deg: f64,
    /// The plain integration minus the run's integrated angle (readings the run's measurement
    /// did not integrate as read).
    pub measurement_deg: f64,
    /// Steps of the run at which its integrated angle moved otherwise than the plain
    /// integration of the reading (0 in a run whose measurement accepted every reading).
    pub measurement_steps: usize,
    /// The calibrated bias minus the platform gyro's true bias (turn-on bias plus drift) over
    /// the calibration readings, minus the same without gyro errors (the platform's own motion
    /// during the calibration, part of the sampling), deg/s; the integrated angle falls behind
    /// the true one by this much per second. 0 without calibration readings (the whole bias is
    /// then in `rest_deg`).
    pub bias_error_dps: f64,
    /// The offset at the window's first step (how much of it is there before the window).
    pub offset_at_window_start_deg: f64,
    /// The sampling part at the window's first step.
    pub sampling_at_window_start_deg: f64,
}

/// One replay: per step the true angle and the integrated one (`None` while calibrating), and
/// the calibration's bias error.
struct Replay {
    theta_deg: Vec<f64>,
    integrated_deg: Vec<Option<f64>>,
    bias_error_dps: f64,
}

/// The split of `result`'s offset (`result` from [`simulate`](super::simulate()) or
/// [`simulate_with_schedule`](super::simulate_with_schedule) with `settings` and `schedule`; an
/// empty schedule for a run without one). `None` when the run recorded no trajectory, its plant
/// reported no true angle, or no step of the metric window has an integrated angle.
///
/// # Errors
/// [`Error::InvalidSetting`](crate::Error::InvalidSetting) with field `trajectory` (the value
/// the first step that differs) when the replay does not reproduce the run's true angles (a
/// result of other settings); errors of the plant's construction and steps.
pub fn angle_offset(
    settings: &SimulateSettings,
    schedule: &PlantSchedule,
    result: &SimulateResult,
) -> Result<Option<AngleOffset>> {
    let trajectory = &result.run.trajectory;
    if trajectory.is_empty() || trajectory.iter().any(|r| r.theta_deg.is_none()) {
        return Ok(None);
    }
    let on = replay(settings, schedule, result, settings.noise)?;
    let off = replay(settings, schedule, result, NoiseSettings::OFF)?;
    if let Some(k) = trajectory.iter().enumerate().position(|(k, r)| {
        r.theta_deg
            .is_none_or(|t| (t - on.theta_deg[k]).abs() > REPLAY_TOLERANCE_DEG)
    }) {
        check::require(
            false,
            "trajectory",
            k as f64,
            "the replay on these settings does not reproduce the run's true angle at this step",
        )?;
    }
    // The run's integrated angle minus the plain integration, per step (None while either
    // calibrates).
    let measured: Vec<Option<f64>> = trajectory
        .iter()
        .zip(&on.integrated_deg)
        .map(|(r, plain)| Some(r.gyro_angle_deg? - (*plain)?))
        .collect();
    let measurement_steps = measured
        .iter()
        .zip(std::iter::once(&None).chain(&measured))
        .filter(|(now, before)| match (now, before) {
            (Some(a), Some(b)) => (a - b).abs() > REPLAY_TOLERANCE_DEG,
            (Some(a), None) => a.abs() > REPLAY_TOLERANCE_DEG,
            (None, Some(_)) => true,
            (None, None) => false,
        })
        .count();
    let window = settings.run.metric_window;
    let steps: Vec<usize> = (0..trajectory.len())
        .filter(|&k| window.contains_step(k) && measured[k].is_some())
        .collect();
    let Some(&first) = steps.first() else {
        return Ok(None);
    };
    let plain = |r: &Replay, k: usize| r.theta_deg[k] - r.integrated_deg[k].unwrap_or(0.0);
    let mean =
        |f: &dyn Fn(usize) -> f64| steps.iter().map(|&k| f(k)).sum::<f64>() / steps.len() as f64;
    let calibration_end_s =
        settings.run.measurement.gyro.calibration_samples as f64 * CONTROL_STEP_S;
    let plain_deg = mean(&|k| plain(&on, k));
    let measurement_deg = mean(&|k| -measured[k].unwrap_or(0.0));
    let sampling_deg = mean(&|k| plain(&off, k));
    // The calibration's error from the gyro's errors: the error-free replay's own (the
    // platform's motion during the calibration) is in the sampling part.
    let bias_error_dps = on.bias_error_dps - off.bias_error_dps;
    let calibration_deg =
        mean(&|k| bias_error_dps * (CONTROL_STEP_S * (k + 1) as f64 - calibration_end_s));
    Ok(Some(AngleOffset {
        window_steps: steps.len(),
        offset_deg: plain_deg + measurement_deg,
        calibration_deg,
        sampling_deg,
        rest_deg: plain_deg - sampling_deg - calibration_deg,
        measurement_deg,
        measurement_steps,
        bias_error_dps,
        offset_at_window_start_deg: plain(&on, first) - measured[first].unwrap_or(0.0),
        sampling_at_window_start_deg: plain(&off, first),
    }))
}

/// Replays the run's commands with `noise` (the plant as the run had it, with its schedule).
fn replay(
    settings: &SimulateSettings,
    schedule: &PlantSchedule,
    result: &SimulateResult,
    noise: NoiseSettings,
) -> Result<Replay> {
    // The condition as the run had it: a phase drawn from the seed is drawn again (passing the
    // drawn value explicitly is not bit-identical, and friction amplifies the difference).
    let sim = Simulator::new(settings.plant, settings.condition, noise, settings.seed)?;
    let mut plant = ScheduledSimulator::new(sim, schedule.clone())?;
    let gyro = settings.run.measurement.gyro;
    let mut integrator = GyroIntegrator::new(gyro)?;
    let trajectory = &result.run.trajectory;
    let mut out = Replay {
        theta_deg: Vec::with_capacity(trajectory.len()),
        integrated_deg: Vec::with_capacity(trajectory.len()),
        bias_error_dps: 0.0,
    };
    let mut true_bias_sum = 0.0;
    for (k, record) in trajectory.iter().enumerate() {
        let readings = plant.step(record.u)?;
        let (bias0, _, drift) = plant.simulator().gyro_errors()[0];
        let estimate = integrator.update(readings.y_p);
        if k < gyro.calibration_samples {
            true_bias_sum += bias0 + drift;
            if k + 1 == gyro.calibration_samples {
                out.bias_error_dps = integrator.bias_dps() - true_bias_sum / (k + 1) as f64;
            }
        }
        out.integrated_deg.push(match estimate {
            GyroEstimate::Calibrating => None,
            GyroEstimate::Tracking { angle_deg, .. } => Some(angle_deg),
        });
        out.theta_deg
            .push(plant.truth().map_or(f64::NAN, |t| t.theta_deg));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::StepRecord;
    use crate::experiments::simulate::{simulate, simulate_with_schedule};
    use crate::plant::PlantParams;

    fn short(seed: u64) -> SimulateSettings {
        let mut s = SimulateSettings {
            seed,
            ..SimulateSettings::default()
        };
        s.controller.gains.kp = 4.0;
        s.run.duration_s = 8.0;
        s.run.metric_window.end_s = 8.0;
        s
    }

    #[test]
    fn the_offset_is_the_runs_own_and_the_parts_add_up() {
        let settings = short(4);
        let result = simulate(&settings).unwrap();
        let split = angle_offset(&settings, &PlantSchedule::default(), &result)
            .unwrap()
            .unwrap();
        // The run's own offset, from its recorded angles alone.
        let window: Vec<&StepRecord> = result
            .run
            .trajectory
            .iter()
            .filter(|r| settings.run.metric_window.contains_step(r.k))
            .collect();
        let own = window
            .iter()
            .map(|r| r.theta_deg.unwrap() - r.gyro_angle_deg.unwrap())
            .sum::<f64>()
            / window.len() as f64;
        assert_eq!(split.window_steps, window.len());
        assert!((split.offset_deg - own).abs() < 1e-12, "{split:?} {own}");
        let sum =
            split.calibration_deg + split.sampling_deg + split.rest_deg + split.measurement_deg;
        assert!((sum - split.offset_deg).abs() < 1e-12);
        // With the noise on the calibration has an error, of the size 94 noisy readings leave.
        assert!(split.bias_error_dps != 0.0 && split.bias_error_dps.abs() < 0.03);
    }

    #[test]
    fn without_gyro_errors_the_offset_is_the_sampling_alone() {
        let mut settings = short(2);
        settings.noise = NoiseSettings::OFF;
        let result = simulate(&settings).unwrap();
        let split = angle_offset(&settings, &PlantSchedule::default(), &result)
            .unwrap()
            .unwrap();
        assert_eq!(split.bias_error_dps, 0.0);
        assert_eq!(split.calibration_deg, 0.0);
        assert_eq!((split.measurement_steps, split.measurement_deg), (0, 0.0));
        assert!(split.rest_deg.abs() < 1e-12, "{split:?}");
        assert!((split.sampling_deg - split.offset_deg).abs() < 1e-12);
        // The sampling error is not zero: the readings miss motion within the steps.
        assert!(split.sampling_deg.abs() > 1e-6, "{split:?}");
    }

    #[test]
    fn a_reading_the_measurement_did_not_integrate_is_its_part() {
        let mut settings = short(2);
        settings.noise = NoiseSettings::OFF;
        let mut result = simulate(&settings).unwrap();
        let clean = angle_offset(&settings, &PlantSchedule::default(), &result)
            .unwrap()
            .unwrap();
        // As if the measurement had held the angle at step 300 (6.02 s, in the window)
        // instead of integrating a reading of 1 deg/s: every later angle is 0.02 deg lower.
        for r in result.run.trajectory.iter_mut().filter(|r| r.k >= 300) {
            r.gyro_angle_deg = r.gyro_angle_deg.map(|a| a - 0.02);
        }
        let split = angle_offset(&settings, &PlantSchedule::default(), &result)
            .unwrap()
            .unwrap();
        assert_eq!(split.measurement_steps, 1);
        let later = (300..400)
            .filter(|&k| settings.run.metric_window.contains_step(k))
            .count();
        let expected = 0.02 * later as f64 / split.window_steps as f64;
        assert!(
            (split.measurement_deg - expected).abs() < 1e-12,
            "{split:?}"
        );
        assert!((split.offset_deg - clean.offset_deg - expected).abs() < 1e-12);
        assert_eq!(split.sampling_deg, clean.sampling_deg);
    }

    #[test]
    fn a_longer_calibration_is_replayed_and_the_bias_error_follows_it() {
        let mut settings = short(3);
        settings.run.measurement.gyro.calibration_samples = 50;
        let result = simulate(&settings).unwrap();
        let split = angle_offset(&settings, &PlantSchedule::default(), &result)
            .unwrap()
            .unwrap();
        assert!(split.bias_error_dps != 0.0);
    }

    #[test]
    fn a_scheduled_plant_change_is_replayed() {
        let settings = short(1);
        let schedule = PlantSchedule::friction_step(6.0, 1.5);
        let mut controller = settings.controller.build().unwrap();
        let result = simulate_with_schedule(&settings, &schedule, &mut *controller).unwrap();
        assert!(
            angle_offset(&settings, &schedule, &result)
                .unwrap()
                .is_some()
        );
        // Without the schedule the replay differs after the change: a typed error.
        let err = angle_offset(&settings, &PlantSchedule::default(), &result).unwrap_err();
        assert!(err.to_string().contains("trajectory"), "{err}");
    }

    #[test]
    fn a_result_of_other_settings_is_a_typed_error() {
        let settings = short(1);
        let result = simulate(&settings).unwrap();
        let other = SimulateSettings {
            plant: PlantParams {
                inertia: 1.0e-3,
                ..PlantParams::default()
            },
            ..settings
        };
        let err = angle_offset(&other, &PlantSchedule::default(), &result).unwrap_err();
        assert!(err.to_string().contains("trajectory"), "{err}");
        let seed = SimulateSettings {
            seed: 2,
            ..settings
        };
        assert!(angle_offset(&seed, &PlantSchedule::default(), &result).is_err());
    }

    #[test]
    fn no_window_step_with_an_integrated_angle_gives_none() {
        let mut settings = short(1);
        settings.run.duration_s = 1.0;
        settings.run.metric_window = crate::control::MetricWindow {
            start_s: 0.5,
            end_s: 1.0,
        };
        let result = simulate(&settings).unwrap();
        assert_eq!(
            angle_offset(&settings, &PlantSchedule::default(), &result).unwrap(),
            None
        );
    }
}
