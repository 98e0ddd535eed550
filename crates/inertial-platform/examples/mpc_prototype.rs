//! Research prototype: identify the simulated platform from gyro data, then stabilise it with
//! the paper's EM-MPC on the learned model.
//!
//! 1. Collect identification data at (8 deg, 4.8 Hz): the PID (default and tuned gains) with a
//!    seeded PWM excitation, noise on. The last run of each controller is held out.
//! 2. Identify `v(k+1) - v(k)` (platform rate, deg/s) from the platform rate, PWM and base-gyro
//!    lags, the base-rate forecast and the gyro-integrated angles: (a) boosted trees with the
//!    paper's settings, (b) least squares with tanh / cube features plus a 16-tree residual.
//!    One-step and open-loop 6-step RMSE on the held-out runs. 2c: a feature ablation. 2b:
//!    re-identification on data from the EM-MPC in closed loop (with a small excitation).
//! 3. Close the loop: the PID until the vibration estimate is `Locked`, then
//!    `sampo_core::RecedingHorizon` (N = 6, M_I = 5, M_s = 50, PWM in [40, 60], rate limit) on
//!    the learned model, cost on the predicted (integrated) platform angle and the input
//!    changes; the same with M_s = 400. Baselines: PWM 50, default and tuned PID.
//!
//! The model state ([`PlatformState`]) carries the gyro-integrated platform angle, so the cost
//! can act on the angle while the regressor predicts the rate; the forecast rows hold the
//! bias-free base-gyro reading and its integral, exactly as the training features were built.
//!
//! Run with `cargo run --release -p inertial-platform --example mpc_prototype`. Flags:
//! `--quick` (skip the paper GBDT in closed loop), `--generalize` (also run at (5, 3.2) with the
//! models identified at (8, 4.8)), `--q= --p-change= --p-level= --rate= --variance= --samples=
//! --iterations= --keep` (MPC tuning), `--gbdt-trees= --gbdt-leaves= --gbdt-lr=` (the trees-only
//! model), `--no-cogging` (plant without cogging torque, a diagnostic), `--default-pid-only` (train on
//! the default-PID runs alone).

use std::time::{Duration, Instant};

use inertial_platform::control::{
    ControlOutput, Controller, Measurement, MeasurementNeeds, Pid, PidGains, RunSettings,
    SafetyGuard, run_closed_loop,
};
use inertial_platform::estimate::{GyroEstimate, GyroIntegratorSettings, IntegratedAngles};
use inertial_platform::experiments::collect::{
    BoxedController, CollectSettings, CollectedRun, Condition, collect, collect_with,
};
use inertial_platform::experiments::controller::ControllerSpec;
use inertial_platform::experiments::excitation::ExcitationSettings;
use inertial_platform::plant::{
    CONTROL_STEP_S, GyroReadings, NoiseSettings, PWM_MAX, PWM_MIN, PWM_NEUTRAL, PlantParams,
    Simulator, VibrationCondition,
};
use sampo_core::learned::{
    FeatureMatrix, Learner, LinearModel, LinearParams, NonlinearFeature, Regressor, Residual,
};
use sampo_core::{
    BoxRate, ControllerSettings, Cost, CovarianceReset, Dynamics, Forecast, FullGaussian,
    GaussianSettings, InputBounds, McEmSettings, Problem, RecedingHorizon, SafetyNet, Scratch,
    SigmoidRankElites, Status,
};
use sampo_trees::compiled::CompileSettings;
use sampo_trees::regressor::CompiledRegressor;
use sampo_trees::train::GbdtParams;

type AnyError = Box<dyn std::error::Error>;

const DT: f64 = CONTROL_STEP_S;
/// Prediction horizon N (paper).
const HORIZON: usize = 6;
/// Identification runs per controller (the last one is held out), and their length.
const RUNS_PER_CONTROLLER: u64 = 6;
const ID_DURATION_S: f64 = 30.0;
/// The tuned PID of `inertial-platform tune-pid` at (8, 4.8) (README).
const TUNED: PidGains = PidGains {
    kp: 4.362,
    ki: 0.0021,
    kd: 0.180,
};
/// The tuned PID at (5, 3.2) (README), for the generalisation baseline.
const TUNED_5_32: PidGains = PidGains {
    kp: 4.0,
    ki: 0.0442,
    kd: 0.2546,
};
/// Gyro calibration: the readings of steps 0..93 (as the PID).
const CALIBRATION: usize = 94;

// ---------------------------------------------------------------------------------------------
// Features: one function used by the training set and by the MPC's model.

/// Feature names, in row order.
const NAMES: [&str; 13] = [
    "v_k", "v_km1", "v_km2", "u_k", "u_km1", "u_km2", "b_km1", "b_k", "b_kp1", "rel_k", "a_k",
    "w_k", "w_kp1",
];
const N_FEATURES: usize = NAMES.len();

/// What the model knows at time `k` besides the forecast: platform-rate lags (deg/s), past
/// PWM, the previous base rate and the gyro-integrated platform angle (deg).
#[derive(Clone, Copy, Debug, PartialEq)]
struct PlatformState {
    /// `v(k), v(k-1), v(k-2)`.
    v: [f64; 3],
    /// `u(k-1), u(k-2)`.
    u: [f64; 2],
    /// `b(k-1)`: bias-corrected base-gyro reading.
    b_prev: f64,
    /// Gyro-integrated platform angle `theta(k)`.
    theta: f64,
}

impl PlatformState {
    fn is_finite(&self) -> bool {
        self.v.iter().chain(&self.u).all(|x| x.is_finite())
            && self.b_prev.is_finite()
            && self.theta.is_finite()
    }
}

