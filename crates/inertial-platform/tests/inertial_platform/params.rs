//! Every validation rule is a typed error naming its field.

use inertial_platform::Error;
use inertial_platform::control::{Hold, MetricWindow, Pid, PidGains, RunSettings};
use inertial_platform::estimate::{GyroIntegrator, GyroIntegratorSettings};
use inertial_platform::plant::{
    GyroParams, NoiseSettings, PlantParams, Simulator, VibrationCondition,
};

fn field_of(result: Result<(), Error>) -> String {
    match result {
        Err(Error::InvalidSetting(setting)) => setting.field(),
        other => panic!("expected InvalidSetting, got {other:?}"),
    }
}

fn plant_field(edit: impl Fn(&mut PlantParams)) -> String {
    let mut p = PlantParams::default();
    edit(&mut p);
    let via_new =
        Simulator::new(p, VibrationCondition::default(), NoiseSettings::ON, 1).map(|_| ());
    let field = field_of(p.validate());
    assert_eq!(field_of(via_new), field, "Simulator::new must validate");
    field
}

type Setter = fn(&mut PlantParams, f64);

/// Every plant field with its name and a setter.
fn all_fields() -> Vec<(&'static str, Setter)> {
    vec![
        ("inertia", |p, v| p.inertia = v),
        ("coulomb_torque", |p, v| p.coulomb_torque = v),
        ("static_torque", |p, v| p.static_torque = v),
        ("stribeck_velocity", |p, v| p.stribeck_velocity = v),
        ("bristle_stiffness", |p, v| p.bristle_stiffness = v),
        ("bristle_damping", |p, v| p.bristle_damping = v),
        ("viscous_friction", |p, v| p.viscous_friction = v),
        ("cable_stiffness", |p, v| p.cable_stiffness = v),
        ("cable_stiffening", |p, v| p.cable_stiffening = v),
        ("cable_damping", |p, v| p.cable_damping = v),
        ("mass_offset_horizontal", |p, v| {
            p.mass_offset_horizontal = v
        }),
        ("mass_offset_below", |p, v| p.mass_offset_below = v),
        ("pivot_d", |p, v| p.pivot_d = v),
        ("pivot_h", |p, v| p.pivot_h = v),
        ("resistance", |p, v| p.resistance = v),
        ("inductance", |p, v| p.inductance = v),
        ("torque_constant", |p, v| p.torque_constant = v),
        ("bus_voltage", |p, v| p.bus_voltage = v),
        ("deadband_pwm", |p, v| p.deadband_pwm = v),
        ("dead_time_voltage", |p, v| p.dead_time_voltage = v),
        ("current_limit", |p, v| p.current_limit = v),
        ("cogging_torque", |p, v| p.cogging_torque = v),
        ("cogging_periods", |p, v| p.cogging_periods = v),
        ("command_latency_s", |p, v| p.command_latency_s = v),
        ("gyro.cutoff_hz", |p, v| p.gyro.cutoff_hz = v),
        ("gyro.noise_density", |p, v| p.gyro.noise_density = v),
        ("gyro.bias_sd", |p, v| p.gyro.bias_sd = v),
        ("gyro.scale_factor_sd", |p, v| p.gyro.scale_factor_sd = v),
        ("gyro.drift_sd", |p, v| p.gyro.drift_sd = v),
        ("gyro.drift_tau_s", |p, v| p.gyro.drift_tau_s = v),
        ("gyro.quantum", |p, v| p.gyro.quantum = v),
        ("gyro.range", |p, v| p.gyro.range = v),
    ]
}

#[test]
fn defaults_are_valid() {
    PlantParams::default().validate().unwrap();
    GyroParams::default().validate().unwrap();
    VibrationCondition::default().validate().unwrap();
    RunSettings::default().validate().unwrap();
}

#[test]
fn every_field_rejects_non_finite_values() {
    for (name, set) in all_fields() {
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            assert_eq!(plant_field(|p| set(p, bad)), name, "{name} = {bad}");
        }
    }
}

#[test]
fn strictly_positive_fields_reject_zero_and_negatives() {
    for name in [
        "inertia",
        "stribeck_velocity",
        "bristle_stiffness",
        "resistance",
        "inductance",
        "torque_constant",
        "bus_voltage",
        "current_limit",
        "coulomb_torque",
        "gyro.cutoff_hz",
        "gyro.drift_tau_s",
        "gyro.quantum",
        "gyro.range",
    ] {
        let set = all_fields()
            .into_iter()
            .find(|(n, _)| *n == name)
            .unwrap()
            .1;
        assert_eq!(plant_field(|p| set(p, 0.0)), name, "{name} = 0");
        assert_eq!(plant_field(|p| set(p, -1.0)), name, "{name} = -1");
    }
}

