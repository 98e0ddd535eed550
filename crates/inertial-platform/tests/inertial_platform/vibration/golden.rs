//! Against the reference model: the golden plant trajectories (`tests/data/golden/*.csv`, copied
//! unchanged from the design folder; noise and sensor errors off, phase 0) hold its base-gyro
//! reading (`y_platform_dps + y_base_rel_dps`) and the true base angle at every step.

use std::f64::consts::TAU;

use inertial_platform::vibration::{
    HorizonForecast, VibrationEstimator, VibrationSettings, VibrationStatus,
};

use super::signal::{Scenario, Trace};

const FILES: [&str; 5] = [
    "motor_off_A6_f4.8.csv",
    "open_loop_pwm_A8_f4.8.csv",
    "pid_A5_f3.2.csv",
    "pid_A6_f4.8.csv",
    "pid_saturating_A8_f4.8.csv",
];

struct Golden {
    amplitude_deg: f64,
    frequency_hz: f64,
    /// `y_p + y_b` per step, deg/s.
    base_reading_dps: Vec<f64>,
    /// True base angle at the end of each step, deg.
    base_angle_deg: Vec<f64>,
}

fn header_value(line: &str, key: &str) -> f64 {
    line.split_whitespace()
        .find_map(|field| field.strip_prefix(key)?.strip_prefix('='))
        .unwrap_or_else(|| panic!("header lacks {key}: {line}"))
        .parse()
        .expect("numeric header value")
}

fn load(name: &str) -> Golden {
    let path = format!("{}/tests/data/golden/{name}", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let mut lines = text.lines();
    let condition = lines.next().expect("condition line");
    let mut golden = Golden {
        amplitude_deg: header_value(condition, "A_deg"),
        frequency_hz: header_value(condition, "f_hz"),
        base_reading_dps: Vec::new(),
        base_angle_deg: Vec::new(),
    };
    assert_eq!(header_value(condition, "phase_rad"), 0.0);
    let columns: Vec<&str> = lines
        .find(|l| !l.starts_with('#'))
        .expect("column header")
        .split(',')
        .collect();
    let column = |name: &str| columns.iter().position(|c| *c == name).expect(name);
    let (yp, yb, theta_b) = (
        column("y_platform_dps"),
        column("y_base_rel_dps"),
        column("theta_base_deg"),
    );
    for line in lines {
        let row: Vec<f64> = line
            .split(',')
            .map(|v| v.parse().expect("number"))
            .collect();
        golden.base_reading_dps.push(row[yp] + row[yb]);
        golden.base_angle_deg.push(row[theta_b]);
    }
    assert_eq!(golden.base_reading_dps.len(), 700, "{name}");
    golden
}

/// With noise and sensor errors off, the test-signal generator reproduces the reference model's
/// base gyro at every step (up to rounding, far below the 1/65.5 deg/s quantum), so the
/// accuracy tests run on the reference model's signal plus the spec's noise.
#[test]
fn test_signal_generator_matches_the_reference_base_gyro() {
    for name in FILES {
        let golden = load(name);
        let mut scenario = Scenario::steady(golden.amplitude_deg, golden.frequency_hz, 0);
        scenario.noise = false;
        scenario.sensor_errors = false;
        scenario.phase_rad = Some(0.0);
        let trace = Trace::generate(&scenario);
        for (k, (&ours, &theirs)) in trace
            .readings_dps
            .iter()
            .zip(&golden.base_reading_dps)
            .enumerate()
        {
            assert!(
                (ours - theirs).abs() <= 1e-9,
                "{name} k {k}: {ours} vs {theirs}"
            );
            let angle = trace.angle(Trace::time(k));
            assert!(
                (angle - golden.base_angle_deg[k]).abs() < 1e-9,
                "{name} k {k}"
            );
        }
    }
}

/// On the reference model's own readings: frequency, amplitude, and the base-angle forecast
/// 6 steps ahead against its true base angle.
#[test]
fn estimates_and_forecasts_on_the_reference_readings() {
    const HORIZON: usize = 6;
    let mut estimator = VibrationEstimator::new(VibrationSettings::default()).expect("valid");
    let window_len = estimator.settings().window_len;
    let mut forecast = HorizonForecast::new(HORIZON + 1);
    for name in FILES {
        let golden = load(name);
        let (amplitude, frequency) = (golden.amplitude_deg, golden.frequency_hz);
        let first = 224; // reading at t = 4.5 s
        let (mut angle_sq, mut rate_phase_sq, mut count) = (0.0, 0.0, 0.0);
        for last in first..golden.base_reading_dps.len() - HORIZON {
            let window = &golden.base_reading_dps[last + 1 - window_len..=last];
            let e = estimator.estimate_window(window).expect("finite");
            assert_eq!(e.status, VibrationStatus::Locked, "{name} k {last}");
            assert!(
                (e.frequency_hz - frequency).abs() / frequency < 1e-4,
                "{name} k {last}"
            );
            assert!(
                (e.amplitude_deg - amplitude).abs() / amplitude < 1e-3,
                "{name} k {last}"
            );
            e.forecast_into(&mut forecast);
            let truth = golden.base_angle_deg[last + HORIZON];
            angle_sq += (forecast.angle_deg()[HORIZON] - truth).powi(2);
            // The angle's phase at the last sample, from the golden angle and its known form.
            let t_last = 0.02 * (last + 1) as f64;
            let true_phase = (TAU * frequency * (t_last - 2.0)).rem_euclid(TAU);
            let d = (e.phase_rad - true_phase).rem_euclid(TAU);
            rate_phase_sq += d.min(TAU - d).powi(2);
            count += 1.0;
        }
        let angle_rms = (angle_sq / count).sqrt() / amplitude;
        let phase_rms = (rate_phase_sq / count).sqrt();
        println!("{name}: forecast angle RMS / A {angle_rms:.2e}, phase RMS {phase_rms:.2e} rad");
        assert!(angle_rms < 1e-3, "{name}: {angle_rms}");
        assert!(phase_rms < 1e-3, "{name}: {phase_rms}");
    }
}
