//! `--threads` (and the config's `threads`) beyond what any machine can use is refused at once:
//! results do not depend on the thread count, and spawning is what a huge count buys (a 4 s
//! PID run took 37 s with 4096 threads and did not end within 120 s with 100000).

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use super::common::{s, scratch};

/// Runs the binary with `args`; panics if it does not end within 30 s. Returns (success,
/// stderr).
fn run_bounded(args: &[&str]) -> (bool, String) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_inertial-platform"))
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let started = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if started.elapsed() > Duration::from_secs(30) {
            let _ = child.kill();
            panic!("{args:?} did not end within 30 s");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let output = child.wait_with_output().unwrap();
    (
        output.status.success(),
        String::from_utf8_lossy(&output.stderr).into_owned(),
    )
}

#[test]
fn a_thread_count_beyond_512_is_refused_at_once() {
    let sim = [
        "simulate",
        "--controller",
        "pid",
        "--duration",
        "2",
        "--json",
    ];
    let (ok, stderr) = run_bounded(&[&sim[..], &["--threads", "100000"]].concat());
    assert!(!ok);
    assert!(
        stderr.contains("--threads") && stderr.contains("at most 512"),
        "{stderr}"
    );
    let dir = scratch("threads");
    let config = dir.join("threads.toml");
    std::fs::write(&config, "threads = 4096\n").unwrap();
    let (ok, stderr) = run_bounded(&[&sim[..], &["--config", s(&config)]].concat());
    assert!(!ok);
    assert!(stderr.contains("at most 512"), "{stderr}");
    let (ok, stderr) = run_bounded(&[&sim[..], &["--threads", "512"]].concat());
    assert!(ok, "{stderr}");
    let _ = std::fs::remove_dir_all(&dir);
}