#[test]
fn non_negative_fields_accept_zero_and_reject_negatives() {
    for name in [
        "bristle_damping",
        "viscous_friction",
        "cable_stiffness",
        "cable_stiffening",
        "cable_damping",
        "deadband_pwm",
        "dead_time_voltage",
        "cogging_torque",
        "cogging_periods",
        "command_latency_s",
        "gyro.noise_density",
        "gyro.bias_sd",
        "gyro.scale_factor_sd",
        "gyro.drift_sd",
    ] {
        let set = all_fields()
            .into_iter()
            .find(|(n, _)| *n == name)
            .unwrap()
            .1;
        let mut p = PlantParams::default();
        set(&mut p, 0.0);
        p.validate()
            .unwrap_or_else(|e| panic!("{name} = 0 rejected: {e}"));
        assert_eq!(plant_field(|p| set(p, -1e-9)), name, "{name} < 0");
    }
}

#[test]
fn relational_rules() {
    // Tstat < Tc.
    assert_eq!(
        plant_field(|p| p.static_torque = 0.5 * p.coulomb_torque),
        "static_torque"
    );
    plant_field_ok(|p| p.static_torque = p.coulomb_torque);
    // tio >= control step, udb >= 10, cut-off >= Nyquist.
    assert_eq!(
        plant_field(|p| p.command_latency_s = 0.02),
        "command_latency_s"
    );
    plant_field_ok(|p| p.command_latency_s = 0.0199);
    assert_eq!(plant_field(|p| p.deadband_pwm = 10.0), "deadband_pwm");
    plant_field_ok(|p| p.deadband_pwm = 9.99);
    assert_eq!(plant_field(|p| p.gyro.cutoff_hz = 500.0), "gyro.cutoff_hz");
    plant_field_ok(|p| p.gyro.cutoff_hz = 499.0);
}

fn plant_field_ok(edit: impl Fn(&mut PlantParams)) {
    let mut p = PlantParams::default();
    edit(&mut p);
    p.validate().unwrap();
}

#[test]
fn the_message_names_field_value_and_rule() {
    let p = PlantParams {
        inductance: -2.0,
        ..PlantParams::default()
    };
    let message = p.validate().unwrap_err().to_string();
    assert_eq!(message, "invalid value -2 for `inductance`: must be > 0");
}

#[test]
fn condition_rules() {
    let check = |c: VibrationCondition| field_of(c.validate());
    assert_eq!(
        check(VibrationCondition::new(-1.0, 4.8)),
        "condition.amplitude_deg"
    );
    assert_eq!(
        check(VibrationCondition::new(f64::NAN, 4.8)),
        "condition.amplitude_deg"
    );
    assert_eq!(
        check(VibrationCondition::new(8.0, -4.8)),
        "condition.frequency_hz"
    );
    assert_eq!(
        check(VibrationCondition::new(8.0, f64::INFINITY)),
        "condition.frequency_hz"
    );
    assert_eq!(
        check(VibrationCondition::new(8.0, 4.8).with_phase(f64::NAN)),
        "condition.phase_rad"
    );
    let bad = VibrationCondition::new(8.0, -1.0);
    let err = Simulator::new(PlantParams::default(), bad, NoiseSettings::ON, 1).unwrap_err();
    assert_eq!(field_of(Err(err)), "condition.frequency_hz");
}

#[test]
fn controller_and_run_rules() {
    let gains = |kp, ki, kd| Pid::with_gains(PidGains { kp, ki, kd }).map(|_| ());
    assert_eq!(field_of(gains(-0.1, 1.0, 0.1)), "gains.kp");
    assert_eq!(field_of(gains(0.1, f64::NAN, 0.1)), "gains.ki");
    assert_eq!(field_of(gains(0.1, 1.0, f64::INFINITY)), "gains.kd");
    gains(0.0, 0.0, 0.0).unwrap();
    assert_eq!(field_of(Hold::new(39.9).map(|_| ())), "pwm");
    assert_eq!(field_of(Hold::new(f64::NAN).map(|_| ())), "pwm");
    Hold::new(60.0).unwrap();
    let integrator = |s: f64| {
        GyroIntegrator::new(GyroIntegratorSettings {
            sample_period_s: s,
            ..Default::default()
        })
        .map(|_| ())
    };
    assert_eq!(field_of(integrator(0.0)), "sample_period_s");
    let run = |edit: fn(&mut RunSettings)| {
        let mut s = RunSettings::default();
        edit(&mut s);
        field_of(s.validate())
    };
    assert_eq!(run(|s| s.duration_s = 0.001), "duration_s");
    assert_eq!(run(|s| s.duration_s = f64::NAN), "duration_s");
    assert_eq!(
        run(|s| s.metric_window = MetricWindow {
            start_s: -1.0,
            end_s: 14.0
        }),
        "metric_window.start_s"
    );
    assert_eq!(
        run(|s| s.metric_window = MetricWindow {
            start_s: 6.0,
            end_s: 5.0
        }),
        "metric_window.end_s"
    );
    assert_eq!(run(|s| s.duration_s = 4.0), "metric_window.start_s");
}

