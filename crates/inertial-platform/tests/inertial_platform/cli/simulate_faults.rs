//! `simulate` with the config file's `[[faults]]` tables: injected together in the one run
//! (they may overlap, on both gyros, from t = 0 to the end), where before they were read and
//! silently ignored. Every command stays finite and in [40, 60], and the trajectory is the
//! same for any thread count.

use super::common::{run, s, scratch, small_model, success};

/// Overlapping faults on both gyros: a base dropout from t = 0, a platform NaN overlapped by a
/// stuck base gyro, one spike of a single step, an intermittent platform delay, and a base
/// bias step lasting to the end of the run (6 s).
const FAULTS: &str = r#"
[[faults]]
kind = "dropout"
gyro = "base"
start-s = 0.0
end-s = 0.1

[[faults]]
kind = "nan"
gyro = "platform"
start-s = 3.0
end-s = 3.4

[[faults]]
kind = "stuck"
gyro = "base"
start-s = 3.2
end-s = 4.0

[[faults]]
kind = "spike"
gyro = "platform"
start-s = 4.5
end-s = 4.52
magnitude-dps = 900.0
probability = 1.0
seed = 5

[[faults]]
kind = "delay"
gyro = "platform"
start-s = 4.6
end-s = 5.6
delay-steps = 4
intermittent = { on-s = 0.2, off-s = 0.3 }

[[faults]]
kind = "bias-step"
gyro = "base"
start-s = 5.0
end-s = 6.0
magnitude-dps = 3.0
"#;

/// The rows of `trajectory.csv` in `dir` as (t_end_s, u_pwm, y_p_dps field).
fn trajectory(dir: &std::path::Path) -> Vec<(f64, f64, String)> {
    let text = std::fs::read_to_string(dir.join("trajectory.csv")).expect("trajectory");
    text.lines()
        .skip(1)
        .map(|line| {
            let f: Vec<&str> = line.split(',').collect();
            (
                f[1].parse().unwrap(),
                f[2].parse().unwrap(),
                f[3].to_owned(),
            )
        })
        .collect()
}

fn simulate(dir: &std::path::Path, config: Option<&std::path::Path>, extra: &[&str]) -> String {
    let mut args = vec![
        "simulate",
        "--duration",
        "6",
        "--seed",
        "2",
        "--out",
        s(dir),
    ];
    if let Some(config) = config {
        args.extend(["--config", s(config)]);
    }
    args.extend(extra);
    success(&run(&args));
    std::fs::read_to_string(dir.join("trajectory.csv")).unwrap()
}

#[test]
fn the_config_files_faults_are_injected_together_and_every_command_stays_valid() {
    let dir = scratch("simulate-faults");
    let config = dir.join("faults.toml");
    std::fs::write(&config, FAULTS).unwrap();
    let pid = [
        "--controller",
        "pid",
        "--kp",
        "4.362",
        "--ki",
        "0.0021",
        "--kd",
        "0.18",
    ];
    let clean = trajectory(&{
        let d = dir.join("clean");
        simulate(&d, None, &pid);
        d
    });
    let faulty_dir = dir.join("pid");
    simulate(&faulty_dir, Some(&config), &pid);
    let faulty = trajectory(&faulty_dir);
    assert_eq!(faulty.len(), 300);
    let at = |rows: &[(f64, f64, String)], t: f64| {
        rows.iter()
            .find(|r| (r.0 - t).abs() < 1e-9)
            .unwrap()
            .2
            .clone()
    };
    // The platform reading is NaN inside the NaN fault and finite outside every fault.
    assert_eq!(at(&faulty, 3.2), "NaN");
    assert_ne!(at(&clean, 3.2), "NaN");
    assert_eq!(at(&faulty, 2.0), at(&clean, 2.0));
    for (t, u, _) in &faulty {
        assert!(
            u.is_finite() && (40.0..=60.0).contains(u),
            "u = {u} at {t} s"
        );
    }
    // The EM-MPC on the same schedule: valid commands, identical for 1 and 3 threads.
    let model = small_model();
    let mpc = ["--controller", "em-mpc", "--model", s(model)];
    let one = simulate(
        &dir.join("mpc-1"),
        Some(&config),
        &[&mpc[..], &["--threads", "1"]].concat(),
    );
    let three = simulate(
        &dir.join("mpc-3"),
        Some(&config),
        &[&mpc[..], &["--threads", "3"]].concat(),
    );
    assert!(
        one == three,
        "the trajectories differ between 1 and 3 threads"
    );
    for (t, u, _) in trajectory(&dir.join("mpc-1")) {
        assert!(
            u.is_finite() && (40.0..=60.0).contains(&u),
            "u = {u} at {t} s"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}
