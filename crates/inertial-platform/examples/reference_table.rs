//! Mean |theta| (deg, substeps ending in (5, 14] s) for PWM held at 50 and the default PID at
//! the three reference conditions, 3 seeds each, noise and sensor errors on:
//! `cargo run --release -p inertial-platform --example reference_table`.
//!
//! Compare with the table "Reference figures from the reference model" in the design notes;
//! the seeds differ from the reference's (another generator), so agreement is statistical.

use inertial_platform::control::{Controller, Hold, Pid, RunSettings, run_closed_loop};
use inertial_platform::plant::{NoiseSettings, PlantParams, Simulator, VibrationCondition};

const SEEDS: [u64; 3] = [1, 2, 3];
const CONDITIONS: [(f64, f64); 3] = [(8.0, 4.8), (6.0, 4.8), (5.0, 3.2)];

fn main() -> Result<(), inertial_platform::Error> {
    let settings = RunSettings {
        record_trajectory: false,
        ..RunSettings::default()
    };
    println!("controller | (A, f) | mean |theta| over seeds | per seed | mean |gyro angle|");
    println!("---|---|---|---|---");
    let controllers: [(&str, Box<dyn Controller>); 2] = [
        ("PWM held at 50", Box::new(Hold::default())),
        ("PID (0.5, 1.0, 0.18)", Box::new(Pid::default())),
    ];
    for (label, mut controller) in controllers {
        for (amplitude, frequency) in CONDITIONS {
            let mut per_seed = Vec::new();
            let mut gyro = 0.0;
            for seed in SEEDS {
                let condition = VibrationCondition::new(amplitude, frequency);
                let mut plant =
                    Simulator::new(PlantParams::default(), condition, NoiseSettings::ON, seed)?;
                let run = run_closed_loop(&mut plant, &mut controller, &settings)?;
                per_seed.push(run.metrics.mean_abs_angle_deg.unwrap_or(f64::NAN));
                gyro += run.metrics.mean_abs_angle_gyro_deg / SEEDS.len() as f64;
            }
            let mean = per_seed.iter().sum::<f64>() / per_seed.len() as f64;
            let seeds: Vec<String> = per_seed.iter().map(|m| format!("{m:.3}")).collect();
            println!(
                "{label} | ({amplitude}, {frequency}) | {mean:.3} | {} | {gyro:.3}",
                seeds.join(", ")
            );
        }
    }
    Ok(())
}