/// The row for `v(k+1) - v(k)`: state at `k`, input `u(k)`, base rate `b(k)`, `b(k+1)`
/// and integrated base angle `a(k)`.
fn write_row(s: &PlatformState, u: f64, b_now: f64, b_next: f64, a_now: f64, row: &mut [f64]) {
    row.copy_from_slice(&[
        s.v[0],
        s.v[1],
        s.v[2],
        u,
        s.u[0],
        s.u[1],
        s.b_prev,
        b_now,
        b_next,
        s.theta - a_now,
        a_now,
        s.v[0] - b_now,
        s.v[0] - b_next,
    ]);
}

/// The next state after the predicted increment `dv` (the angle integrated as the gyro
/// integrator does: with the new rate).
fn advance(s: &mut PlatformState, u: f64, b_now: f64, dv: f64) {
    let v_next = s.v[0] + dv;
    s.v = [v_next, s.v[0], s.v[1]];
    s.u = [u, s.u[0]];
    s.b_prev = b_now;
    s.theta += DT * v_next;
}

// ---------------------------------------------------------------------------------------------
// The learned model as sampo-core dynamics. Forecast row j = [b(k+j), a(k+j)], j = 0..=N.

struct PlatformModel<R> {
    regressor: R,
}

impl<R: Regressor> PlatformModel<R> {
    fn exo(forecast: &Forecast, row: usize) -> (f64, f64) {
        let r = forecast.row(row.min(forecast.horizon() - 1));
        (r[0], r[1])
    }
}

impl<R: Regressor> Dynamics for PlatformModel<R> {
    type State = PlatformState;

    fn control_dim(&self) -> usize {
        1
    }

    fn exogenous_dim(&self) -> Option<usize> {
        Some(2)
    }

    fn state_is_finite(&self, state: &PlatformState) -> bool {
        state.is_finite()
    }

    fn step(&self, state: &mut PlatformState, control: &[f64], k: usize, forecast: &Forecast) {
        let (b_now, a_now) = Self::exo(forecast, k);
        let (b_next, _) = Self::exo(forecast, k + 1);
        let mut row = [0.0; N_FEATURES];
        write_row(state, control[0], b_now, b_next, a_now, &mut row);
        let dv = self.regressor.predict_row(&row);
        advance(state, control[0], b_now, dv);
    }

    fn step_batch_with_scratch(
        &self,
        states: &mut [PlatformState],
        controls: &[f64],
        k: usize,
        forecast: &Forecast,
        scratch: &mut Scratch,
    ) {
        let (b_now, a_now) = Self::exo(forecast, k);
        let (b_next, _) = Self::exo(forecast, k + 1);
        // At most the optimizer's batch (64 samples): stack buffers, one batched call.
        const MAX: usize = 64;
        for (chunk_states, chunk_u) in states.chunks_mut(MAX).zip(controls.chunks(MAX)) {
            let m = chunk_states.len();
            let mut rows = [0.0; MAX * N_FEATURES];
            let mut out = [0.0; MAX];
            for (i, (s, &u)) in chunk_states.iter().zip(chunk_u).enumerate() {
                write_row(
                    s,
                    u,
                    b_now,
                    b_next,
                    a_now,
                    &mut rows[i * N_FEATURES..][..N_FEATURES],
                );
            }
            self.regressor.predict_batch_with_scratch(
                &rows[..m * N_FEATURES],
                &mut out[..m],
                scratch,
            );
            for ((s, &u), &dv) in chunk_states.iter_mut().zip(chunk_u).zip(&out[..m]) {
                advance(s, u, b_now, dv);
            }
        }
    }
}

/// `q theta(k+1)^2 + p (u(k) - u(k-1))^2 + r (u(k) - 50)^2` per stage (theta in deg, u in PWM).
struct AngleCost {
    q: f64,
    p_change: f64,
    p_level: f64,
}

impl Cost<PlatformState> for AngleCost {
    fn stage(&self, next: &PlatformState, control: &[f64], _k: usize, _f: &Forecast) -> f64 {
        let du = next.u[0] - next.u[1];
        let dl = control[0] - PWM_NEUTRAL;
        self.q * next.theta * next.theta + self.p_change * du * du + self.p_level * dl * dl
    }
}

// ---------------------------------------------------------------------------------------------
// Recorded series: what the controller sees, per time index n (reading of step n - 1).

struct Series {
    /// Bias-corrected platform rate `v(n)`, NaN while calibrating.
    v: Vec<f64>,
    /// Gyro-integrated platform angle.
    theta: Vec<f64>,
    /// Bias-corrected base-gyro reading `b(n)`.
    b: Vec<f64>,
    /// Gyro-integrated base angle `a(n)`.
    a: Vec<f64>,
    /// PWM `u(n)` applied during step n.
    u: Vec<f64>,
}

fn series(run: &CollectedRun) -> Result<Series, AnyError> {
    let len = run.trajectory.len();
    let mut angles = IntegratedAngles::new(GyroIntegratorSettings::default())?;
    let mut s = Series {
        v: vec![f64::NAN; len + 1],
        theta: vec![f64::NAN; len + 1],
        b: vec![f64::NAN; len + 1],
        a: vec![f64::NAN; len + 1],
        u: run.trajectory.iter().map(|r| r.u).collect(),
    };
    for (k, rec) in run.trajectory.iter().enumerate() {
        let readings = GyroReadings {
            y_p: rec.y_p,
            y_b: rec.y_b,
        };
        if let (
            GyroEstimate::Tracking {
                rate_dps: v,
                angle_deg: th,
            },
            GyroEstimate::Tracking {
                rate_dps: b,
                angle_deg: a,
            },
        ) = angles.update(readings)
        {
            s.v[k + 1] = v;
            s.theta[k + 1] = th;
            s.b[k + 1] = b;
            s.a[k + 1] = a;
        }
    }
    Ok(s)
}

