//! Bad input: one clear line naming the key or option, a non-zero exit, no work done.

use super::common::{run, s, scratch};

fn stderr_of(output: &std::process::Output) -> String {
    String::from_utf8_lossy(&output.stderr).into_owned()
}

#[test]
fn unknown_config_key_names_the_key() {
    let dir = scratch("unknown-key");
    for (name, text, key) in [
        (
            "section.toml",
            "[simulate]\namplitude = 6.0\namplitud = 6.0\n",
            "amplitud",
        ),
        ("plant.toml", "[plant]\ninertiaa = 1e-3\n", "inertiaa"),
        ("gyro.toml", "[plant.gyro]\ncutoff = 40.0\n", "cutoff"),
        ("top.toml", "[simulat]\nseed = 1\n", "simulat"),
    ] {
        let config = dir.join(name);
        std::fs::write(&config, text).unwrap();
        let output = run(&["--config", s(&config), "simulate", "--json"]);
        assert_eq!(output.status.code(), Some(2), "{name}");
        let stderr = stderr_of(&output);
        assert_eq!(stderr.trim_end().lines().count(), 1, "{name}: {stderr}");
        assert!(stderr.contains(&format!("`{key}`")), "{name}: {stderr}");
        assert!(stderr.contains(name), "{name}: {stderr}");
        assert!(output.stdout.is_empty(), "{name}");
    }
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn invalid_values_name_the_option() {
    // The settings are checked before any data is read.
    let identify = |extra: &[&'static str]| {
        let mut args = vec!["identify", "--data", "/nonexistent", "--out", "/tmp/x"];
        args.extend_from_slice(extra);
        args
    };
    for (args, option) in [
        (vec!["simulate", "--amplitude", "-1"], "--amplitude"),
        (vec!["simulate", "--amplitude", "nan"], "--amplitude"),
        (vec!["simulate", "--frequency", "inf"], "--frequency"),
        (vec!["simulate", "--kp", "-0.5"], "--kp"),
        (
            vec!["simulate", "--controller", "hold", "--pwm", "70"],
            "--pwm",
        ),
        (vec!["simulate", "--duration", "0"], "--duration"),
        (
            vec!["collect", "--out", "/tmp/x", "--gain-jitter", "1.5"],
            "--gain-jitter",
        ),
        (
            vec!["collect", "--out", "/tmp/x", "--excitation-hold", "5:2"],
            "--excitation-hold",
        ),
        (vec!["tune-pid", "--duration", "4"], "--duration"),
        // Derived from the field with its unit left out (`divergence_angle_deg`) ...
        (
            vec!["tune-pid", "--divergence-angle", "-3"],
            "--divergence-angle (config key tune-pid.divergence-angle)",
        ),
        // ... or an option named apart from its field, which declares the field as its id.
        (vec!["tune-pid", "--min-step", "nan"], "--min-step"),
        (
            vec!["tune-pid", "--initial-step", "0"],
            "--initial-step (config key tune-pid.initial-step)",
        ),
        (
            vec!["tune-pid", "--max-saturation", "2"],
            "--max-saturation",
        ),
        (vec!["tune-pid", "--metric-start=-1"], "--metric-start"),
        (vec!["simulate", "--metric-start=-1"], "--metric-start"),
        (vec!["simulate", "--metric-end", "nan"], "--metric-end"),
        (
            vec!["collect", "--out", "/tmp/x", "--excitation-steps=-1"],
            "--excitation-steps (config key collect.excitation-steps)",
        ),
        (
            vec!["collect", "--out", "/tmp/x", "--excitation-noise=-1"],
            "--excitation-noise",
        ),
        (
            vec!["collect", "--out", "/tmp/x", "--excitation-cutoff", "30"],
            "--excitation-cutoff",
        ),
        (
            vec!["collect", "--out", "/tmp/x", "--excitation-start=-1"],
            "--excitation-start",
        ),
        (
            vec!["collect", "--out", "/tmp/x", "--conditions=-3:1"],
            "--conditions",
        ),
        // A rule over several options (16 conditions x 4 seeds x 150000 steps is too many
        // rows): each of them, from the settings the rule involves.
        (
            vec!["collect", "--out", "/tmp/x", "--duration", "3000"],
            "--conditions, --seeds and --duration (config keys collect.conditions, \
             collect.seeds, collect.duration)",
        ),
        // identify's nested tree settings (`trees.num_leaves`) map to their options.
        (
            identify(&["--leaves", "1"]),
            "--leaves (config key identify.leaves)",
        ),
        (identify(&["--trees", "0"]), "--trees"),
        (identify(&["--learning-rate", "2"]), "--learning-rate"),
        (identify(&["--residual-leaves", "1"]), "--residual-leaves"),
        (
            identify(&["--residual-learning-rate", "0"]),
            "--residual-learning-rate",
        ),
        (identify(&["--ridge=-1"]), "--ridge"),
        (identify(&["--horizon", "0"]), "--horizon"),
    ] {
        let output = run(&args);
        assert_eq!(output.status.code(), Some(2), "{args:?}");
        let stderr = stderr_of(&output);
        assert_eq!(stderr.trim_end().lines().count(), 1, "{args:?}: {stderr}");
        assert!(stderr.contains(option), "{args:?}: {stderr}");
    }
}

#[test]
fn invalid_config_value_names_the_config_key() {
    let dir = scratch("bad-value");
    let config = dir.join("config.toml");
    std::fs::write(&config, "[simulate]\namplitude = -2.0\n").unwrap();
    let output = run(&["--config", s(&config), "simulate"]);
    assert_eq!(output.status.code(), Some(2));
    assert!(stderr_of(&output).contains("simulate.amplitude"));
    std::fs::write(&config, "[plant]\ninertia = -1.0\n").unwrap();
    let output = run(&["--config", s(&config), "simulate"]);
    assert_eq!(output.status.code(), Some(2));
    assert!(
        stderr_of(&output).contains("plant.inertia"),
        "{}",
        stderr_of(&output)
    );
    // The reading validation's section, for simulate and faults.
    for (text, key) in [
        ("stuck_steps = 1", "stuck_steps"),
        ("stuck_coincidence = 1.5", "stuck_coincidence"),
        ("innovation_sigmas = 0.0", "innovation_sigmas"),
        ("gyro_range_dps = -1.0", "gyro_range_dps"),
        ("innovation_memory_steps = 1.0", "innovation_memory_steps"),
        (
            "innovation_reports_in_a_row = 0",
            "innovation_reports_in_a_row",
        ),
    ] {
        std::fs::write(&config, format!("[validation]\n{text}\n")).unwrap();
        for command in ["simulate", "faults"] {
            let output = run(&["--config", s(&config), command]);
            assert_eq!(output.status.code(), Some(2), "{command}");
            assert!(
                stderr_of(&output).contains(&format!("config key validation.{key}")),
                "{command}: {}",
                stderr_of(&output)
            );
        }
    }
    std::fs::write(&config, "[simulate]\namplitude = \"six\"\n").unwrap();
    let output = run(&["--config", s(&config), "simulate"]);
    assert_eq!(output.status.code(), Some(2));
    assert!(
        stderr_of(&output).contains("line 2"),
        "{}",
        stderr_of(&output)
    );
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn unwritable_output_is_an_error_before_any_work() {
    let dir = scratch("unwritable");
    // A regular file where a directory should be: unwritable even for root.
    let blocker = dir.join("not-a-directory");
    std::fs::write(&blocker, b"x").unwrap();
    let out = blocker.join("run");
    let output = run(&["simulate", "--out", s(&out), "--json"]);
    // A path given that cannot be used is bad input (2), like a bad value, not a failed run.
    assert_eq!(output.status.code(), Some(2));
    let stderr = stderr_of(&output);
    assert!(stderr.contains(s(&out)), "{stderr}");
    assert_eq!(stderr.trim_end().lines().count(), 1, "{stderr}");
    assert!(output.stdout.is_empty(), "no result is printed");

    let output = run(&[
        "collect",
        "--out",
        s(&out),
        "--seeds",
        "1",
        "--duration",
        "1",
    ]);
    assert_eq!(output.status.code(), Some(2));
    assert!(stderr_of(&output).contains(s(&out)));
    for args in [
        vec!["faults", "--steps", "10", "--out", s(&out)],
        vec!["generalisation", "--quick", "--out", s(&out)],
        vec!["identify", "--data", s(&dir), "--out", s(&out)],
    ] {
        let output = run(&args);
        let stderr = stderr_of(&output);
        assert_eq!(output.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.contains(s(&out)), "{args:?}: {stderr}");
        assert_eq!(stderr.trim_end().lines().count(), 1, "{args:?}: {stderr}");
    }
    assert_eq!(std::fs::read(&blocker).unwrap(), b"x");
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn collect_without_out_is_an_error() {
    let output = run(&["collect", "--seeds", "1"]);
    assert_eq!(output.status.code(), Some(2));
    assert!(stderr_of(&output).contains("--out"));
}

#[test]
fn size_driving_values_are_bounded_before_any_work() {
    // Each of these once panicked ("capacity overflow") or aborted allocating terabytes.
    for (args, option) in [
        (vec!["simulate", "--duration", "1e300"], "--duration"),
        (vec!["simulate", "--duration", "3600.5"], "--duration"),
        (
            vec!["collect", "--out", "/tmp/x", "--duration", "1e300"],
            "--duration",
        ),
        (vec!["tune-pid", "--duration", "1e9"], "--duration"),
        (vec!["tune-pid", "--budget", "1000000"], "--budget"),
        (
            vec![
                "tune-pid",
                "--kp-grid",
                &"1,".repeat(30)[..59],
                "--ki-grid",
                &"1,".repeat(30)[..59],
                "--kd-grid",
                &"1,".repeat(30)[..59],
            ],
            "--kp-grid",
        ),
        (
            vec![
                "collect",
                "--out",
                "/tmp/x",
                "--seeds",
                &(1..=200)
                    .map(|s| s.to_string())
                    .collect::<Vec<_>>()
                    .join(","),
                "--duration",
                "600",
            ],
            "--seeds",
        ),
    ] {
        let output = run(&args);
        let stderr = stderr_of(&output);
        assert_eq!(output.status.code(), Some(2), "{args:?}: {stderr}");
        assert_eq!(stderr.trim_end().lines().count(), 1, "{args:?}: {stderr}");
        assert!(stderr.contains(option), "{args:?}: {stderr}");
    }
}

#[test]
fn meaningless_conditions_are_rejected() {
    for (args, option) in [
        (vec!["simulate", "--frequency", "1e12"], "--frequency"),
        (vec!["simulate", "--frequency", "50.1"], "--frequency"),
        (vec!["simulate", "--amplitude", "1e300"], "--amplitude"),
        (vec!["simulate", "--amplitude", "90.5"], "--amplitude"),
        (vec!["tune-pid", "--frequency", "60"], "--frequency"),
    ] {
        let output = run(&args);
        let stderr = stderr_of(&output);
        assert_eq!(output.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.contains(option), "{args:?}: {stderr}");
    }
    // The limits themselves are accepted.
    let output = run(&[
        "simulate",
        "--amplitude",
        "90",
        "--frequency",
        "50",
        "--duration",
        "3",
        "--json",
    ]);
    let stdout = super::common::success(&output);
    let json = super::common::last_line_json(&stdout);
    assert!(json["mean_abs_angle_deg"].as_f64().unwrap().is_finite());
}

#[test]
fn collect_condition_errors_name_conditions() {
    for condition in ["-3:4.8", "8:-1", "100:4.8", "8:70"] {
        let arg = format!("--conditions={condition}");
        let output = run(&["collect", "--out", "/tmp/x", &arg]);
        let stderr = stderr_of(&output);
        assert_eq!(output.status.code(), Some(2), "{condition}: {stderr}");
        assert!(stderr.contains("--conditions"), "{condition}: {stderr}");
        assert!(
            stderr.contains("collect.conditions"),
            "{condition}: {stderr}"
        );
        assert!(!stderr.contains("amplitude ("), "{condition}: {stderr}");
    }
}

#[test]
fn reproduce_refuses_an_existing_report_and_a_bad_shard_at_once() {
    let dir = scratch("reproduce");
    let out = dir.join("report");
    std::fs::create_dir_all(&out).unwrap();
    for args in [
        vec!["reproduce", "--quick", "--out", s(&out)],
        vec!["reproduce", "--merge", s(&dir), "--out", s(&out)],
    ] {
        let output = run(&args);
        assert_eq!(output.status.code(), Some(2), "{args:?}");
        let stderr = stderr_of(&output);
        assert!(stderr.contains("exists already"), "{stderr}");
        assert!(stderr.contains(s(&out)), "{stderr}");
    }
    assert_eq!(std::fs::read_dir(&out).unwrap().count(), 0);
    let fresh = dir.join("fresh");
    for shard in ["0/2", "3/2", "x"] {
        let output = run(&["reproduce", "--quick", "--shard", shard, "--out", s(&fresh)]);
        assert_eq!(output.status.code(), Some(2), "{shard}");
        assert!(stderr_of(&output).contains("--shard"), "{shard}");
        assert!(!fresh.exists());
    }
    // A directory without jobs.json is not a shard.
    let output = run(&["reproduce", "--merge", s(&out), "--out", s(&fresh)]);
    assert_eq!(output.status.code(), Some(2));
    assert!(stderr_of(&output).contains("not a reproduce shard"));
    assert!(!fresh.exists());
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn input_files_that_cannot_be_used_exit_with_2_and_name_the_file() {
    let dir = scratch("bad-inputs");
    let missing = dir.join("missing");
    let not_json = dir.join("metadata.json");
    std::fs::write(&not_json, "not json").unwrap();
    let empty_model = dir.join("empty-model");
    std::fs::create_dir_all(&empty_model).unwrap();
    let out = dir.join("out");
    for (args, names) in [
        (
            vec!["simulate", "--controller", "em-mpc", "--model", s(&missing)],
            s(&missing),
        ),
        (vec!["faults", "--model", s(&empty_model)], s(&empty_model)),
        (
            vec!["identify", "--data", s(&missing), "--out", s(&out)],
            s(&missing),
        ),
        (
            vec!["collect", "--from-metadata", s(&not_json), "--out", s(&out)],
            s(&not_json),
        ),
        (
            vec!["collect", "--from-metadata", s(&missing), "--out", s(&out)],
            s(&missing),
        ),
    ] {
        let output = run(&args);
        let stderr = stderr_of(&output);
        assert_eq!(output.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.contains(names), "{args:?}: {stderr}");
        assert_eq!(stderr.trim_end().lines().count(), 1, "{args:?}: {stderr}");
        assert!(output.stdout.is_empty(), "{args:?}");
    }
    assert!(!out.exists());
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn exit_codes_are_documented_in_the_help() {
    let help = super::common::success(&run(&["--help"]));
    for code in ["0", "1", "2"] {
        assert!(
            help.lines().any(|l| l.trim_start().starts_with(code)),
            "exit status {code} not described: {help}"
        );
    }
    assert!(help.contains("Exit status"), "{help}");
}

/// An option of a controller that does not run would be ignored: `simulate --model DIR`
/// without `--controller em-mpc` ran the PID and said nothing.
#[test]
fn options_of_a_controller_that_does_not_run_are_refused() {
    for (args, option, needs) in [
        (
            vec!["simulate", "--model", "models/hybrid"],
            "--model",
            "--controller em-mpc",
        ),
        (
            vec!["simulate", "--controller", "pid", "--mpc-samples", "10"],
            "--mpc-samples",
            "--controller em-mpc",
        ),
        (
            vec!["simulate", "--controller", "hold", "--preset", "paper"],
            "--preset",
            "--controller em-mpc",
        ),
        (
            vec!["simulate", "--allow-plant-mismatch"],
            "--allow-plant-mismatch",
            "--controller em-mpc",
        ),
        (
            vec!["simulate", "--pwm", "45"],
            "--pwm",
            "--controller hold",
        ),
        (
            vec!["simulate", "--controller", "hold", "--kp", "3"],
            "--kp",
            "--controller pid or em-mpc",
        ),
        (
            vec!["collect", "--out", "/tmp/x", "--model", "models/hybrid"],
            "--model",
            "--controller em-mpc",
        ),
        (
            vec![
                "collect",
                "--out",
                "/tmp/x",
                "--controller",
                "em-mpc",
                "--pwm",
                "45",
            ],
            "--pwm",
            "--controller hold",
        ),
    ] {
        let output = run(&args);
        let stderr = stderr_of(&output);
        assert_eq!(output.status.code(), Some(2), "{args:?}: {stderr}");
        assert_eq!(stderr.trim_end().lines().count(), 1, "{args:?}: {stderr}");
        assert!(stderr.contains(option), "{args:?}: {stderr}");
        assert!(stderr.contains(needs), "{args:?}: {stderr}");
        assert!(output.stdout.is_empty(), "{args:?}");
    }
    // The config file's [em-mpc] section is shared with faults and generalisation: it does
    // not make a PID run an error.
    let dir = scratch("shared-em-mpc");
    let config = dir.join("config.toml");
    std::fs::write(
        &config,
        "[em-mpc]\nmodel = \"models/hybrid\"\nmpc-samples = 10\n",
    )
    .unwrap();
    let output = run(&[
        "--config",
        s(&config),
        "simulate",
        "--duration",
        "1",
        "--json",
    ]);
    super::common::success(&output);
    std::fs::remove_dir_all(dir).unwrap();
}

/// A closed stderr (`inertial-platform ... 2>&1 | head -1`) changes no exit code: the notes,
/// progress lines and the error line were `eprintln!`s, which panic (exit 101) when stderr is
/// gone.
#[test]
fn a_closed_stderr_changes_no_exit_code() {
    let dir = scratch("closed-stderr");
    let out = dir.join("run");
    for (args, code) in [
        (vec!["simulate", "--amplitude", "-1"], 2),
        (vec!["simulate", "--duration", "1", "--out", s(&out)], 0),
        (
            vec![
                "tune-pid",
                "--kp-grid",
                "1",
                "--ki-grid",
                "0.1",
                "--kd-grid",
                "0.1",
                "--budget",
                "1",
                "--seeds",
                "1",
                "--duration",
                "6",
            ],
            0,
        ),
    ] {
        let (reader, writer) = std::io::pipe().expect("a pipe");
        drop(reader);
        let output = std::process::Command::new(env!("CARGO_BIN_EXE_inertial-platform"))
            .args(&args)
            .stderr(writer)
            .output()
            .expect("the binary runs");
        assert_eq!(output.status.code(), Some(code), "{args:?}");
    }
    assert!(out.join("summary.json").exists());
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn a_seed_given_twice_is_refused_naming_seeds() {
    // A repeated seed repeats its runs exactly: collect would write a dataset identify
    // refuses (a run given twice), and a mean over seeds would count one twice.
    let dir = scratch("repeated-seed");
    let out = dir.join("out");
    for args in [
        vec!["collect", "--seeds", "1,2,1", "--out", s(&out)],
        vec!["tune-pid", "--seeds", "3,3"],
        vec![
            "generalisation",
            "--quick",
            "--seeds",
            "2,5,2",
            "--out",
            s(&out),
        ],
        vec!["reproduce", "--quick", "--seeds", "1,1", "--out", s(&out)],
    ] {
        let output = run(&args);
        let stderr = stderr_of(&output);
        assert_eq!(output.status.code(), Some(2), "{args:?}: {stderr}");
        assert_eq!(stderr.trim_end().lines().count(), 1, "{args:?}: {stderr}");
        assert!(stderr.contains("--seeds"), "{args:?}: {stderr}");
        assert!(stderr.contains("at most once"), "{args:?}: {stderr}");
        assert!(!out.exists(), "{args:?}");
    }
    std::fs::remove_dir_all(dir).unwrap();
}

/// Every numeric option of every subcommand (asked of the clap definition, so a new option is
/// covered) takes a negative value as its value and says what kind of number it wants: before,
/// `--seed -1` was "unexpected argument '-1'" and `--trees x` "invalid digit found in string".
#[test]
fn numeric_options_say_what_number_they_want() {
    use clap::{CommandFactory, Parser};
    use inertial_platform::cli::Cli;
    use std::any::TypeId;
    let mut cli = Cli::command();
    cli.build();
    let (mut whole, mut real) = (0, 0);
    for sub in cli.get_subcommands().filter(|s| s.get_name() != "help") {
        for arg in sub.get_arguments() {
            let (Some(long), kind) = (arg.get_long(), arg.get_value_parser().type_id()) else {
                continue;
            };
            let option = format!("--{long}");
            let tries: &[(&str, &str)] =
                if kind == TypeId::of::<u64>() || kind == TypeId::of::<usize>() {
                    whole += 1;
                    &[
                        ("-1", "negative: give a whole number >= 0"),
                        ("1.5", "not a whole number >= 0"),
                        ("x", "not a whole number >= 0"),
                        ("", "empty: give a whole number >= 0"),
                        ("99999999999999999999999", "too large"),
                    ]
                } else if kind == TypeId::of::<f64>() {
                    real += 1;
                    &[("x", "not a number"), ("", "empty: give a number")]
                } else {
                    continue;
                };
            for (value, says) in tries {
                let words = ["inertial-platform", sub.get_name(), &option, value];
                let message = match Cli::try_parse_from(words) {
                    Ok(_) => panic!("{words:?} parsed"),
                    Err(e) => e.to_string(),
                };
                let first = message.lines().next().unwrap_or_default();
                assert!(
                    first.contains(&option) && first.contains(says),
                    "{words:?}: {message}"
                );
            }
        }
    }
    // Seeds, counts, steps; amplitudes, gains, times (a regression guard on the detection).
    assert!(
        whole >= 20 && real >= 50,
        "{whole} whole, {real} real options"
    );
    // The binary: the clap line, exit 2, no work; a negative real still reaches the checks.
    let output = run(&["simulate", "--seed", "-1"]);
    let stderr = stderr_of(&output);
    assert_eq!(output.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.starts_with("error: invalid value '-1' for '--seed <SEED>': negative"),
        "{stderr}"
    );
    let output = run(&["--threads", "-2", "simulate"]);
    assert!(
        stderr_of(&output).contains("negative"),
        "{}",
        stderr_of(&output)
    );
}

/// `identify --held-out N` that holds out every run names the option (and config key) the user
/// sets, not the settings field `held_out_per_condition`, before the fit.
#[test]
fn a_held_out_count_leaving_nothing_to_train_names_held_out() {
    let dir = scratch("held-out-all");
    let data = dir.join("data");
    super::common::success(&run(&[
        "collect",
        "--conditions",
        "6:4.8,8:4.8",
        "--seeds",
        "1,2",
        "--duration",
        "1",
        "--out",
        s(&data),
    ]));
    let model = dir.join("model");
    for held_out in ["2", "5"] {
        let output = run(&[
            "identify",
            "--data",
            s(&data),
            "--out",
            s(&model),
            "--held-out",
            held_out,
        ]);
        let stderr = stderr_of(&output);
        assert_eq!(output.status.code(), Some(2), "{stderr}");
        assert_eq!(stderr.trim_end().lines().count(), 1, "{stderr}");
        assert!(
            stderr.contains(&format!(
                "invalid value {held_out} for --held-out (config key identify.held-out)"
            )) && stderr.contains("at most 2 run(s) per condition")
                && !stderr.contains("held_out_per_condition"),
            "{stderr}"
        );
    }
    assert!(!model.exists());
    std::fs::remove_dir_all(dir).unwrap();
}

/// A reader of the text output that stops early (`inertial-platform ... | head -1`, here a
/// pipe whose reader is gone before the first line) changes nothing: the run completes, its
/// files are written, the exit status is the run's, no error on stderr. Before, a closed stdout
/// was "error: cannot write to `stdout`: Broken pipe", exit 1.
#[test]
fn a_closed_stdout_ends_the_text_not_the_run() {
    let dir = scratch("closed-stdout");
    let (out, data) = (dir.join("run"), dir.join("data"));
    for (args, code) in [
        (
            vec!["simulate", "--duration", "1", "--out", s(&out), "--json"],
            0,
        ),
        (
            vec![
                "collect",
                "--conditions",
                "8:4.8",
                "--seeds",
                "1",
                "--duration",
                "1",
                "--out",
                s(&data),
            ],
            0,
        ),
        (vec!["simulate", "--amplitude", "-1"], 2),
    ] {
        let (reader, writer) = std::io::pipe().expect("a pipe");
        drop(reader);
        let output = std::process::Command::new(env!("CARGO_BIN_EXE_inertial-platform"))
            .args(&args)
            .stdout(writer)
            .output()
            .expect("the binary runs");
        let stderr = stderr_of(&output);
        assert_eq!(output.status.code(), Some(code), "{args:?}: {stderr}");
        if code == 0 {
            assert!(
                !stderr.contains("error") && !stderr.contains("panicked"),
                "{args:?}: {stderr}"
            );
        }
    }
    assert!(out.join("summary.json").exists());
    assert!(data.join("dataset.csv").exists());
    std::fs::remove_dir_all(dir).unwrap();
}

/// An output directory given as a file, or inside one, is refused saying which path is not a
/// directory (before: "File exists (os error 17)" for `simulate --out FILE`, "Not a directory
/// (os error 20)" for `collect --out FILE/run`).
#[test]
fn an_output_directory_that_is_a_file_says_so() {
    let dir = scratch("out-is-file");
    let file = dir.join("a-file");
    std::fs::write(&file, b"x").unwrap();
    let inside = file.join("run");
    for (out, names) in [
        (&file, "it is not a directory"),
        (&inside, "is not a directory"),
    ] {
        for args in [
            vec!["simulate", "--duration", "1", "--out", s(out)],
            vec!["faults", "--steps", "10", "--out", s(out)],
            vec!["generalisation", "--quick", "--out", s(out)],
            vec![
                "collect",
                "--seeds",
                "1",
                "--duration",
                "1",
                "--out",
                s(out),
            ],
            vec!["identify", "--data", s(&dir), "--out", s(out)],
        ] {
            let output = run(&args);
            let stderr = stderr_of(&output);
            assert_eq!(output.status.code(), Some(2), "{args:?}: {stderr}");
            assert_eq!(stderr.trim_end().lines().count(), 1, "{args:?}: {stderr}");
            assert!(stderr.contains(names), "{args:?}: {stderr}");
            if out == &inside {
                assert!(
                    stderr.contains(&format!("`{}` is not", s(&file))),
                    "{stderr}"
                );
            }
        }
    }
    assert_eq!(std::fs::read(&file).unwrap(), b"x");
    std::fs::remove_dir_all(dir).unwrap();
}

/// An empty output path from the config file (the command line refuses an empty value itself)
/// is refused before the work, exit 2; before, simulate, identify and generalisation ran, then
/// failed with "cannot write ``" (exit 1), and collect said "cannot make an empty path absolute".
#[test]
fn an_empty_output_path_in_the_config_file_is_refused_before_the_work() {
    let dir = scratch("empty-out");
    let config = dir.join("config.toml");
    for (section, extra, args) in [
        ("simulate", "", vec!["simulate", "--duration", "1"]),
        ("generalisation", "quick = true\n", vec!["generalisation"]),
        (
            "collect",
            "",
            vec!["collect", "--seeds", "1", "--duration", "1"],
        ),
        ("identify", "data = [\"/nonexistent\"]\n", vec!["identify"]),
    ] {
        std::fs::write(&config, format!("[{section}]\nout = \"\"\n{extra}")).unwrap();
        let mut words = vec!["--config", s(&config)];
        words.extend_from_slice(&args);
        let output = run(&words);
        let stderr = stderr_of(&output);
        assert_eq!(output.status.code(), Some(2), "{section}: {stderr}");
        assert_eq!(stderr.trim_end().lines().count(), 1, "{section}: {stderr}");
        assert!(stderr.contains("the path is empty"), "{section}: {stderr}");
    }
    std::fs::remove_dir_all(dir).unwrap();
}

/// Counts no fit or optimizer could take are refused by the settings checks, naming the option,
/// exit 2, before any data are read or collected. Before, `identify --residual-trees 2^64-1`
/// panicked ("capacity overflow", exit 101), 2^32 trees aborted on a 1.4 TB allocation, huge
/// leaves were refused by sampo-trees after the data were read (exit 1), and `generalisation
/// --mpc-samples 2^64-1` collected its data before the EM-MPC refused the count (exit 1).
#[test]
fn counts_beyond_what_a_fit_or_the_optimizer_takes_are_refused_naming_the_option() {
    let dir = scratch("huge-counts");
    // No dataset: the settings are checked before the data are read.
    let (data, model) = (dir.join("no-data"), dir.join("model"));
    for (option, value, rule) in [
        (
            "--residual-trees",
            "18446744073709551615",
            "must be at most 1000000",
        ),
        ("--trees", "4294967296", "must be at most 1000000"),
        (
            "--residual-leaves",
            "18446744073709551615",
            "must be in 2..=131072",
        ),
        ("--leaves", "131073", "must be in 2..=131072"),
    ] {
        let output = run(&[
            "identify",
            "--data",
            s(&data),
            "--out",
            s(&model),
            option,
            value,
        ]);
        let stderr = stderr_of(&output);
        assert_eq!(output.status.code(), Some(2), "{option}: {stderr}");
        assert!(
            stderr.contains(&format!("invalid value {value} for {option}"))
                && stderr.contains(rule),
            "{option}: {stderr}"
        );
    }
    let out = dir.join("generalisation");
    let output = run(&[
        "generalisation",
        "--quick",
        "--mpc-samples",
        "18446744073709551615",
        "--out",
        s(&out),
    ]);
    let stderr = stderr_of(&output);
    assert_eq!(output.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("for --mpc-samples") && stderr.contains("must be at most 2^32 - 1"),
        "{stderr}"
    );
    // A horizon whose covariance (horizon^2 values) could not be allocated.
    let output = run(&[
        "generalisation",
        "--quick",
        "--mpc-horizon",
        "4294967296",
        "--out",
        s(&out),
    ]);
    let stderr = stderr_of(&output);
    assert_eq!(output.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("for --mpc-horizon") && stderr.contains("must be at most 1000"),
        "{stderr}"
    );
    assert!(!model.exists() && !out.join("rows.json").exists());
    std::fs::remove_dir_all(dir).unwrap();
}