#[test]
fn settings_read_from_toml_with_defaults_and_reject_unknown_keys() {
    let p: PlantParams = toml::from_str("inertia = 2e-3\n[gyro]\ncutoff_hz = 30.0\n").unwrap();
    assert_eq!(p.inertia, 2e-3);
    assert_eq!(p.gyro.cutoff_hz, 30.0);
    assert_eq!(p.coulomb_torque, PlantParams::default().coulomb_torque);
    let err = toml::from_str::<PlantParams>("inertial = 2e-3\n")
        .unwrap_err()
        .to_string();
    assert!(err.contains("inertial"), "{err}");
    let c: VibrationCondition = toml::from_str("amplitude_deg = 6.0\nphase_rad = 0.5\n").unwrap();
    assert_eq!(c, VibrationCondition::new(6.0, 4.8).with_phase(0.5));
    let round_trip: PlantParams = toml::from_str(&toml::to_string(&p).unwrap()).unwrap();
    assert_eq!(round_trip, p);
}

#[test]
fn vibration_limits_are_typed_errors() {
    use inertial_platform::plant::base::{MAX_AMPLITUDE_DEG, MAX_FREQUENCY_HZ};
    let field = |a: f64, f: f64| field_of(VibrationCondition::new(a, f).validate());
    assert_eq!(
        field(MAX_AMPLITUDE_DEG * 1.001, 4.8),
        "condition.amplitude_deg"
    );
    assert_eq!(field(1e300, 4.8), "condition.amplitude_deg");
    assert_eq!(
        field(8.0, MAX_FREQUENCY_HZ * 1.001),
        "condition.frequency_hz"
    );
    assert_eq!(field(8.0, 1e12), "condition.frequency_hz");
    assert!(
        VibrationCondition::new(MAX_AMPLITUDE_DEG, MAX_FREQUENCY_HZ)
            .validate()
            .is_ok()
    );
}

#[test]
fn run_duration_is_bounded() {
    use inertial_platform::control::MAX_DURATION_S;
    for duration_s in [MAX_DURATION_S + 0.1, 1e9, 1e300] {
        let settings = RunSettings {
            duration_s,
            ..RunSettings::default()
        };
        assert_eq!(field_of(settings.validate()), "duration_s", "{duration_s}");
    }
    let longest = RunSettings {
        duration_s: MAX_DURATION_S,
        ..RunSettings::default()
    };
    assert!(longest.validate().is_ok());
}

#[test]
fn a_metric_window_without_a_control_step_is_an_error() {
    // Passed validation before and gave pwm_min = +inf, pwm_max = -inf.
    let settings = RunSettings {
        duration_s: 6.0,
        metric_window: MetricWindow {
            start_s: 5.99999,
            end_s: 6.0,
        },
        ..RunSettings::default()
    };
    assert_eq!(settings.window_steps(), 0);
    assert_eq!(field_of(settings.validate()), "metric_window.start_s");
    let one_step = RunSettings {
        metric_window: MetricWindow {
            start_s: 5.98,
            end_s: 6.0,
        },
        ..settings
    };
    assert_eq!(one_step.window_steps(), 1);
    let mut plant = Simulator::new(
        PlantParams::default(),
        VibrationCondition::default(),
        NoiseSettings::ON,
        1,
    )
    .unwrap();
    let out = inertial_platform::control::run_closed_loop(
        &mut plant,
        &mut Pid::with_gains(PidGains::default()).unwrap(),
        &one_step,
    )
    .unwrap();
    assert_eq!(out.metrics.window_steps, 1);
    assert!(out.metrics.pwm_min.is_finite() && out.metrics.pwm_max.is_finite());
}

#[test]
fn a_diverging_simulation_is_an_error_not_nan() {
    use inertial_platform::plant::Plant;
    // A stiff cable on a tiny inertia: omega dt = sqrt(1e6 / 1e-6) * 1e-4 = 100, far outside
    // the RK4 stability region, so the state blows up within a few steps.
    let params = PlantParams {
        inertia: 1e-6,
        cable_stiffness: 1e6,
        ..PlantParams::default()
    };
    let mut plant = Simulator::new(params, VibrationCondition::default(), NoiseSettings::OFF, 1)
        .expect("valid parameters");
    let mut error = None;
    for _ in 0..500 {
        match plant.step(55.0) {
            Ok(r) => assert!(r.y_p.is_finite() && r.y_b.is_finite()),
            Err(e) => {
                error = Some(e);
                break;
            }
        }
    }
    assert!(
        matches!(error, Some(Error::NonFiniteState { .. })),
        "{error:?}"
    );
}
