//! Running the binary and scratch directories.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// Runs `inertial-platform` with `args`.
pub fn run(args: &[&str]) -> Output {
    run_with_env(args, &[])
}

/// Runs `inertial-platform` with `args` and extra environment variables.
pub fn run_with_env(args: &[&str], env: &[(&str, &str)]) -> Output {
    let mut command = Command::new(env!("CARGO_BIN_EXE_inertial-platform"));
    command.args(args);
    for (k, v) in env {
        command.env(k, v);
    }
    command.output().expect("the binary runs")
}

/// Stdout of a successful run (panics with stderr otherwise).
pub fn success(output: &Output) -> String {
    assert!(
        output.status.success(),
        "exit {:?}, stderr: {}",
        output.status.code(),
        String::from_utf8_lossy(&output.stderr)
    );
    String::from_utf8(output.stdout.clone()).expect("utf-8 stdout")
}

/// The JSON object on the last line of stdout.
pub fn last_line_json(stdout: &str) -> serde_json::Map<String, serde_json::Value> {
    let line = stdout.lines().last().expect("some output");
    match serde_json::from_str(line).expect("last line is JSON") {
        serde_json::Value::Object(map) => map,
        other => panic!("not an object: {other}"),
    }
}

/// A fresh, empty scratch directory for one test.
pub fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!(
        "inertial-platform-cli-test-{}-{name}",
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch dir");
    dir
}

/// `path` as a `&str`.
pub fn s(path: &Path) -> &str {
    path.to_str().expect("utf-8 path")
}

/// The golden mean |theta| in the header of `tests/data/golden/<name>.csv`.
pub fn golden_mean(name: &str) -> f64 {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("tests/data/golden/{name}.csv"));
    let text = std::fs::read_to_string(&path).expect("golden file");
    let line = text
        .lines()
        .find(|l| l.starts_with("# mean_abs_theta_deg"))
        .expect("header line");
    line.split('=').nth(1).unwrap().trim().parse().unwrap()
}

/// `collect` 2 PID runs (seeds 1, 2) of `duration_s` at (8, 4.8) on the default plant into
/// `data`.
fn collect_two_runs(data: &Path, duration_s: &str) {
    success(&run(&[
        "collect",
        "--conditions",
        "8:4.8",
        "--seeds",
        "1,2",
        "--duration",
        duration_s,
        "--out",
        s(data),
    ]));
}

/// A dataset of 2 PID runs of 3 s at (8, 4.8) in `dir/data` (for tests of what `identify` and
/// the readers do with it).
pub fn small_dataset(dir: &Path) -> PathBuf {
    let data = dir.join("data");
    collect_two_runs(&data, "3");
    data
}

/// A small model shared by the tests that run the EM-MPC (read-only): `collect` 2 PID runs of
/// 9 s at (8, 4.8) on the default plant, then `identify` with the defaults. Built once.
pub fn small_model() -> &'static Path {
    static MODEL: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    MODEL.get_or_init(|| {
        let dir = scratch("small-model");
        let (data, model) = (dir.join("data"), dir.join("model"));
        collect_two_runs(&data, "9");
        success(&run(&["identify", "--data", s(&data), "--out", s(&model)]));
        model
    })
}
