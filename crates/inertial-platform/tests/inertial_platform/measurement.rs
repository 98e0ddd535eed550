//! The one measurement per step: what `run_closed_loop` hands every controller, and the row
//! convention of its forecast (row `j` is `j` steps after the readings; `sampo_core::Forecast`).

use super::common::{SEED, simulator};
use inertial_platform::control::{
    ControlOutput, Controller, Measurement, MeasurementNeeds, RunSettings, run_closed_loop,
};
use inertial_platform::estimate::GyroEstimate;
use inertial_platform::plant::{NoiseSettings, PWM_NEUTRAL};
use inertial_platform::vibration::BaseSignal;
use sampo_core::Forecast;

/// Holds 50 and keeps a copy of every measurement it receives.
struct Recorder {
    needs: MeasurementNeeds,
    seen: Vec<Measurement>,
}

impl Controller for Recorder {
    fn name(&self) -> &str {
        "recorder"
    }
    fn reset(&mut self) {
        self.seen.clear();
    }
    fn control(&mut self, measurement: &Measurement) -> ControlOutput {
        self.seen.push(measurement.clone());
        ControlOutput::ok(PWM_NEUTRAL)
    }
    fn needs(&self) -> MeasurementNeeds {
        self.needs
    }
    fn fault_count(&self) -> usize {
        0
    }
}

fn record(needs: MeasurementNeeds) -> (Vec<Measurement>, inertial_platform::control::RunOutput) {
    let mut plant = simulator(8.0, 4.8, NoiseSettings::ON, SEED);
    let mut recorder = Recorder {
        needs,
        seen: Vec::new(),
    };
    let run = run_closed_loop(&mut plant, &mut recorder, &RunSettings::default()).unwrap();
    (recorder.seen, run)
}

#[test]
fn the_loop_measures_once_per_step_what_the_controller_needs() {
    let (seen, run) = record(MeasurementNeeds::default());
    assert_eq!(seen.len(), run.trajectory.len() - 1);
    for (m, previous) in seen.iter().zip(&run.trajectory) {
        // Step k's measurement is made of the readings that closed step k - 1.
        assert_eq!(m.k, previous.k + 1);
        assert_eq!(
            (m.readings.y_p, m.readings.y_b),
            (previous.y_p, previous.y_b)
        );
        let angle = match m.platform {
            GyroEstimate::Calibrating => None,
            GyroEstimate::Tracking { angle_deg, .. } => Some(angle_deg),
        };
        assert_eq!(angle, previous.gyro_angle_deg, "k {}", m.k);
        // Not asked for: no vibration analysis, no forecast rows.
        assert!(m.vibration.is_none());
        assert_eq!(m.forecast().rows(), 0);
    }
    // The default calibration: the readings of steps 0..93, tracking from step 95 on.
    assert!(matches!(seen[93].platform, GyroEstimate::Calibrating));
    assert!(matches!(seen[94].platform, GyroEstimate::Tracking { .. }));
    assert!(matches!(seen[94].base, GyroEstimate::Tracking { .. }));
}

#[test]
fn forecast_row_j_is_j_steps_after_the_readings() {
    const ROWS: usize = 7;
    let needs = MeasurementNeeds {
        vibration: true,
        forecast_rows: ROWS,
    };
    let (seen, run) = record(needs);
    let dt = 0.02;
    let mut forecast = Forecast::zeros(ROWS, 1);
    let mut checked = 0;
    let (mut worst, mut worst_shifted) = (0.0_f64, 0.0_f64);
    for m in &seen {
        let Some(estimate) = m.locked_vibration() else {
            continue;
        };
        assert_eq!(m.forecast().rows(), ROWS);
        estimate
            .fill_exogenous(&mut forecast, &[BaseSignal::AngleDeg])
            .unwrap();
        for j in 0..ROWS {
            // Both forecasts follow the one convention ...
            let expected = estimate.angle_at(j as f64 * dt);
            assert_eq!(m.forecast().angle_deg()[j], expected);
            assert_eq!(forecast.row(j), [expected].as_slice());
            // ... which is the plant's: row j is the base angle j steps after the readings,
            // i.e. at the end of step k - 1 + j.
            if let Some(truth) = run.trajectory.get(m.k - 1 + j) {
                worst = worst.max((expected - truth.theta_base_deg.unwrap()).abs());
            }
            // The convention off by one (row j at the end of step k + j) is far worse.
            if let Some(truth) = run.trajectory.get(m.k + j) {
                worst_shifted = worst_shifted.max((expected - truth.theta_base_deg.unwrap()).abs());
            }
        }
        checked += 1;
    }
    assert!(checked > 400, "locked on {checked} steps only");
    // 8 deg amplitude: within 0.3 deg (gyro scale factor and noise, the first locked
    // windows), while one step at 4.8 Hz moves the base angle by up to 4.8 deg.
    assert!(worst < 0.3, "worst base-angle forecast error {worst} deg");
    assert!(worst_shifted > 10.0 * worst, "{worst_shifted} vs {worst}");
}
