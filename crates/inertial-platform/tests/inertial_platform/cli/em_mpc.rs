//! The EM-MPC options' errors and `--allow-plant-mismatch`, on one small model.

use std::path::PathBuf;

use super::common::{last_line_json, run, s, scratch, small_model as model, success};

fn stderr_of(output: &std::process::Output) -> String {
    String::from_utf8_lossy(&output.stderr).into_owned()
}

/// A rule of the optimiser over two settings names both options, exits 2, and is not called
/// an identification error.
#[test]
fn an_optimiser_rule_over_two_settings_names_both_options() {
    let output = run(&[
        "simulate",
        "--controller",
        "em-mpc",
        "--model",
        s(model()),
        "--mpc-samples",
        "2",
        "--mpc-horizon",
        "1",
        "--duration",
        "2",
    ]);
    let stderr = stderr_of(&output);
    assert_eq!(output.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains(
            "--mpc-alpha with --mpc-samples (config keys em-mpc.mpc-alpha, em-mpc.mpc-samples)"
        ),
        "{stderr}"
    );
    assert!(!stderr.contains("cannot identify"), "{stderr}");
}

/// A deadline below a nanosecond (which would round to none) is refused with the value given.
#[test]
fn a_deadline_below_a_nanosecond_is_refused_with_the_value_given() {
    for (value, shown) in [
        ("1e-300", "1e-300"),
        ("0.0000005", "5e-7"),
        ("1001", "1001"),
    ] {
        let output = run(&[
            "simulate",
            "--controller",
            "em-mpc",
            "--model",
            s(model()),
            "--mpc-deadline",
            value,
            "--duration",
            "1",
        ]);
        let stderr = stderr_of(&output);
        assert_eq!(output.status.code(), Some(2), "{stderr}");
        assert!(
            stderr.contains(&format!("invalid value {shown} for --mpc-deadline")),
            "{stderr}"
        );
        assert!(stderr.contains("must be in [1e-6, 1000]"), "{stderr}");
    }
}

/// A model on another plant is refused, and runs with --allow-plant-mismatch (or its config
/// key) in simulate, collect and faults, with one note naming the first differing parameter.
#[test]
fn allow_plant_mismatch_runs_a_model_on_another_plant() {
    let dir = scratch("plant-mismatch");
    let plant = dir.join("plant.toml");
    std::fs::write(&plant, "[plant]\ninertia = 1.0e-3\n").unwrap();
    let allowed = dir.join("allowed.toml");
    std::fs::write(
        &allowed,
        "[plant]\ninertia = 1.0e-3\n[em-mpc]\nallow-plant-mismatch = true\n",
    )
    .unwrap();
    let simulate = |config: &PathBuf, extra: &[&str]| {
        let mut args = vec![
            "--config",
            s(config),
            "simulate",
            "--controller",
            "em-mpc",
            "--model",
            s(model()),
            "--duration",
            "6",
            "--json",
        ];
        args.extend(extra);
        run(&args)
    };
    let refused = simulate(&plant, &[]);
    let stderr = stderr_of(&refused);
    assert_eq!(refused.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("another plant"), "{stderr}");
    assert!(
        stderr.contains("(--allow-plant-mismatch runs it anyway)"),
        "{stderr}"
    );
    for output in [
        simulate(&plant, &["--allow-plant-mismatch"]),
        simulate(&allowed, &[]),
    ] {
        let stderr = stderr_of(&output);
        let json = last_line_json(&success(&output));
        assert!(json["mean_abs_angle_deg"].as_f64().unwrap().is_finite());
        let notes: Vec<&str> = stderr
            .lines()
            .filter(|l| l.contains("--allow-plant-mismatch"))
            .collect();
        assert_eq!(notes.len(), 1, "{stderr}");
        assert!(notes[0].contains("plant.inertia"), "{stderr}");
    }
    let collect = run(&[
        "--config",
        s(&plant),
        "collect",
        "--controller",
        "em-mpc",
        "--model",
        s(model()),
        "--allow-plant-mismatch",
        "--conditions",
        "8:4.8",
        "--seeds",
        "1",
        "--duration",
        "3",
        "--out",
        s(&dir.join("data")),
    ]);
    success(&collect);
    let faults = run(&[
        "--config",
        s(&plant),
        "faults",
        "--model",
        s(model()),
        "--allow-plant-mismatch",
        "--steps",
        "400",
        "--repeat-every",
        "0",
    ]);
    assert!(success(&faults).contains("em-mpc"));
    std::fs::remove_dir_all(dir).unwrap();
}
