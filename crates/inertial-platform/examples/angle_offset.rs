//! Where the gyro-integrated platform angle's offset comes from, in one run of `simulate --out`.
//!
//! The controllers regulate the gyro-integrated angle; the metric is the true one. Their
//! difference (true minus integrated, the offset) is split into three parts by replaying the
//! run's PWM commands open loop on the same plant and seed (the plant's motion does not depend
//! on the gyros, so the replay reproduces the run's true angles exactly; this is checked):
//!
//! - `sampling`: the offset of the replay with every gyro error off (no white noise, bias, scale
//!   factor or drift): what integrating one filtered, quantised rate sample per 20 ms control
//!   step misses of the platform's motion within the steps;
//! - `calibration`: the bias calibration's error (the mean of the calibration readings minus the
//!   platform gyro's true bias over them) integrated from the end of the calibration;
//! - `rest`: what remains (the white noise's angle random walk, the bias drift, the scale factor
//!   and their interaction with the motion).
//!
//! Each part is its mean over the metric window (5, 14] s (the steps that end in it), in deg;
//! the three add up to the offset's mean; the offset and its sampling part at the window's first
//! step show how much of them is there before the window. Printed as one JSON object per run
//! directory.
//!
//! `cargo run --release -p inertial-platform --example angle_offset -- [--config FILE] RUN_DIR...`
//! (`RUN_DIR` from `simulate --out RUN_DIR` with the noise on, the default; `--config` the same
//! config file as the run's, for its `[plant]`). `scripts/angle_offset_seeds.sh` runs it over
//! seeds and conditions.

use std::error::Error;
use std::path::Path;

use inertial_platform::estimate::{GyroEstimate, GyroIntegrator, GyroIntegratorSettings};
use inertial_platform::plant::{
    CONTROL_STEP_S, NoiseSettings, Plant, PlantParams, Simulator, VibrationCondition,
};

/// The metric window, s (exclusive start, inclusive end).
const WINDOW_S: (f64, f64) = (5.0, 14.0);

/// One replay: per step the true angle and the integrated one (0 during the calibration), and
/// the calibration's bias error.
struct Replay {
    theta_deg: Vec<f64>,
    integrated_deg: Vec<f64>,
    bias_error_dps: f64,
}

fn replay(
    params: PlantParams,
    condition: VibrationCondition,
    noise: NoiseSettings,
    seed: u64,
    pwm: &[f64],
) -> Result<Replay, Box<dyn Error>> {
    let settings = GyroIntegratorSettings::default();
    let mut plant = Simulator::new(params, condition, noise, seed)?;
    let mut integrator = GyroIntegrator::new(settings)?;
    let (mut true_bias_sum, mut bias_error_dps) = (0.0, 0.0);
    let mut out = Replay {
        theta_deg: Vec::with_capacity(pwm.len()),
        integrated_deg: Vec::with_capacity(pwm.len()),
        bias_error_dps: 0.0,
    };
    for (k, &u) in pwm.iter().enumerate() {
        let readings = plant.step(u)?;
        let (bias0, _, drift) = plant.gyro_errors()[0];
        if k < settings.calibration_samples {
            true_bias_sum += bias0 + drift;
        }
        let angle = match integrator.update(readings.y_p) {
            GyroEstimate::Calibrating => 0.0,
            GyroEstimate::Tracking { angle_deg, .. } => angle_deg,
        };
        if k + 1 == settings.calibration_samples {
            bias_error_dps = integrator.bias_dps() - true_bias_sum / (k + 1) as f64;
        }
        let truth = plant.truth().ok_or("the simulator reports no truth")?;
        out.theta_deg.push(truth.theta_deg);
        out.integrated_deg.push(angle);
    }
    out.bias_error_dps = bias_error_dps;
    Ok(out)
}

/// One row of a trajectory CSV: `u_pwm`, `theta_deg` and `gyro_angle_deg` (empty during the
/// calibration).
type Row = (f64, f64, Option<f64>);

/// The rows of a trajectory CSV.
fn read_trajectory(path: &Path) -> Result<Vec<Row>, Box<dyn Error>> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().ok_or("empty trajectory")?.split(',').collect();
    let column = |name: &str| {
        header
            .iter()
            .position(|h| *h == name)
            .ok_or(format!("{}: no column {name}", path.display()))
    };
    let (u, theta, gyro) = (
        column("u_pwm")?,
        column("theta_deg")?,
        column("gyro_angle_deg")?,
    );
    let mut rows = Vec::new();
    for line in lines {
        let fields: Vec<&str> = line.split(',').collect();
        let field = |i: usize| fields.get(i).copied().ok_or("short row");
        let gyro = field(gyro)?;
        rows.push((
            field(u)?.parse()?,
            field(theta)?.parse()?,
            if gyro.is_empty() {
                None
            } else {
                Some(gyro.parse()?)
            },
        ));
    }
    Ok(rows)
}

