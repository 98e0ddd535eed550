//! Test systems shared by the modules.

use nalgebra::{DMatrix, DVector};
use sampo_core::{
    Constraint, ControllerSettings, Cost, Dual, Dynamics, Forecast, McEm, McEmSettings,
    McEmWorkspace, NoObserver, Outcome, Policy, Problem, StepInput, Weighting,
};

/// The fixed seed of the tests.
pub const SEED: u64 = 0x5A4D_2024;

/// `x_{k+1} = A x_k + B u_k` with row-major `A` (`n x n`) and `B` (`n x m`).
#[derive(Clone, Debug)]
pub struct Linear {
    pub n: usize,
    pub m: usize,
    pub a: Vec<f64>,
    pub b: Vec<f64>,
}

impl Dynamics for Linear {
    type State = Vec<f64>;
    fn control_dim(&self) -> usize {
        self.m
    }
    fn step(&self, x: &mut Vec<f64>, u: &[f64], _k: usize, _w: &Forecast) {
        // A fixed-size stack copy keeps the step allocation-free (n <= 8 in the tests).
        let mut old = [0.0; 8];
        old[..self.n].copy_from_slice(x);
        for i in 0..self.n {
            let mut v = 0.0;
            for j in 0..self.n {
                v += self.a[i * self.n + j] * old[j];
            }
            for j in 0..self.m {
                v += self.b[i * self.m + j] * u[j];
            }
            x[i] = v;
        }
    }
}

/// The double integrator `(position, velocity)` with `dt = 0.1` and one input.
pub fn double_integrator() -> Linear {
    Linear {
        n: 2,
        m: 1,
        a: vec![1.0, 0.1, 0.0, 1.0],
        b: vec![0.005, 0.1],
    }
}

/// A non-differentiable, piecewise-constant model:
/// `x_{k+1} = x_k + gain * floor(sum(u) / quantum) * quantum`.
#[derive(Clone, Debug)]
pub struct Quantized {
    pub n_u: usize,
    pub gain: f64,
    pub quantum: f64,
}

impl Dynamics for Quantized {
    type State = f64;
    fn control_dim(&self) -> usize {
        self.n_u
    }
    fn step(&self, x: &mut f64, u: &[f64], _k: usize, _w: &Forecast) {
        let total: f64 = u.iter().sum();
        *x += self.gain * (total / self.quantum).floor() * self.quantum;
    }
}

/// `x_{k+1} = x_k + u_k`, but NaN whenever `u_k` exceeds `nan_above`.
#[derive(Clone, Debug)]
pub struct NanAbove {
    pub nan_above: f64,
}

impl Dynamics for NanAbove {
    type State = f64;
    fn control_dim(&self) -> usize {
        1
    }
    fn step(&self, x: &mut f64, u: &[f64], _k: usize, _w: &Forecast) {
        *x = if u[0] > self.nan_above {
            f64::NAN
        } else {
            *x + u[0]
        };
    }
}

/// Scalar integrator `x_{k+1} = x_k + dt * u_k + w_k` driven by the forecast column 0.
#[derive(Clone, Debug)]
pub struct Integrator {
    pub dt: f64,
}

impl Dynamics for Integrator {
    type State = f64;
    fn control_dim(&self) -> usize {
        1
    }
    fn step(&self, x: &mut f64, u: &[f64], k: usize, w: &Forecast) {
        *x += self.dt * u[0] + w.row(k).first().copied().unwrap_or(0.0);
    }
}

/// The condensed LQ problem of `sum_k ||x_{k+1}||^2 + p_weight ||u_k||^2` over `horizon` steps
/// of a single-input `sys` from `x0`: the cost is `U' H U + 2 g' U + const` with
/// `H = Gamma' Gamma + p_weight I`, `g = Gamma' Phi x0`, where `X = Phi x0 + Gamma U` stacks
/// `x_1, ..., x_N`.
pub fn condensed_lq(
    sys: &Linear,
    horizon: usize,
    p_weight: f64,
    x0: &[f64],
) -> (DMatrix<f64>, DVector<f64>) {
    let n = sys.n;
    let a = DMatrix::from_row_slice(n, n, &sys.a);
    let b = DMatrix::from_row_slice(n, 1, &sys.b);
    let mut phi = DMatrix::zeros(n * horizon, n);
    let mut gamma = DMatrix::zeros(n * horizon, horizon);
    let mut a_pow = DMatrix::identity(n, n);
    for k in 0..horizon {
        a_pow = &a * &a_pow;
        phi.view_mut((n * k, 0), (n, n)).copy_from(&a_pow);
        for j in 0..=k {
            let mut a_kj = DMatrix::identity(n, n);
            for _ in 0..(k - j) {
                a_kj = &a * &a_kj;
            }
            gamma.view_mut((n * k, j), (n, 1)).copy_from(&(&a_kj * &b));
        }
    }
    let h = gamma.transpose() * &gamma + DMatrix::identity(horizon, horizon) * p_weight;
    let g = gamma.transpose() * &phi * DVector::from_column_slice(x0);
    (h, g)
}

/// The default controller settings with the tests' seed.
pub fn seeded() -> ControllerSettings {
    ControllerSettings {
        optimizer: McEmSettings {
            seed: SEED,
            ..McEmSettings::default()
        },
        ..ControllerSettings::default()
    }
}

/// One optimization from `x0` at control step 0 with no previous input and no forecast.
pub fn optimize_once<D, C, K, P, W>(
    optimizer: &McEm<W>,
    problem: &Problem<D, C, K>,
    policy: &mut P,
    dual: &mut Dual,
    x0: &D::State,
) -> Outcome
where
    D: Dynamics,
    C: Cost<D::State>,
    K: Constraint,
    P: Policy,
    W: Weighting,
{
    let forecast = Forecast::none();
    let input = StepInput {
        state: x0,
        forecast: &forecast,
        previous_input: None,
        control_step: 0,
        deadline: None,
        clock: &sampo_core::SystemClock,
    };
    optimizer
        .optimize(
            problem,
            policy,
            dual,
            &mut McEmWorkspace::new(),
            &input,
            &mut NoObserver,
        )
        .expect("the pieces agree")
}

/// Runs `body` on a rayon pool of `threads` threads (sequentially without `parallel`).
pub fn on_threads<T: Send>(threads: usize, body: impl FnOnce() -> T + Send) -> T {
    #[cfg(feature = "parallel")]
    {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(body)
    }
    #[cfg(not(feature = "parallel"))]
    {
        let _ = threads;
        body()
    }
}
