//! The simulator and the PID reproduce the reference model's noise-free trajectories.

use inertial_platform::control::{Pid, PidGains, RunSettings, run_closed_loop};
use inertial_platform::plant::{NoiseSettings, Plant, PlantParams, Simulator, VibrationCondition};

const QUANTUM: f64 = 1.0 / 65.5;
const ANGLE_TOL_DEG: f64 = 1e-6;

struct Golden {
    condition: VibrationCondition,
    motor_on: bool,
    mean_abs_theta_deg: f64,
    rows: Vec<Row>,
}

#[derive(Debug, Clone, Copy)]
struct Row {
    k: usize,
    t_end_s: f64,
    u: f64,
    y_p: f64,
    y_b: f64,
    theta_deg: f64,
    omega_dps: f64,
    theta_base_deg: f64,
}

fn header_value(header: &str, key: &str) -> f64 {
    header
        .split_whitespace()
        .find_map(|kv| kv.strip_prefix(key).and_then(|v| v.strip_prefix('=')))
        .unwrap_or_else(|| panic!("header has no {key}"))
        .parse()
        .unwrap()
}

fn load(name: &str) -> Golden {
    let path = format!(
        "{}/tests/data/golden/{name}.csv",
        env!("CARGO_MANIFEST_DIR")
    );
    let text = std::fs::read_to_string(&path).unwrap();
    let mut lines = text.lines();
    let condition_line = lines.next().unwrap();
    let mean_line = lines.next().unwrap();
    assert_eq!(
        lines.next().unwrap(),
        "k,t_end_s,u_pwm,y_platform_dps,y_base_rel_dps,theta_deg,omega_dps,theta_base_deg"
    );
    assert!(condition_line.contains("noise=off sensor_errors=off"));
    let condition = VibrationCondition::new(
        header_value(condition_line, "A_deg"),
        header_value(condition_line, "f_hz"),
    )
    .with_phase(header_value(condition_line, "phase_rad"));
    let rows: Vec<Row> = lines
        .map(|line| {
            let v: Vec<f64> = line.split(',').map(|x| x.parse().unwrap()).collect();
            Row {
                k: v[0] as usize,
                t_end_s: v[1],
                u: v[2],
                y_p: v[3],
                y_b: v[4],
                theta_deg: v[5],
                omega_dps: v[6],
                theta_base_deg: v[7],
            }
        })
        .collect();
    assert_eq!(rows.len(), 700);
    Golden {
        condition,
        motor_on: header_value(condition_line, "motor_on") != 0.0,
        mean_abs_theta_deg: header_value(mean_line, "mean_abs_theta_deg_over_t_gt_5s"),
        rows,
    }
}

fn simulator(golden: &Golden) -> Simulator {
    let params = PlantParams {
        motor_on: golden.motor_on,
        ..PlantParams::default()
    };
    Simulator::new(params, golden.condition, NoiseSettings::OFF, 0).unwrap()
}

/// Compares one step (panics on a mismatch); returns |theta - golden| and the gyro
/// differences in quantisation steps.
fn compare(row: &Row, k: usize, u: f64, y_p: f64, y_b: f64, sim: &Simulator) -> (f64, f64) {
    let truth = sim.truth().unwrap();
    assert_eq!(row.k, k);
    assert!((row.t_end_s - 0.02 * (k + 1) as f64).abs() < 1e-12);
    assert!((row.u - u).abs() < 1e-9, "k={k}: u {u} vs golden {}", row.u);
    assert!(
        (truth.theta_deg - row.theta_deg).abs() <= ANGLE_TOL_DEG,
        "k={k}: theta {} vs golden {}",
        truth.theta_deg,
        row.theta_deg
    );
    assert!(
        (truth.theta_base_deg - row.theta_base_deg).abs() <= ANGLE_TOL_DEG,
        "k={k}: base angle {} vs golden {}",
        truth.theta_base_deg,
        row.theta_base_deg
    );
    assert!(
        (truth.omega_dps - row.omega_dps).abs() <= 1e-4 * (1.0 + row.omega_dps.abs()),
        "k={k}: omega {} vs golden {}",
        truth.omega_dps,
        row.omega_dps
    );
    assert!(
        (y_p - row.y_p).abs() <= QUANTUM * 1.000001,
        "k={k}: y_p {y_p} vs {}",
        row.y_p
    );
    assert!(
        (y_b - row.y_b).abs() <= QUANTUM * 1.000001,
        "k={k}: y_b {y_b} vs {}",
        row.y_b
    );
    let steps = ((y_p - row.y_p).abs().max((y_b - row.y_b).abs()) / QUANTUM).round();
    ((truth.theta_deg - row.theta_deg).abs(), steps)
}