impl Series {
    /// The model state at time `n` (NaN parts before calibration ends).
    fn state(&self, n: usize) -> PlatformState {
        PlatformState {
            v: [self.v[n], self.v[n - 1], self.v[n - 2]],
            u: [self.u[n - 1], self.u[n - 2]],
            b_prev: self.b[n - 1],
            theta: self.theta[n],
        }
    }

    /// Times `n` with a complete row and `horizon` known steps after it.
    fn valid_times(&self, horizon: usize) -> impl Iterator<Item = usize> + '_ {
        (CALIBRATION + 4..self.u.len().saturating_sub(horizon))
            .filter(move |&n| self.state(n).is_finite() && self.v[n + horizon].is_finite())
    }

    fn row(&self, n: usize, row: &mut [f64]) {
        write_row(
            &self.state(n),
            self.u[n],
            self.b[n],
            self.b[n + 1],
            self.a[n],
            row,
        );
    }
}

fn training_set(runs: &[Series]) -> Result<(FeatureMatrix, Vec<f64>), AnyError> {
    training_set_refs(&runs.iter().collect::<Vec<_>>())
}

fn training_set_refs(runs: &[&Series]) -> Result<(FeatureMatrix, Vec<f64>), AnyError> {
    let mut values = Vec::new();
    let mut targets = Vec::new();
    let mut row = [0.0; N_FEATURES];
    for s in runs {
        for n in s.valid_times(1) {
            s.row(n, &mut row);
            values.extend_from_slice(&row);
            targets.push(s.v[n + 1] - s.v[n]);
        }
    }
    let names = NAMES.iter().map(|s| (*s).to_owned()).collect();
    Ok((FeatureMatrix::with_names(values, names)?, targets))
}

/// A regressor on a subset of the feature row (for the ablation).
struct Columns<'a, R> {
    cols: &'a [usize],
    inner: R,
}

impl<R: Regressor> Regressor for Columns<'_, R> {
    fn num_features(&self) -> usize {
        N_FEATURES
    }

    fn predict_row(&self, row: &[f64]) -> f64 {
        let mut sub = [0.0; N_FEATURES];
        for (value, &c) in sub.iter_mut().zip(self.cols) {
            *value = row[c];
        }
        self.inner.predict_row(&sub[..self.cols.len()])
    }
}

fn select_columns(x: &FeatureMatrix, cols: &[usize]) -> Result<FeatureMatrix, AnyError> {
    let values = x
        .rows()
        .flat_map(|row| cols.iter().map(move |&c| row[c]))
        .collect();
    let names = cols.iter().map(|&c| x.names()[c].clone()).collect();
    Ok(FeatureMatrix::with_names(values, names)?)
}

fn rmse(sum_sq: f64, count: usize) -> f64 {
    (sum_sq / count.max(1) as f64).sqrt()
}

/// One-step RMSE of `v(k+1)` and open-loop `HORIZON`-step RMSE of `v` and of the integrated
/// angle, with the recorded PWM and the recorded (not forecast) base signals.
fn evaluate<R: Regressor>(model: &PlatformModel<R>, runs: &[Series]) -> (f64, f64, f64) {
    let (mut one, mut n_one) = (0.0, 0usize);
    let (mut v6, mut th6, mut n6) = (0.0, 0.0, 0usize);
    let mut forecast = Forecast::zeros(HORIZON + 1, 2);
    for s in runs {
        for n in s.valid_times(HORIZON) {
            for j in 0..=HORIZON {
                forecast
                    .row_mut(j)
                    .copy_from_slice(&[s.b[n + j], s.a[n + j]]);
            }
            let mut state = s.state(n);
            for k in 0..HORIZON {
                model.step(&mut state, &[s.u[n + k]], k, &forecast);
                if k == 0 {
                    one += (state.v[0] - s.v[n + 1]).powi(2);
                    n_one += 1;
                }
            }
            v6 += (state.v[0] - s.v[n + HORIZON]).powi(2);
            th6 += (state.theta - s.theta[n + HORIZON]).powi(2);
            n6 += 1;
        }
    }
    (rmse(one, n_one), rmse(v6, n6), rmse(th6, n6))
}

// ---------------------------------------------------------------------------------------------
// The closed-loop controller.

/// Exponents and weights of the MPC (the cost and the sampler).
#[derive(Clone, Copy, Debug)]
struct MpcTuning {
    q: f64,
    p_change: f64,
    p_level: f64,
    rate_limit: f64,
    initial_variance: f64,
    samples: usize,
    iterations: usize,
    keep_covariance: bool,
}

type Mpc<R> =
    RecedingHorizon<PlatformModel<R>, AngleCost, BoxRate, FullGaussian, SigmoidRankElites>;

