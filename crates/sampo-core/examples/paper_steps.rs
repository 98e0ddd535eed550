//! Runs many control steps at the paper's settings (N = 6, M_I = 5, M_s = 50, n_u = 1) on a
//! trivial dynamics, the same problem as the `control_step/paper` benchmark, for profilers and
//! load-independent counts:
//!
//! ```sh
//! cargo build --release -p sampo-core --example paper_steps
//! valgrind --tool=callgrind target/release/examples/paper_steps 1000   # instructions
//! perf stat -e task-clock target/release/examples/paper_steps 20000    # CPU time
//! ```
//!
//! The argument is the number of control steps (default 20000).

use sampo_core::{
    BoxRate, ControllerSettings, Dynamics, Forecast, FullGaussian, GaussianSettings, InputBounds,
    Problem, QuadraticTracking, RecedingHorizon, SafetyNet, SigmoidRankElites,
};

/// `x_{k+1} = 0.9 x_k + 0.1 u_k`.
struct Trivial;

impl Dynamics for Trivial {
    type State = f64;
    fn control_dim(&self) -> usize {
        1
    }
    fn step(&self, x: &mut f64, u: &[f64], _k: usize, _w: &Forecast) {
        *x = 0.9 * *x + 0.1 * u[0];
    }
}

fn main() -> Result<(), sampo_core::Error> {
    let steps: usize = match std::env::args().nth(1) {
        Some(arg) => arg.parse().unwrap_or_else(|_| {
            eprintln!("usage: paper_steps [STEPS]");
            std::process::exit(2)
        }),
        None => 20_000,
    };
    let horizon = 6;
    let cost = QuadraticTracking::new(
        |x: &f64, y: &mut [f64]| y[0] = *x,
        vec![1.0],
        vec![0.01],
        vec![50.0],
        horizon,
    )?;
    let bounds = InputBounds::uniform(1, 40.0, 60.0)?;
    let mut controller = RecedingHorizon::new(
        Problem {
            dynamics: Trivial,
            cost,
            constraint: BoxRate::new(bounds.clone()),
        },
        FullGaussian::new(GaussianSettings {
            horizon,
            initial_mean: vec![50.0],
            initial_variance: vec![4.0],
            ..GaussianSettings::default()
        })?,
        SigmoidRankElites::default(),
        SafetyNet::new(bounds, vec![50.0])?,
        ControllerSettings::default(),
    )?;
    let forecast = Forecast::none();
    let mut x = 1.0;
    let mut total_time = std::time::Duration::ZERO;
    for _ in 0..steps {
        let report = controller.step(&x, &forecast);
        total_time += report.elapsed;
        let u = report.input[0];
        x = 0.9 * x + 0.1 * (u - 50.0);
    }
    println!(
        "{steps} control steps, mean wall time per step {:.2} us (includes time preempted)",
        total_time.as_secs_f64() * 1e6 / steps.max(1) as f64
    );
    Ok(())
}
