//! Random draws: statistics of the gyro errors, determinism per seed, the documented order.

use super::common::{SEED, simulator};
use inertial_platform::plant::gyro::{ButterworthCoefficients, GYRO_RATE_HZ};
use inertial_platform::plant::{
    GyroParams, GyroReadings, NoiseSettings, Plant, PlantParams, Simulator, VibrationCondition,
};

fn run(sim: &mut Simulator, steps: usize) -> Vec<GyroReadings> {
    (0..steps)
        .map(|k| sim.step(50.0 + (k % 7) as f64).unwrap())
        .collect()
}

fn std_dev(values: &[f64]) -> f64 {
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
}

/// Sum of the squared impulse response of the gyro filter: the filter's white-noise power gain.
fn filter_power_gain() -> f64 {
    let c = ButterworthCoefficients::low_pass(GyroParams::default().cutoff_hz, GYRO_RATE_HZ);
    let (mut x, mut y) = ([0.0_f64; 2], [0.0_f64; 2]);
    let mut sum = 0.0;
    for n in 0..5000 {
        let r = if n == 0 { 1.0 } else { 0.0 };
        let out = c.numerator[0] * r + c.numerator[1] * x[0] + c.numerator[2] * x[1]
            - c.denominator[0] * y[0]
            - c.denominator[1] * y[1];
        x = [r, x[0]];
        y = [out, y[0]];
        sum += out * out;
    }
    sum
}

#[test]
fn white_noise_has_the_specified_level_after_the_filter() {
    let noise = NoiseSettings {
        white_noise: true,
        sensor_errors: false,
    };
    let gyro = GyroParams::default();
    let per_sample_sd = gyro.noise_density * GYRO_RATE_HZ.sqrt();
    let expected =
        (per_sample_sd.powi(2) * filter_power_gain() + gyro.quantum.powi(2) / 12.0).sqrt();
    let (mut base, mut platform) = (Vec::new(), Vec::new());
    for seed in 0..3 {
        // No vibration and no drive: the platform is still, the readings are pure noise.
        let mut sim = Simulator::new(
            PlantParams {
                motor_on: false,
                ..PlantParams::default()
            },
            VibrationCondition::new(0.0, 0.0),
            noise,
            SEED + seed,
        )
        .unwrap();
        for (k, r) in (0..700).map(|_| sim.step(50.0).unwrap()).enumerate() {
            if k >= 25 {
                platform.push(r.y_p);
                base.push(r.base_rate());
            }
        }
    }
    for (name, values) in [("platform", &platform), ("base", &base)] {
        let sd = std_dev(values);
        assert!(
            (sd / expected - 1.0).abs() < 0.06,
            "{name}: sd {sd}, expected {expected}"
        );
    }
}

#[test]
fn turn_on_bias_and_scale_factor_follow_their_distributions() {
    let gyro = GyroParams::default();
    let (mut bias, mut scale) = (Vec::new(), Vec::new());
    let mut cross = 0.0;
    let seeds = 400;
    for seed in 0..seeds {
        let sim = simulator(8.0, 4.8, NoiseSettings::ON, seed);
        let [p, b] = sim.gyro_errors();
        bias.extend([p.0, b.0]);
        scale.extend([p.1, b.1]);
        cross += p.0 * b.0;
        assert_eq!((p.2, b.2), (0.0, 0.0), "the drift starts at 0");
    }
    let n = bias.len() as f64;
    let bias_sd = std_dev(&bias);
    let scale_sd = std_dev(&scale);
    // 800 draws: the sample sd is within about 2.5% (1 sigma); allow 4 sigma.
    assert!(
        (bias_sd / gyro.bias_sd - 1.0).abs() < 0.1,
        "bias sd {bias_sd}"
    );
    assert!(
        (scale_sd / gyro.scale_factor_sd - 1.0).abs() < 0.1,
        "sf sd {scale_sd}"
    );
    assert!((bias.iter().sum::<f64>() / n).abs() < 4.0 * gyro.bias_sd / n.sqrt());
    let correlation = cross / seeds as f64 / gyro.bias_sd.powi(2);
    assert!(
        correlation.abs() < 0.2,
        "platform and base biases are independent: {correlation}"
    );
}

#[test]
fn quiet_period_readings_average_to_the_turn_on_bias() {
    for seed in 0..5 {
        let mut sim = simulator(8.0, 4.8, NoiseSettings::ON, SEED + seed);
        let [(bias_p, _, _), (bias_b, _, _)] = sim.gyro_errors();
        // Zero drive: the platform stays still apart from settling on its unbalance.
        let readings: Vec<GyroReadings> = (0..94).map(|_| sim.step(50.0).unwrap()).collect();
        let mean_p = readings[10..].iter().map(|r| r.y_p).sum::<f64>() / 84.0;
        let mean_b = readings[10..].iter().map(|r| r.base_rate()).sum::<f64>() / 84.0;
        // Noise sd about 0.05 per reading -> mean within about 0.02; the platform also moves a
        // little while the motor settles.
        assert!(
            (mean_p - bias_p).abs() < 0.03,
            "seed {seed}: {mean_p} vs {bias_p}"
        );
        assert!(
            (mean_b - bias_b).abs() < 0.03,
            "seed {seed}: {mean_b} vs {bias_b}"
        );
    }
}