struct EmMpc<R: Regressor> {
    mpc: Mpc<R>,
    pid: Pid,
    forecast: Forecast,
    /// `v(k), v(k-1), v(k-2)` measured, `u(k-1), u(k-2)` applied, `b(k-1)`.
    history: PlatformState,
    b_now: f64,
    a_now: f64,
    tracked: usize,
    last_output: f64,
    mpc_steps: usize,
    mpc_time: Duration,
    numerical: usize,
    /// Base-rate forecasts `b(s+1..=s+N)` made at tracked step `s`, to score them later.
    pending: std::collections::VecDeque<(usize, [f64; HORIZON])>,
    /// Squared forecast errors of `b` one and N steps ahead, and their counts.
    forecast_sq: [f64; 2],
    forecast_n: [usize; 2],
    /// Control step of the first MPC decision.
    first_mpc_step: Option<usize>,
    seed: u64,
}

impl<R: Regressor> EmMpc<R> {
    fn new(regressor: R, tuning: MpcTuning, seed: u64) -> Result<Self, AnyError> {
        let bounds = InputBounds::uniform(1, PWM_MIN, PWM_MAX)?;
        let problem = Problem {
            dynamics: PlatformModel { regressor },
            cost: AngleCost {
                q: tuning.q,
                p_change: tuning.p_change,
                p_level: tuning.p_level,
            },
            constraint: BoxRate::with_rate(bounds.clone(), vec![tuning.rate_limit])?,
        };
        let policy = FullGaussian::new(GaussianSettings {
            horizon: HORIZON,
            initial_mean: vec![PWM_NEUTRAL],
            initial_variance: vec![tuning.initial_variance],
            min_variance: 1e-4,
        })?;
        let settings = ControllerSettings {
            optimizer: McEmSettings {
                samples: tuning.samples,
                iterations: tuning.iterations,
                seed,
                project_samples: true,
                ..McEmSettings::default()
            },
            covariance_reset: if tuning.keep_covariance {
                CovarianceReset::Keep
            } else {
                CovarianceReset::Initial
            },
            ..ControllerSettings::default()
        };
        let mpc = RecedingHorizon::new(
            problem,
            policy,
            SigmoidRankElites::default(),
            SafetyNet::new(bounds, vec![PWM_NEUTRAL])?,
            settings,
        )?;
        Ok(Self {
            mpc,
            pid: Pid::with_gains(TUNED)?,
            forecast: Forecast::zeros(HORIZON + 1, 2),
            history: PlatformState {
                v: [0.0; 3],
                u: [PWM_NEUTRAL; 2],
                b_prev: 0.0,
                theta: 0.0,
            },
            b_now: 0.0,
            a_now: 0.0,
            tracked: 0,
            last_output: PWM_NEUTRAL,
            mpc_steps: 0,
            mpc_time: Duration::ZERO,
            numerical: 0,
            pending: std::collections::VecDeque::with_capacity(HORIZON + 1),
            forecast_sq: [0.0; 2],
            forecast_n: [0; 2],
            first_mpc_step: None,
            seed,
        })
    }

    /// Fills the forecast rows `[b(k+j), a(k+j)]`, `j = 0..=N`, from the vibration estimate:
    /// the expected bias-free base-gyro reading, integrated as the base angle is.
    fn fill_forecast(&mut self, estimate: &inertial_platform::vibration::VibrationEstimate) {
        let mut a = self.a_now;
        self.forecast
            .row_mut(0)
            .copy_from_slice(&[self.b_now, self.a_now]);
        for j in 1..=HORIZON {
            let b = estimate.measured_rate_at(j as f64 * DT) - estimate.offset_dps;
            a += DT * b;
            self.forecast.row_mut(j).copy_from_slice(&[b, a]);
        }
    }
}

impl<R: Regressor> Controller for EmMpc<R> {
    fn name(&self) -> &str {
        "em-mpc"
    }

    fn reset(&mut self) {
        self.mpc.reset();
        self.pid.reset();
        self.tracked = 0;
        self.last_output = PWM_NEUTRAL;
        self.history.u = [PWM_NEUTRAL; 2];
        self.mpc_steps = 0;
        self.mpc_time = Duration::ZERO;
        self.numerical = 0;
        self.pending.clear();
        self.forecast_sq = [0.0; 2];
        self.forecast_n = [0; 2];
        self.first_mpc_step = None;
        let _ = self.seed;
    }

    fn first_command(&mut self) -> ControlOutput {
        self.last_output = PWM_NEUTRAL;
        self.history.u = [PWM_NEUTRAL; 2];
        ControlOutput::ok(PWM_NEUTRAL)
    }

    fn needs(&self) -> MeasurementNeeds {
        MeasurementNeeds {
            vibration: true,
            ..MeasurementNeeds::default()
        }
    }

    fn control(&mut self, measurement: &Measurement) -> ControlOutput {
        let k = measurement.k;
        // The PID runs every step so that a fallback continues from a consistent state.
        let pid = self.pid.control(measurement);
        // u(k-1) is the command applied during the step these readings close.
        self.history.u = [self.last_output, self.history.u[0]];
        if let (
            GyroEstimate::Tracking {
                rate_dps,
                angle_deg,
            },
            GyroEstimate::Tracking {
                rate_dps: b_rate,
                angle_deg: b_angle,
            },
        ) = (measurement.platform, measurement.base)
        {
            self.history.b_prev = self.b_now;
            self.history.v = [rate_dps, self.history.v[0], self.history.v[1]];
            self.history.theta = angle_deg;
            self.b_now = b_rate;
            self.a_now = b_angle;
            self.tracked += 1;
            // Score the earlier base-rate forecasts against this reading.
            let now = self.tracked;
            for (made, values) in &self.pending {
                let ahead = now - made;
                for (slot, wanted) in [(0, 1), (1, HORIZON)] {
                    if ahead == wanted {
                        self.forecast_sq[slot] += (values[ahead - 1] - b_rate).powi(2);
                        self.forecast_n[slot] += 1;
                    }
                }
            }
            while self
                .pending
                .front()
                .is_some_and(|(made, _)| now - made >= HORIZON)
            {
                self.pending.pop_front();
            }
        }
        let locked = if self.tracked >= 4 {
            measurement.locked_vibration().copied()
        } else {
            None
        };
        let output = if let Some(estimate) = locked {
            self.fill_forecast(&estimate);
            let mut values = [0.0; HORIZON];
            for (j, value) in values.iter_mut().enumerate() {
                *value = self.forecast.row(j + 1)[0];
            }
            self.pending.push_back((self.tracked, values));
            self.first_mpc_step.get_or_insert(k);
            // The state's u(k-1), u(k-2) are what the model saw in training.
            let report = self.mpc.step(&self.history, &self.forecast);
            self.mpc_steps += 1;
            self.mpc_time += report.elapsed;
            if report.outcome.status == Status::NumericalError {
                self.numerical += 1;
            }
            report.input[0]
        } else {
            pid.pwm
        };
        self.last_output = output.clamp(PWM_MIN, PWM_MAX);
        ControlOutput::ok(output)
    }

