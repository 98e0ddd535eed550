//! The vibration estimator in a control loop on the simulator, one run per paper condition:
//! when it first locks, its errors at t = 4.5 s, and how well it forecasts the base rate one
//! horizon (6 steps) ahead. `cargo run --release -p inertial-platform --example vibration_tracking`

use std::collections::VecDeque;
use std::f64::consts::TAU;

use inertial_platform::plant::{
    CONTROL_STEP_S, NoiseSettings, Plant, PlantParams, Simulator, VibrationCondition,
};
use inertial_platform::vibration::{
    HorizonForecast, VibrationEstimator, VibrationSettings, VibrationStatus,
};

const HORIZON: usize = 6;
const STEPS: usize = 700;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut estimator = VibrationEstimator::new(VibrationSettings::default())?;
    let mut forecast = HorizonForecast::new(HORIZON + 1);
    println!("condition      first Locked  f error   A error   rate forecast RMS / amplitude");
    for (amplitude, frequency) in [(8.0, 4.8), (6.0, 4.8), (5.0, 3.2), (10.0, 6.4)] {
        let condition = VibrationCondition::new(amplitude, frequency);
        let mut plant = Simulator::new(PlantParams::default(), condition, NoiseSettings::ON, 1)?;
        estimator.clear();
        let mut first_locked = None;
        let mut at_4_5 = None;
        // Forecasts waiting for the time they predict: (step index it targets, rate).
        let mut pending = VecDeque::with_capacity(HORIZON + 1);
        let (mut squared_error, mut count) = (0.0, 0usize);
        for k in 0..STEPS {
            // A real controller would apply its command here; the base gyro does not depend on it.
            let readings = plant.step(50.0)?;
            let t = CONTROL_STEP_S * (k + 1) as f64;
            estimator.push(readings.base_rate());
            let true_rate = plant.base_motion().at(t).rate.to_degrees();
            if pending.front().is_some_and(|&(target, _)| target == k) {
                let (_, rate) = pending.pop_front().ok_or("queue")?;
                squared_error += (rate - true_rate) * (rate - true_rate);
                count += 1;
            }
            let Ok(estimate) = estimator.estimate() else {
                continue; // fewer than min_window_len samples so far
            };
            if estimate.status == VibrationStatus::Locked {
                first_locked.get_or_insert(t);
            }
            if k + 1 == 225 {
                at_4_5 = Some(estimate);
            }
            if k + 1 >= 225 {
                estimate.forecast_into(&mut forecast);
                pending.push_back((k + HORIZON, forecast.rate_dps()[HORIZON]));
            }
        }
        let estimate = at_4_5.ok_or("run too short")?;
        let sf = plant.gyro_errors()[1].1;
        println!(
            "A {amplitude:>4} f {frequency}  {:>8.2} s   {:>8.1e}  {:>8.1e}  {:.2e} (scale factor {sf:+.4})",
            first_locked.ok_or("never locked")?,
            (estimate.frequency_hz - frequency) / frequency,
            (estimate.amplitude_deg - amplitude) / amplitude,
            (squared_error / count as f64).sqrt() / (TAU * frequency * amplitude),
        );
    }
    Ok(())
}