fn plant_params(config: Option<&str>) -> Result<PlantParams, Box<dyn Error>> {
    let Some(path) = config else {
        return Ok(PlantParams::default());
    };
    let text = std::fs::read_to_string(path).map_err(|e| format!("{path}: {e}"))?;
    let value: toml::Table = text.parse()?;
    let params: PlantParams = match value.get("plant") {
        Some(plant) => plant.clone().try_into()?,
        None => PlantParams::default(),
    };
    params.validate()?;
    Ok(params)
}

fn analyse(dir: &Path, params: PlantParams) -> Result<String, Box<dyn Error>> {
    let summary_path = dir.join("summary.json");
    let summary: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(&summary_path)
            .map_err(|e| format!("{}: {e}", summary_path.display()))?,
    )?;
    let number = |key: &str| {
        summary[key]
            .as_f64()
            .ok_or(format!("{}: summary.json has no {key}", dir.display()))
    };
    let (amplitude, frequency) = (number("amplitude_deg")?, number("frequency_hz")?);
    let seed = summary["seed"].as_u64().ok_or("summary.json has no seed")?;
    let rows = read_trajectory(&dir.join("trajectory.csv"))?;
    let pwm: Vec<f64> = rows.iter().map(|r| r.0).collect();
    let condition = VibrationCondition::new(amplitude, frequency);
    let on = replay(params, condition, NoiseSettings::ON, seed, &pwm)?;
    let off = replay(params, condition, NoiseSettings::OFF, seed, &pwm)?;
    // The replay must be the run: the same true and integrated angles (the CSV's precision).
    for (k, &(_, theta, gyro)) in rows.iter().enumerate() {
        let integrated_ok = gyro.is_none_or(|g| (g - on.integrated_deg[k]).abs() < 1e-9);
        if (theta - on.theta_deg[k]).abs() > 1e-9 || !integrated_ok {
            return Err(format!(
                "{}: step {k} does not replay (a run with the noise on, its default phase, this \
                 plant and the default calibration?)",
                dir.display()
            )
            .into());
        }
    }
    let window: Vec<usize> = (0..pwm.len())
        .filter(|&k| {
            let t = CONTROL_STEP_S * (k + 1) as f64;
            t > WINDOW_S.0 + 1e-9 && t <= WINDOW_S.1 + 1e-9
        })
        .collect();
    if window.is_empty() {
        return Err(format!("{}: no step in the window (5, 14] s", dir.display()).into());
    }
    let mean =
        |f: &dyn Fn(usize) -> f64| window.iter().map(|&k| f(k)).sum::<f64>() / window.len() as f64;
    let calibration_end_s =
        CONTROL_STEP_S * GyroIntegratorSettings::default().calibration_samples as f64;
    let offset = mean(&|k| on.theta_deg[k] - on.integrated_deg[k]);
    let sampling = mean(&|k| off.theta_deg[k] - off.integrated_deg[k]);
    // The integrated rate is y - bias_est = rate + (bias - bias_est): the angle gains
    // -bias_error per second, the offset +bias_error.
    let calibration =
        mean(&|k| on.bias_error_dps * (CONTROL_STEP_S * (k + 1) as f64 - calibration_end_s));
    Ok(serde_json::json!({
        "run": dir.display().to_string(),
        "amplitude_deg": amplitude,
        "frequency_hz": frequency,
        "seed": seed,
        "mean_abs_angle_deg": number("mean_abs_angle_deg")?,
        "mean_abs_angle_gyro_deg": number("mean_abs_angle_gyro_deg")?,
        "offset_deg": offset,
        "sampling_deg": sampling,
        "calibration_deg": calibration,
        "rest_deg": offset - sampling - calibration,
        "offset_at_window_start_deg": on.theta_deg[window[0]] - on.integrated_deg[window[0]],
        "sampling_at_window_start_deg": off.theta_deg[window[0]] - off.integrated_deg[window[0]],
        "bias_error_dps": on.bias_error_dps,
    })
    .to_string())
}

fn main() -> Result<(), Box<dyn Error>> {
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    let config = match args.iter().position(|a| a == "--config") {
        Some(i) if i + 1 < args.len() => {
            let path = args.remove(i + 1);
            args.remove(i);
            Some(path)
        }
        Some(_) => return Err("--config needs a file".into()),
        None => None,
    };
    if args.is_empty() {
        return Err("usage: angle_offset [--config FILE] RUN_DIR...".into());
    }
    let params = plant_params(config.as_deref())?;
    for dir in &args {
        println!("{}", analyse(Path::new(dir), params)?);
    }
    Ok(())
}