    fn fault_count(&self) -> usize {
        self.pid.fault_count()
    }
}

// ---------------------------------------------------------------------------------------------

fn collect_runs(
    controller: ControllerSpec,
    seeds: Vec<u64>,
    step: f64,
    noise: f64,
) -> Result<Vec<CollectedRun>, AnyError> {
    let settings = CollectSettings {
        conditions: vec![Condition::new(8.0, 4.8)],
        seeds,
        duration_s: ID_DURATION_S,
        controller,
        excitation: ExcitationSettings {
            step_amplitude_pwm: step,
            noise_amplitude_pwm: noise,
            ..ExcitationSettings::default()
        },
        noise: NoiseSettings::ON,
        plant: plant_params(),
        ..CollectSettings::default()
    };
    Ok(collect(&settings, &|| {})?.runs)
}

struct LoopResult {
    mean_abs_deg: f64,
    max_abs_deg: f64,
    saturated: f64,
    mpc_ms: f64,
    call_us_median: f64,
    call_us_p99: f64,
    mpc_steps: usize,
    numerical: usize,
    gyro_mean_abs_deg: f64,
    first_mpc_s: f64,
    max_at_s: f64,
    forecast_rmse: [f64; 2],
}

fn closed_loop<R: Regressor>(
    regressor: R,
    tuning: MpcTuning,
    condition: (f64, f64),
    seed: u64,
) -> Result<LoopResult, AnyError> {
    let mut plant = simulator(condition, seed)?;
    let mut controller = SafetyGuard::new(EmMpc::new(regressor, tuning, seed)?);
    let run = run_closed_loop(&mut plant, &mut controller, &RunSettings::default())?;
    let inner = controller.inner();
    Ok(LoopResult {
        mean_abs_deg: run.metrics.mean_abs_angle_deg.unwrap_or(f64::NAN),
        max_abs_deg: run.metrics.max_abs_angle_deg.unwrap_or(f64::NAN),
        saturated: run.metrics.saturated_fraction,
        mpc_ms: inner.mpc_time.as_secs_f64() * 1e3 / inner.mpc_steps.max(1) as f64,
        call_us_median: run.metrics.step_time_us_median.unwrap_or(f64::NAN),
        call_us_p99: run.metrics.step_time_us_p99.unwrap_or(f64::NAN),
        mpc_steps: inner.mpc_steps,
        numerical: inner.numerical,
        gyro_mean_abs_deg: run.metrics.mean_abs_angle_gyro_deg,
        first_mpc_s: inner.first_mpc_step.map_or(f64::NAN, |k| k as f64 * DT),
        max_at_s: run
            .trajectory
            .iter()
            .filter(|r| r.t_s > 5.0)
            .max_by(|a, b| {
                let abs =
                    |r: &inertial_platform::control::StepRecord| r.theta_deg.unwrap_or(0.0).abs();
                abs(a).total_cmp(&abs(b))
            })
            .map_or(f64::NAN, |r| r.t_s),
        forecast_rmse: [0, 1].map(|i| rmse(inner.forecast_sq[i], inner.forecast_n[i])),
    })
}

fn baseline(spec: ControllerSpec, condition: (f64, f64), seed: u64) -> Result<f64, AnyError> {
    let mut plant = simulator(condition, seed)?;
    let mut controller = spec.build()?;
    let run = run_closed_loop(&mut plant, &mut controller, &RunSettings::default())?;
    Ok(run.metrics.mean_abs_angle_deg.unwrap_or(f64::NAN))
}

/// The plant at `condition` (amplitude deg, frequency Hz), noise on.
fn simulator(condition: (f64, f64), seed: u64) -> Result<Simulator, AnyError> {
    Ok(Simulator::new(
        plant_params(),
        VibrationCondition::new(condition.0, condition.1),
        NoiseSettings::ON,
        seed,
    )?)
}

/// The default plant; `--no-cogging` removes the cogging torque (a diagnostic: how much of
/// the model error is cogging).
fn plant_params() -> PlantParams {
    let mut params = PlantParams::default();
    if std::env::args().any(|a| a == "--no-cogging") {
        params.cogging_torque = 0.0;
    }
    params
}

/// `--name=value` from the command line, else `default`.
fn arg(name: &str, default: f64) -> f64 {
    std::env::args()
        .find_map(|a| a.strip_prefix(name).and_then(|v| v.parse().ok()))
        .unwrap_or(default)
}