/// Largest deviations over a file, printed for `--nocapture` runs.
#[derive(Default)]
struct Deviation {
    theta_deg: f64,
    gyro_steps: f64,
}

impl Deviation {
    fn add(&mut self, (theta, steps): (f64, f64)) {
        self.theta_deg = self.theta_deg.max(theta);
        self.gyro_steps = self.gyro_steps.max(steps);
    }

    fn report(&self, name: &str, mean: f64, golden: f64) {
        eprintln!(
            "{name}: max |theta - golden| = {:.2e} deg, max gyro difference = {} steps, \
             mean |theta| rel. error = {:.2e}",
            self.theta_deg,
            self.gyro_steps,
            (mean - golden).abs() / golden
        );
    }
}

fn assert_mean_matches(golden: &Golden, mean: f64) {
    let rel = (mean - golden.mean_abs_theta_deg).abs() / golden.mean_abs_theta_deg;
    assert!(
        rel <= 1e-6,
        "mean |theta| {mean} vs golden {} (rel {rel:e})",
        golden.mean_abs_theta_deg
    );
}

/// Mean |theta| over substeps ending in (5, 14] s, accumulated by hand from the truth slices.
fn open_loop(name: &str, pwm: impl Fn(usize) -> f64) {
    let golden = load(name);
    let mut sim = simulator(&golden);
    let (mut sum, mut count) = (0.0, 0);
    let mut deviation = Deviation::default();
    for row in &golden.rows {
        let k = sim.steps_taken();
        let u = pwm(k);
        let r = sim.step(u).unwrap();
        deviation.add(compare(row, k, u, r.y_p, r.y_b, &sim));
        if k >= 250 {
            let angles = sim.truth().unwrap().substep_angles_deg;
            sum += angles.iter().map(|a| a.abs()).sum::<f64>();
            count += angles.len();
        }
    }
    assert_eq!(count, 90_000);
    deviation.report(name, sum / count as f64, golden.mean_abs_theta_deg);
    assert_mean_matches(&golden, sum / count as f64);
}

#[test]
fn open_loop_pwm_sequence() {
    open_loop("open_loop_pwm_A8_f4.8", |k| {
        let t = 0.02 * k as f64;
        let s = (std::f64::consts::TAU * 0.7 * t).sin();
        50.0 + 4.0 * (std::f64::consts::TAU * 1.3 * t).sin()
            + 3.0 * if s >= 0.0 { 1.0 } else { -1.0 }
    });
}

#[test]
fn motor_off() {
    open_loop("motor_off_A6_f4.8", |_| 50.0);
}

fn closed_loop(name: &str, gains: PidGains) {
    let golden = load(name);
    let mut sim = simulator(&golden);
    let mut pid = Pid::with_gains(gains).unwrap();
    let run = run_closed_loop(&mut sim, &mut pid, &RunSettings::default()).unwrap();
    assert_eq!(run.trajectory.len(), 700);
    // Replay the trajectory's commands on a fresh simulator to compare the full state per row.
    let mut replay = simulator(&golden);
    let mut deviation = Deviation::default();
    for (row, rec) in golden.rows.iter().zip(&run.trajectory) {
        let r = replay.step(rec.u).unwrap();
        assert_eq!((r.y_p, r.y_b), (rec.y_p, rec.y_b));
        deviation.add(compare(row, rec.k, rec.u, rec.y_p, rec.y_b, &replay));
        assert_eq!(rec.theta_deg, Some(replay.truth().unwrap().theta_deg));
    }
    let mean = run.metrics.mean_abs_angle_deg.unwrap();
    deviation.report(name, mean, golden.mean_abs_theta_deg);
    assert_mean_matches(&golden, mean);
}

#[test]
fn pid_a6_f4_8() {
    closed_loop("pid_A6_f4.8", PidGains::default());
}

#[test]
fn pid_a5_f3_2() {
    closed_loop("pid_A5_f3.2", PidGains::default());
}

#[test]
fn pid_saturating_a8_f4_8() {
    let gains = PidGains {
        kp: 1.0,
        ki: 0.5,
        kd: 0.3,
    };
    closed_loop("pid_saturating_A8_f4.8", gains);
    // The file exercises the clamp: about 19% of the commands are at 40 or 60.
    let golden = load("pid_saturating_A8_f4.8");
    let saturated = golden
        .rows
        .iter()
        .filter(|r| r.u <= 40.0 || r.u >= 60.0)
        .count();
    assert!(saturated > 70, "{saturated}");
}
