//! The synthetic plant family, the main model identified at one condition, and helpers.

use rand::Rng;
use sampo_core::SampleRng;
use sampo_core::compensation::ConditionData;
use sampo_core::learned::{
    FeatureSpec, LinearModel, LinearParams, NarxDynamics, NarxState, NonlinearFeature, Recording,
    Signal, Target, build_training_set,
};
use sampo_core::{
    BoxRate, ControllerSettings, Cost, Dynamics, FullGaussian, GaussianSettings, InputBounds,
    McEmSettings, Problem, QuadraticTracking, RecedingHorizon, SafetyNet, SigmoidRankElites,
};

/// The seed of every random draw in these tests.
pub const SEED: u64 = 0xc03e_45a7;

/// A seeded generator for stream `stream`.
pub fn rng(stream: u64) -> SampleRng {
    SampleRng::from_seed_u64(SEED ^ stream.wrapping_mul(0x9e37_79b9_7f4a_7c15))
}

/// One member of the family: the condition `(a, w)` (think vibration amplitude and frequency)
/// changes the input gain and adds an offset; `gain_factor` scales the gain (a parameter
/// change at a fixed condition) and `offset` is added to every step (a bias).
#[derive(Clone, Copy, Debug)]
pub struct Plant {
    pub a: f64,
    pub w: f64,
    pub gain_factor: f64,
    pub offset: f64,
}

/// The condition the main model is identified at.
pub const MAIN: Plant = Plant::at(1.0, 1.0);

impl Plant {
    pub const fn at(a: f64, w: f64) -> Self {
        Self {
            a,
            w,
            gain_factor: 1.0,
            offset: 0.0,
        }
    }

    /// The condition's features.
    pub fn features(&self) -> [f64; 2] {
        [self.a, self.w]
    }

    /// `y(t+1)` without noise.
    pub fn next(&self, y: f64, u: f64) -> f64 {
        let gain = (0.5 + 0.15 * self.a - 0.02 * self.a * self.a) * self.gain_factor;
        0.8 * y + gain * (1.5 * u).tanh() + 0.1 * self.a - 0.04 * self.w * self.w + self.offset
    }
}

/// Process noise on every recorded step.
pub const NOISE: f64 = 0.005;

/// A recording of `len` steps under a random staircase input in `[-2, 2]` (held 3 steps),
/// with process noise: `(outputs, inputs)`.
pub fn record(plant: &Plant, len: usize, r: &mut SampleRng) -> (Vec<f64>, Vec<f64>) {
    let mut u = Vec::with_capacity(len);
    while u.len() < len {
        let v = r.random_range(-2.0..=2.0);
        for _ in 0..3.min(len - u.len()) {
            u.push(v);
        }
    }
    let mut y = vec![0.0; len];
    for t in 0..len - 1 {
        y[t + 1] = plant.next(y[t], u[t]) + NOISE * r.standard_normal();
    }
    (y, u)
}

/// `y(k+1)` from `y(k)` and `u(k)`.
pub fn spec() -> FeatureSpec {
    FeatureSpec {
        output: Signal::lags("y", 1),
        inputs: vec![Signal::lags("u", 1)],
        exogenous: vec![],
        target: Target::Absolute,
    }
}

/// The main model: least squares with a `tanh(1.5 u)` feature, on data at [`MAIN`] only.
pub fn main_model() -> NarxDynamics<LinearModel> {
    let (y, u) = record(&MAIN, 2000, &mut rng(1));
    let data = build_training_set(
        &spec(),
        &[Recording {
            outputs: &y,
            inputs: &u,
            exogenous: &[],
        }],
    )
    .unwrap();
    let model = LinearParams {
        nonlinear: NonlinearFeature::tanh_scales(1, &[1.5]),
        ..LinearParams::default()
    }
    .fit(&data.features, &data.targets)
    .unwrap();
    NarxDynamics::new(spec(), model).unwrap()
}

/// The training conditions of the compensation: a 3 x 3 grid around the main condition.
pub fn training_grid() -> Vec<Plant> {
    let mut out = Vec::new();
    for a in [0.5, 1.5, 2.5] {
        for w in [0.5, 1.5, 2.5] {
            out.push(Plant::at(a, w));
        }
    }
    out
}

/// Per training condition: its features, the inputs and the main model's one-step residuals.
pub struct ResidualData {
    pub features: Vec<[f64; 2]>,
    pub inputs: Vec<Vec<f64>>,
    pub residuals: Vec<Vec<f64>>,
}

impl ResidualData {
    pub fn collect(model: &NarxDynamics<LinearModel>, plants: &[Plant], len: usize) -> Self {
        let mut out = Self {
            features: Vec::new(),
            inputs: Vec::new(),
            residuals: Vec::new(),
        };
        for (i, plant) in plants.iter().enumerate() {
            let (y, u) = record(plant, len, &mut rng(100 + i as u64));
            let predicted: Vec<f64> = (0..len - 1).map(|t| predict(model, y[t], u[t])).collect();
            out.features.push(plant.features());
            out.inputs.push(u[..len - 1].to_vec());
            out.residuals
                .push((0..len - 1).map(|t| y[t + 1] - predicted[t]).collect());
        }
        out
    }

    pub fn conditions(&self) -> Vec<ConditionData<'_>> {
        (0..self.features.len())
            .map(|c| ConditionData {
                features: &self.features[c],
                inputs: &self.inputs[c],
                residuals: &self.residuals[c],
            })
            .collect()
    }
}

/// The main model's one-step prediction (no compensation).
pub fn predict(model: &NarxDynamics<LinearModel>, y: f64, u: f64) -> f64 {
    use sampo_core::Dynamics;
    let mut s = model.constant_state(y, &[0.0], &[]).unwrap();
    model.step(&mut s, &[u], 0, &sampo_core::Forecast::none());
    s.output()
}

/// Root mean square.
pub fn rms(v: &[f64]) -> f64 {
    (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt()
}

/// A receding-horizon controller at the paper's settings (N = 6, M_s = 50, M_I = 5) driving the
/// model's output to 1 with inputs in [-2, 2], on `dynamics`, with `batch_size` samples per
/// batch.
pub fn tracking_controller<D: Dynamics<State = NarxState>>(
    dynamics: D,
    batch_size: usize,
) -> RecedingHorizon<D, impl Cost<NarxState>, BoxRate, FullGaussian, SigmoidRankElites> {
    let horizon = 6;
    let mut cost = QuadraticTracking::new(
        |x: &NarxState, out: &mut [f64]| out[0] = x.output(),
        vec![1.0],
        vec![0.001],
        vec![0.0],
        horizon,
    )
    .unwrap();
    cost.reference_mut().fill(1.0);
    let bounds = InputBounds::uniform(1, -2.0, 2.0).unwrap();
    RecedingHorizon::new(
        Problem {
            dynamics,
            cost,
            constraint: BoxRate::new(bounds.clone()),
        },
        FullGaussian::new(GaussianSettings {
            horizon,
            initial_mean: vec![0.0],
            initial_variance: vec![0.05],
            min_variance: 1e-6,
        })
        .unwrap(),
        SigmoidRankElites::default(),
        SafetyNet::new(bounds, vec![0.0]).unwrap(),
        ControllerSettings {
            optimizer: McEmSettings {
                seed: SEED,
                batch_size,
                ..McEmSettings::default()
            },
            ..ControllerSettings::default()
        },
    )
    .unwrap()
}