/// A boosted residual (compiled) on top of `base`, fitted on `base`'s residuals.
fn fit_hybrid(
    base: LinearModel,
    x: &FeatureMatrix,
    y: &[f64],
    residual_params: &GbdtParams,
) -> Result<Residual<LinearModel, CompiledRegressor>, AnyError> {
    Residual::fit_on_residuals(base, x, y, &|x: &FeatureMatrix, r: &[f64]| {
        let trees = residual_params.learn(x, r)?;
        CompiledRegressor::new(trees, &CompileSettings::default())
            .map_err(|e| -> AnyError { Box::new(e) })
    })
    .map_err(|e| e.to_string().into())
}

fn main() -> Result<(), AnyError> {
    let quick = std::env::args().any(|a| a == "--quick");
    println!("== 1. identification data at (8 deg, 4.8 Hz), {ID_DURATION_S} s runs, noise on");
    let started = Instant::now();
    let default_runs = collect_runs(
        ControllerSpec::default(),
        (101..101 + RUNS_PER_CONTROLLER).collect(),
        2.0,
        1.0,
    )?;
    let tuned_runs = collect_runs(
        ControllerSpec::pid(TUNED),
        (201..201 + RUNS_PER_CONTROLLER).collect(),
        4.0,
        2.0,
    )?;
    let mut train = Vec::new();
    let mut held_out = Vec::new();
    // `--default-pid-only`: train on the default-PID runs alone (a data-coverage diagnostic;
    // both held-out runs stay).
    let default_only = std::env::args().any(|a| a == "--default-pid-only");
    for (c, runs) in [&default_runs, &tuned_runs].into_iter().enumerate() {
        for (i, run) in runs.iter().enumerate() {
            let s = series(run)?;
            if i + 1 == runs.len() {
                held_out.push(s);
            } else if c == 0 || !default_only {
                train.push(s);
            }
        }
    }
    println!(
        "default PID (jitter 0.2, excitation +-2 steps, sd 1) seeds 101..{}, tuned PID (excitation \
         +-4, sd 2) seeds 201..{}; held out: seeds {} and {} ({:.1} s)",
        100 + RUNS_PER_CONTROLLER,
        200 + RUNS_PER_CONTROLLER,
        100 + RUNS_PER_CONTROLLER,
        200 + RUNS_PER_CONTROLLER,
        started.elapsed().as_secs_f64()
    );
    let (x, y) = training_set(&train)?;
    let mean_sq = y.iter().map(|d| d * d).sum::<f64>() / y.len() as f64;
    println!(
        "{} training rows, features: {}; RMS of dv: {:.3} deg/s",
        y.len(),
        NAMES.join(" "),
        mean_sq.sqrt()
    );

    println!("\n== 2. identification of dv = v(k+1) - v(k)");
    let started = Instant::now();
    // `--gbdt-trees=` / `--gbdt-leaves=` / `--gbdt-lr=` vary the paper's settings (diagnostic).
    let paper_params = GbdtParams {
        seed: 7,
        n_estimators: arg("--gbdt-trees=", 64.0) as usize,
        num_leaves: arg("--gbdt-leaves=", 256.0) as usize,
        learning_rate: arg("--gbdt-lr=", 0.05),
        ..GbdtParams::paper()
    };
    let paper = paper_params.learn(&x, &y)?;
    let gbdt_label = format!(
        "EM-MPC on GBDT {} x {}",
        paper_params.n_estimators, paper_params.num_leaves
    );
    let paper_time = started.elapsed();
    let paper = CompiledRegressor::new(paper, &CompileSettings::default())?;
    // Friction-like tanh of the relative rates (w = v - b), the cubic cable on rel = theta - a.
    let mut nonlinear = NonlinearFeature::tanh_scales(11, &[1.0 / 5.0, 1.0 / 30.0]);
    nonlinear.extend(NonlinearFeature::tanh_scales(12, &[1.0 / 5.0, 1.0 / 30.0]));
    nonlinear.push(NonlinearFeature::Cube { feature: 9 });
    nonlinear.push(NonlinearFeature::Cube { feature: 10 });
    let linear_params = LinearParams {
        nonlinear,
        ..LinearParams::default()
    };
    let linear: LinearModel = linear_params.fit(&x, &y)?;
    let started = Instant::now();
    let residual_params = GbdtParams {
        n_estimators: 16,
        num_leaves: 31,
        learning_rate: 0.1,
        seed: 7,
        ..GbdtParams::default()
    };
    let hybrid = fit_hybrid(linear.clone(), &x, &y, &residual_params)?;
    let hybrid_time = started.elapsed();

    println!(
        "{:<52} {:>12} {:>14} {:>16}",
        "model (held-out runs)", "1-step v", "6-step v", "6-step theta"
    );
    struct Zero;
    impl Regressor for Zero {
        fn num_features(&self) -> usize {
            N_FEATURES
        }
        fn predict_row(&self, _row: &[f64]) -> f64 {
            0.0
        }
    }
    let show = |name: &str, r: (f64, f64, f64)| {
        println!(
            "{name:<52} {:>8.3} d/s {:>10.3} d/s {:>12.4} deg",
            r.0, r.1, r.2
        );
    };
    show(
        "persistence (dv = 0)",
        evaluate(&PlatformModel { regressor: Zero }, &held_out),
    );
    show(
        "linear + tanh/cube",
        evaluate(
            &PlatformModel {
                regressor: linear.clone(),
            },
            &held_out,
        ),
    );
    show(
        &format!(
            "linear + 16-tree residual ({:.1} s)",
            hybrid_time.as_secs_f64()
        ),
        evaluate(
            &PlatformModel {
                regressor: hybrid.clone(),
            },
            &held_out,
        ),
    );
    show(
        &format!(
            "GBDT {} x {} leaves, lr {} ({:.1} s)",
            paper_params.n_estimators,
            paper_params.num_leaves,
            paper_params.learning_rate,
            paper_time.as_secs_f64()
        ),
        evaluate(
            &PlatformModel {
                regressor: paper.clone(),
            },
            &held_out,
        ),
    );
    let fit = evaluate(
        &PlatformModel {
            regressor: paper.clone(),
        },
        &train[..1],
    );
    println!(
        "(GBDT on its first training run: 1-step {:.3} deg/s: overfits)",
        fit.0
    );

    println!("\n== 2c. feature ablation (held-out PID runs)");
    let subsets: [(&str, &[usize]); 4] = [
        ("all 13", &[0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12]),
        (
            "no forecast b(k+1), w(k+1)",
            &[0, 1, 2, 3, 4, 5, 6, 7, 9, 10, 11],
        ),
        (
            "no angles rel(k), a(k)",
            &[0, 1, 2, 3, 4, 5, 6, 7, 8, 11, 12],
        ),
        ("v(k), u(k), b(k), b(k+1)", &[0, 3, 7, 8]),
    ];
    for (name, cols) in subsets {
        let xs = select_columns(&x, cols)?;
        let plain = LinearParams::default().fit(&xs, &y)?;
        let with_trees = fit_hybrid(plain, &xs, &y, &residual_params)?;
        let trees =
            CompiledRegressor::new(paper_params.learn(&xs, &y)?, &CompileSettings::default())?;
        show(
            &format!("plain linear + 16 trees: {name}"),
            evaluate(
                &PlatformModel {
                    regressor: Columns {
                        cols,
                        inner: with_trees,
                    },
                },
                &held_out,
            ),
        );
        show(
            &format!(
                "GBDT {} x {}: {name}",
                paper_params.n_estimators, paper_params.num_leaves
            ),
            evaluate(
                &PlatformModel {
                    regressor: Columns { cols, inner: trees },
                },
                &held_out,
            ),
        );
    }

    println!(
        "\n== 2b. re-identification on closed-loop EM-MPC data (hybrid model, excitation +-1, sd 0.5)"
    );
    let started = Instant::now();
    let tuning_id = MpcTuning {
        q: 10.0,
        p_change: 0.01,
        p_level: 0.0,
        rate_limit: 20.0,
        initial_variance: 25.0,
        samples: 50,
        iterations: 5,
        keep_covariance: false,
    };
    let mpc_settings = CollectSettings {
        conditions: vec![Condition::new(8.0, 4.8)],
        seeds: (301..301 + RUNS_PER_CONTROLLER).collect(),
        duration_s: ID_DURATION_S,
        excitation: ExcitationSettings {
            step_amplitude_pwm: 1.0,
            noise_amplitude_pwm: 0.5,
            ..ExcitationSettings::default()
        },
        noise: NoiseSettings::ON,
        plant: plant_params(),
        ..CollectSettings::default()
    };
    let mpc_runs = collect_with(
        &mpc_settings,
        &|run| {
            let controller = EmMpc::new(hybrid.clone(), tuning_id, run.run_seed).map_err(|_| {
                inertial_platform::Error::InvalidParameter {
                    field: "em-mpc",
                    value: f64::NAN,
                    rule: "the EM-MPC settings must be valid",
                }
            })?;
            Ok(Box::new(SafetyGuard::new(controller)) as BoxedController)
        },
        &|| {},
    )?
    .runs;
    let mut mpc_train = Vec::new();
    let mut mpc_held_out = Vec::new();
    for (i, run) in mpc_runs.iter().enumerate() {
        let s = series(run)?;
        if i + 1 == mpc_runs.len() {
            mpc_held_out.push(s);
        } else {
            mpc_train.push(s);
        }
    }
    println!(
        "{} EM-MPC runs (seeds 301..{}, last held out), mean |theta| per run {:.4?} ({:.1} s)",
        mpc_runs.len(),
        300 + RUNS_PER_CONTROLLER,
        mpc_runs
            .iter()
            .map(|r| r.metrics.mean_abs_angle_deg.unwrap_or(f64::NAN))
            .collect::<Vec<_>>(),
        started.elapsed().as_secs_f64()
    );
    let all_train: Vec<&Series> = train.iter().chain(&mpc_train).collect();
    let (x2, y2) = training_set_refs(&all_train)?;
    let linear2: LinearModel = linear_params.fit(&x2, &y2)?;
    let reidentified = fit_hybrid(linear2, &x2, &y2, &residual_params)?;
    println!(
        "{:<52} {:>12} {:>14} {:>16}",
        "model (held-out EM-MPC run)", "1-step v", "6-step v", "6-step theta"
    );
    show(
        "persistence (dv = 0)",
        evaluate(&PlatformModel { regressor: Zero }, &mpc_held_out),
    );
    show(
        "linear + tanh/cube (PID data)",
        evaluate(
            &PlatformModel {
                regressor: linear.clone(),
            },
            &mpc_held_out,
        ),
    );
    show(
        "linear + 16 trees (PID data)",
        evaluate(
            &PlatformModel {
                regressor: hybrid.clone(),
            },
            &mpc_held_out,
        ),
    );
    show(
        "GBDT (PID data)",
        evaluate(
            &PlatformModel {
                regressor: paper.clone(),
            },
            &mpc_held_out,
        ),
    );
    show(
        "re-identified hybrid (PID + EM-MPC data)",
        evaluate(
            &PlatformModel {
                regressor: reidentified.clone(),
            },
            &mpc_held_out,
        ),
    );
    show(
        "re-identified hybrid on held-out PID runs",
        evaluate(
            &PlatformModel {
                regressor: reidentified.clone(),
            },
            &held_out,
        ),
    );

    println!("\n== 3. closed loop, 14 s, mean |theta| over (5, 14] s, seeds 1 2 3");
    let tuning = MpcTuning {
        q: arg("--q=", 10.0),
        p_change: arg("--p-change=", 0.01),
        p_level: arg("--p-level=", 0.0),
        rate_limit: arg("--rate=", 20.0),
        initial_variance: arg("--variance=", 25.0),
        samples: arg("--samples=", 50.0) as usize,
        iterations: arg("--iterations=", 5.0) as usize,
        keep_covariance: std::env::args().any(|a| a == "--keep"),
    };
    println!("{tuning:?}");
    let mut conditions = vec![(8.0, 4.8)];
    if std::env::args().any(|a| a == "--generalize") {
        conditions.push((5.0, 3.2));
    }
    for &condition in &conditions {
        println!(
            "-- condition A = {} deg, f = {} Hz",
            condition.0, condition.1
        );
        let mut lines: Vec<(String, Vec<f64>)> = Vec::new();
        for (name, spec) in [
            ("PWM held at 50", ControllerSpec::hold(PWM_NEUTRAL)),
            ("PID default (0.5, 1, 0.18)", ControllerSpec::default()),
            (
                "PID tuned at (8, 4.8): (4.362, 0.0021, 0.18)",
                ControllerSpec::pid(TUNED),
            ),
            (
                "PID tuned at (5, 3.2): (4.0, 0.0442, 0.2546)",
                ControllerSpec::pid(TUNED_5_32),
            ),
        ] {
            let values = (1..=3)
                .map(|seed| baseline(spec, condition, seed))
                .collect::<Result<Vec<_>, _>>()?;
            lines.push((name.to_owned(), values));
        }
        for (name, line) in &lines {
            let mean = line.iter().sum::<f64>() / 3.0;
            println!("{name:<46} mean {mean:.4}  per seed {line:.4?}");
        }
        let mpc_line = |name: &str, results: Vec<LoopResult>| {
            let mean = results.iter().map(|r| r.mean_abs_deg).sum::<f64>() / 3.0;
            println!(
                "{name:<46} mean {mean:.4}  per seed {:.4?}",
                results.iter().map(|r| r.mean_abs_deg).collect::<Vec<_>>(),
            );
            println!(
                "    max |theta| {:.3?}, saturated {:.3?}, MPC {:.2?} ms/step over {:?} steps, \
                 controller call median {:.0?} us p99 {:.0?} us, numerical errors {:?}",
                results.iter().map(|r| r.max_abs_deg).collect::<Vec<_>>(),
                results.iter().map(|r| r.saturated).collect::<Vec<_>>(),
                results.iter().map(|r| r.mpc_ms).collect::<Vec<_>>(),
                results.iter().map(|r| r.mpc_steps).collect::<Vec<_>>(),
                results.iter().map(|r| r.call_us_median).collect::<Vec<_>>(),
                results.iter().map(|r| r.call_us_p99).collect::<Vec<_>>(),
                results.iter().map(|r| r.numerical).collect::<Vec<_>>(),
            );
            println!(
                "    gyro-integrated mean |angle| {:.4?}, MPC from t = {:.2?} s, largest |theta| \
                 at t = {:.2?} s, base-rate forecast RMSE 1 / {HORIZON} steps ahead {:.3?} deg/s",
                results
                    .iter()
                    .map(|r| r.gyro_mean_abs_deg)
                    .collect::<Vec<_>>(),
                results.iter().map(|r| r.first_mpc_s).collect::<Vec<_>>(),
                results.iter().map(|r| r.max_at_s).collect::<Vec<_>>(),
                results.iter().map(|r| r.forecast_rmse).collect::<Vec<_>>(),
            );
        };
        let big = MpcTuning {
            samples: 400,
            ..tuning
        };
        type Run<'a> = Box<dyn Fn(u64) -> Result<LoopResult, AnyError> + 'a>;
        let runs: Vec<(&str, Run)> = vec![
            (
                "EM-MPC on linear + 16 trees",
                Box::new(|seed| closed_loop(hybrid.clone(), tuning, condition, seed)),
            ),
            (
                "EM-MPC on linear + tanh/cube",
                Box::new(|seed| closed_loop(linear.clone(), tuning, condition, seed)),
            ),
            (
                gbdt_label.as_str(),
                Box::new(|seed| closed_loop(paper.clone(), tuning, condition, seed)),
            ),
            (
                "EM-MPC on re-identified hybrid",
                Box::new(|seed| closed_loop(reidentified.clone(), tuning, condition, seed)),
            ),
            (
                "same, M_s = 400: linear + 16 trees",
                Box::new(|seed| closed_loop(hybrid.clone(), big, condition, seed)),
            ),
            (
                "same, M_s = 400: re-identified hybrid",
                Box::new(|seed| closed_loop(reidentified.clone(), big, condition, seed)),
            ),
        ];
        for (name, run) in runs {
            if quick && name.contains("GBDT") {
                continue;
            }
            let results = (1..=3).map(run).collect::<Result<Vec<_>, _>>()?;
            mpc_line(name, results);
        }
    }
    Ok(())
}
