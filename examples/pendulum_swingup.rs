//! Swing-up of a torque-limited pendulum with sampo's sampling-based MPC, once with each
//! weighting (the paper's sigmoid-rank elites, uniform elites / CEM, exponential / MPPI).
//!
//! The torque limit (3 N m) is well below the static torque needed to lift the pendulum
//! (m g l = 9.81 N m), so the controller has to pump energy by swinging back and forth: a
//! non-trivial black-box problem that has nothing to do with the inertial platform.
//!
//! Settings differ from the paper's (N = 6, M_s = 50, M_I = 5, alpha = 0.4): a swing-up needs a
//! longer horizon (1.5 s) and more exploration than regulating the platform.
//!
//! Run with `cargo run --release --example pendulum_swingup`.

use std::f64::consts::PI;
use std::time::Duration;

use sampo::core::{
    BoxRate, ControllerSettings, Dynamics, Exponential, Forecast, FullGaussian, GaussianSettings,
    InputBounds, McEmSettings, Problem, QuadraticTracking, RecedingHorizon, SafetyNet,
    SigmoidRankElites, Status, UniformElites, Weighting,
};

/// Pendulum `theta'' = -(g / l) sin(theta) - b theta' + u / (m l^2)`, `theta = 0` hanging down,
/// integrated with 5 semi-implicit Euler substeps per control step.
struct Pendulum {
    dt: f64,
}

const GRAVITY_OVER_LENGTH: f64 = 9.81;
const DAMPING: f64 = 0.1;
const MAX_TORQUE: f64 = 3.0;
const HORIZON: usize = 30;
const STEPS: usize = 300;

impl Dynamics for Pendulum {
    /// `[theta, omega]`.
    type State = [f64; 2];

    fn control_dim(&self) -> usize {
        1
    }

    fn step(&self, x: &mut [f64; 2], u: &[f64], _k: usize, _forecast: &Forecast) {
        let h = self.dt / 5.0;
        for _ in 0..5 {
            let accel = -GRAVITY_OVER_LENGTH * x[0].sin() - DAMPING * x[1] + u[0];
            x[1] += h * accel;
            x[0] += h * x[1];
        }
    }
}

/// The output map: `(cos theta, sin theta, omega)`, with the upright target `(-1, 0, 0)`.
fn output(x: &[f64; 2], y: &mut [f64]) {
    y[0] = x[0].cos();
    y[1] = x[0].sin();
    y[2] = x[1];
}

struct Summary {
    upright_at: Option<f64>,
    final_angle_error: f64,
    max_torque: f64,
    mean_step: Duration,
    numerical_errors: usize,
}

fn run<W: Weighting>(weighting: W) -> Result<Summary, sampo::core::Error> {
    let dt = 0.05;
    let mut cost = QuadraticTracking::new(
        output,
        vec![10.0, 0.0, 0.0, 0.0, 10.0, 0.0, 0.0, 0.0, 0.1],
        vec![0.01],
        vec![0.0],
        HORIZON,
    )?;
    for row in cost.reference_mut().chunks_exact_mut(3) {
        row.copy_from_slice(&[-1.0, 0.0, 0.0]);
    }
    let bounds = InputBounds::uniform(1, -MAX_TORQUE, MAX_TORQUE)?;
    let problem = Problem {
        dynamics: Pendulum { dt },
        cost,
        constraint: BoxRate::new(bounds.clone()),
    };
    let policy = FullGaussian::new(GaussianSettings {
        horizon: HORIZON,
        initial_mean: vec![0.0],
        initial_variance: vec![9.0],
        min_variance: 1e-6,
    })?;
    let settings = ControllerSettings {
        optimizer: McEmSettings {
            samples: 200,
            iterations: 8,
            seed: 7,
            project_samples: true,
            ..McEmSettings::default()
        },
        ..ControllerSettings::default()
    };
    let mut controller = RecedingHorizon::new(
        problem,
        policy,
        weighting,
        SafetyNet::new(bounds, vec![0.0])?,
        settings,
    )?;

    let plant = Pendulum { dt };
    let mut x = [0.0, 0.0];
    let mut summary = Summary {
        upright_at: None,
        final_angle_error: 0.0,
        max_torque: 0.0,
        mean_step: Duration::ZERO,
        numerical_errors: 0,
    };
    let mut total = Duration::ZERO;
    for t in 0..STEPS {
        let report = controller.step(&x, &Forecast::none());
        let u = report.input[0];
        total += report.elapsed;
        summary.numerical_errors += usize::from(report.outcome.status == Status::NumericalError);
        summary.max_torque = summary.max_torque.max(u.abs());
        plant.step(&mut x, &[u], 0, &Forecast::none());
        let angle_error = angle_from_upright(x[0]);
        if angle_error < 0.1 {
            summary.upright_at.get_or_insert(t as f64 * dt);
        } else if angle_error > 0.5 {
            // Fell again: only a lasting upright position counts.
            summary.upright_at = None;
        }
    }
    summary.final_angle_error = angle_from_upright(x[0]);
    summary.mean_step = total / STEPS as u32;
    Ok(summary)
}

/// `|theta - pi|` wrapped into `[0, pi]`.
fn angle_from_upright(theta: f64) -> f64 {
    let wrapped = (theta - PI).rem_euclid(2.0 * PI);
    wrapped.min(2.0 * PI - wrapped)
}

fn main() -> Result<(), sampo::core::Error> {
    println!(
        "pendulum swing-up: |u| <= {MAX_TORQUE} N m, N = {HORIZON}, M_s = 200, M_I = 8, samples projected \
         into the box, elite fraction 0.1, lambda 0.5; {STEPS} steps of 0.05 s"
    );
    println!(
        "{:<26} {:>12} {:>16} {:>10} {:>12} {:>8}",
        "weighting", "upright at", "final |theta-pi|", "max |u|", "step time", "NaN"
    );
    let rows: Vec<(&str, Summary)> = vec![
        (
            "sigmoid-rank elites",
            run(SigmoidRankElites {
                alpha: 0.1,
                phi: 0.02,
            })?,
        ),
        ("uniform elites (CEM)", run(UniformElites { alpha: 0.1 })?),
        ("exponential (MPPI)", run(Exponential { lambda: 0.5 })?),
    ];
    for (name, s) in rows {
        let upright = s
            .upright_at
            .map_or("never".to_string(), |t| format!("{t:.2} s"));
        println!(
            "{:<26} {:>12} {:>16.4} {:>10.3} {:>9.0} us {:>8}",
            name,
            upright,
            s.final_angle_error,
            s.max_torque,
            s.mean_step.as_secs_f64() * 1e6,
            s.numerical_errors
        );
    }
    Ok(())
}
