//! The EM-MPC pipeline over the library API: collect identification data with the PID, identify
//! a model, and compare the EM-MPC with the PID at one condition (3 seeds, noise on).
//!
//! `cargo run --release -p inertial-platform --example em_mpc [-- paper|tuned [A f]]`. The
//! command-line equivalent is `inertial-platform collect`, `identify` and `simulate
//! --controller em-mpc` (README).

use inertial_platform::control::{
    EmMpc, EmMpcPreset, EmMpcSettings, Pid, PidGains, RunSettings, SafetyGuard, run_closed_loop,
};
use inertial_platform::experiments::{CollectSettings, collect};
use inertial_platform::identify::{IdentifySettings, LoadedDataset, identify};
use inertial_platform::plant::{NoiseSettings, PlantParams, Simulator, VibrationCondition};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let preset = match args.first().map(String::as_str) {
        Some("paper") => EmMpcPreset::Paper,
        _ => EmMpcPreset::Tuned,
    };
    let number =
        |i: usize, default: f64| args.get(i).and_then(|a| a.parse().ok()).unwrap_or(default);
    let condition = VibrationCondition::new(number(1, 8.0), number(2, 4.8));
    let gains = PidGains {
        kp: number(3, PidGains::default().kp),
        ki: number(4, PidGains::default().ki),
        kd: number(5, PidGains::default().kd),
    };

    let started = std::time::Instant::now();
    let dataset = collect(&CollectSettings::default(), &|| {})?;
    let dataset = LoadedDataset::from_dataset(&dataset);
    println!(
        "collected {} runs ({:.1} s)",
        dataset.runs.len(),
        started.elapsed().as_secs_f64()
    );
    let identified = identify(&[dataset], &IdentifySettings::default())?;
    let e = identified.record.held_out;
    println!(
        "identified in {:.1} s on {} rows; held out: 1-step {:.4} deg/s {:.5} deg, {}-step {:.4} deg/s {:.5} deg",
        identified.record.fit_time_s,
        identified.record.training_rows,
        e.one_step_rate_dps,
        e.one_step_angle_deg,
        e.horizon,
        e.horizon_rate_dps,
        e.horizon_angle_deg
    );
    let settings = EmMpcSettings {
        pid: gains,
        ..EmMpcSettings::preset(preset)
    };
    for seed in 1..=3 {
        let mut plant = Simulator::new(PlantParams::default(), condition, NoiseSettings::ON, seed)?;
        let mut pid = Pid::with_gains(gains)?;
        let pid_run = run_closed_loop(&mut plant, &mut pid, &RunSettings::default())?;
        let mut plant = Simulator::new(PlantParams::default(), condition, NoiseSettings::ON, seed)?;
        let mut mpc = SafetyGuard::new(EmMpc::new(
            identified.model.clone(),
            EmMpcSettings { seed, ..settings },
        )?);
        let run = run_closed_loop(&mut plant, &mut mpc, &RunSettings::default())?;
        let stats = mpc.inner().stats();
        println!(
            "seed {seed}: PID {:.4} deg, EM-MPC {:.4} deg (gyro-integrated {:.4}), MPC {:.0} % of steps, {:.2} ms per MPC step, {} numerical errors",
            pid_run.metrics.mean_abs_angle_deg.unwrap_or(f64::NAN),
            run.metrics.mean_abs_angle_deg.unwrap_or(f64::NAN),
            run.metrics.mean_abs_angle_gyro_deg,
            100.0 * stats.mpc_fraction(),
            1e3 * stats.mean_mpc_time_s(),
            stats.numerical_errors
        );
    }
    Ok(())
}
