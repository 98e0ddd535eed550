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
    assert_eq!(output.status.code(), Some(1));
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
    assert_eq!(output.status.code(), Some(1));
    assert!(stderr_of(&output).contains(s(&out)));
    assert_eq!(std::fs::read(&blocker).unwrap(), b"x");
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn collect_without_out_is_an_error() {
    let output = run(&["collect", "--seeds", "1"]);
    assert_eq!(output.status.code(), Some(2));
    assert!(stderr_of(&output).contains("--out"));
}