#[test]
fn gauss_markov_drift_reaches_its_stationary_spread() {
    // A short correlation time so the drift becomes stationary within a 2 s run.
    let gyro = GyroParams {
        drift_tau_s: 0.1,
        drift_sd: 0.05,
        ..GyroParams::default()
    };
    let params = PlantParams {
        gyro,
        ..PlantParams::default()
    };
    let noise = NoiseSettings {
        white_noise: false,
        sensor_errors: true,
    };
    let mut drift = Vec::new();
    for seed in 0..300 {
        let mut sim =
            Simulator::new(params, VibrationCondition::new(0.0, 0.0), noise, seed).unwrap();
        for _ in 0..100 {
            sim.step(50.0).unwrap();
        }
        let [p, b] = sim.gyro_errors();
        drift.extend([p.2, b.2]);
    }
    let sd = std_dev(&drift);
    assert!((sd / gyro.drift_sd - 1.0).abs() < 0.12, "drift sd {sd}");
}

#[test]
fn phase_is_uniform_unless_given() {
    let phases: Vec<f64> = (0..400)
        .map(|seed| {
            simulator(8.0, 4.8, NoiseSettings::ON, seed)
                .base_motion()
                .phase_rad()
        })
        .collect();
    assert!(
        phases
            .iter()
            .all(|p| (0.0..std::f64::consts::TAU).contains(p))
    );
    let mean = phases.iter().sum::<f64>() / phases.len() as f64;
    // Uniform on [0, 2 pi): sd of the mean = 1.81 / sqrt(400) = 0.09.
    assert!((mean - std::f64::consts::PI).abs() < 0.4, "{mean}");
    let given = VibrationCondition::new(8.0, 4.8).with_phase(1.25);
    let sim = Simulator::new(PlantParams::default(), given, NoiseSettings::ON, 3).unwrap();
    assert_eq!(sim.base_motion().phase_rad(), 1.25);
}

#[test]
fn a_given_phase_does_not_shift_the_other_draws() {
    let drawn = simulator(8.0, 4.8, NoiseSettings::ON, SEED);
    let phase = drawn.base_motion().phase_rad();
    let condition = VibrationCondition::new(8.0, 4.8).with_phase(phase);
    let mut given =
        Simulator::new(PlantParams::default(), condition, NoiseSettings::ON, SEED).unwrap();
    assert_eq!(drawn.gyro_errors(), given.gyro_errors());
    let mut drawn = drawn;
    assert_eq!(run(&mut drawn, 200), run(&mut given, 200));
}

#[test]
fn runs_are_deterministic_per_seed() {
    let mut a = simulator(6.0, 4.8, NoiseSettings::ON, SEED);
    let mut b = simulator(6.0, 4.8, NoiseSettings::ON, SEED);
    let mut c = simulator(6.0, 4.8, NoiseSettings::ON, SEED + 1);
    let (ra, rb, rc) = (run(&mut a, 300), run(&mut b, 300), run(&mut c, 300));
    assert_eq!(ra, rb);
    assert_ne!(ra, rc);
    assert_eq!(a.truth().unwrap(), b.truth().unwrap());
    // reset(seed) is the same as a fresh simulator with that seed.
    c.reset(SEED);
    assert_eq!(c.steps_taken(), 0);
    assert_eq!(run(&mut c, 300), ra);
    assert_eq!(c.truth().unwrap(), a.truth().unwrap());
}

#[test]
fn noise_free_runs_do_not_depend_on_the_seed() {
    let condition = VibrationCondition::new(6.0, 4.8).with_phase(0.3);
    let mut a = Simulator::new(PlantParams::default(), condition, NoiseSettings::OFF, 1).unwrap();
    let mut b = Simulator::new(PlantParams::default(), condition, NoiseSettings::OFF, 2).unwrap();
    assert_eq!(run(&mut a, 200), run(&mut b, 200));
}

#[test]
fn non_finite_commands_are_rejected_without_changing_the_state() {
    let mut sim = simulator(6.0, 4.8, NoiseSettings::ON, SEED);
    run(&mut sim, 10);
    let before = sim.clone();
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        assert!(matches!(
            sim.step(bad),
            Err(inertial_platform::Error::NonFiniteCommand { .. })
        ));
    }
    assert_eq!(sim.steps_taken(), 10);
    let mut before = before;
    assert_eq!(sim.step(55.0).unwrap(), before.step(55.0).unwrap());
    // Out-of-range commands are clamped, as the spec says.
    let mut clamped = sim.clone();
    assert_eq!(sim.step(1e9).unwrap(), clamped.step(60.0).unwrap());
}
