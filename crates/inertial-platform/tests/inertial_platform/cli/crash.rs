//! Crash safety of the outputs: `collect` and `identify` killed (SIGKILL) at many points of
//! their run, including while they write, leave the old output readable and byte-identical, or
//! the complete new one; never a mix read as valid. The staging directory a killed run leaves
//! beside the output is removed by the next run; a live run's stays, and a second run into
//! the same output is refused.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use inertial_platform::identify::data::sha256_hex;
use inertial_platform::identify::{ModelExpectations, read_dataset, read_model};

use super::common::{run, s, scratch, success};

/// The files of `dir`, sorted, with the SHA-256 of their bytes.
fn snapshot(dir: &Path) -> Vec<(String, String)> {
    let mut files: Vec<(String, String)> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| {
            let path = e.unwrap().path();
            let name = path.file_name().unwrap().to_string_lossy().into_owned();
            (name, sha256_hex(&std::fs::read(&path).unwrap()))
        })
        .collect();
    files.sort();
    files
}

fn spawn(args: &[&str]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_inertial-platform"))
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("the binary starts")
}

/// The staging directories of `target` in its parent (`.tmp-TOKEN-NAME`), and the staging
/// directories of an older version (`.NAME.tmp-PID`), which must not appear either.
fn staging(target: &Path) -> Vec<PathBuf> {
    let name = target.file_name().unwrap().to_string_lossy().into_owned();
    let (suffix, old_prefix) = (format!("-{name}"), format!(".{name}.tmp-"));
    std::fs::read_dir(target.parent().unwrap())
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| {
            let file = p.file_name().unwrap().to_string_lossy();
            p.is_dir()
                && ((file.starts_with(".tmp-") && file.ends_with(&suffix))
                    || file.starts_with(&old_prefix))
        })
        .collect()
}

/// Kills `child` once `when` holds (polled every 200 us), or after `timeout`; returns whether
/// the child had already exited by itself.
fn kill_when(mut child: Child, timeout: Duration, when: impl Fn() -> bool) -> bool {
    let start = Instant::now();
    loop {
        if child.try_wait().unwrap().is_some() {
            return true;
        }
        if when() || start.elapsed() > timeout {
            child.kill().unwrap();
            child.wait().unwrap();
            return false;
        }
        std::thread::sleep(Duration::from_micros(200));
    }
}

/// A staged file of `target` is being written (the run is in its write phase).
fn writing(target: &Path) -> bool {
    staging(target)
        .iter()
        .any(|dir| std::fs::read_dir(dir).is_ok_and(|mut entries| entries.next().is_some()))
}

/// Kills the command `args` (writing to `target`) at fixed delays and at the start of its write
/// phase. After each kill `target` must hold the old files byte for byte, or (a kill after
/// the swap) the complete new output that `is_new` accepts; most kills must find the old.
fn kill_at_many_points(target: &Path, args: &[&str], is_new: &dyn Fn() -> bool) {
    let old = snapshot(target);
    let (mut kept_old, mut killed_while_writing) = (0, 0);
    let mut check = |killed: bool| {
        if snapshot(target) == old {
            kept_old += usize::from(killed);
        } else {
            assert!(is_new(), "neither the old output nor a complete new one");
        }
    };
    for delay_ms in [0, 20, 80, 200, 400] {
        let child = spawn(args);
        check(!kill_when(child, Duration::from_millis(delay_ms), || false));
    }
    for _ in 0..6 {
        let child = spawn(args);
        let killed = !kill_when(child, Duration::from_secs(60), || writing(target));
        killed_while_writing += usize::from(killed);
        check(killed);
    }
    assert!(killed_while_writing > 0, "no kill hit the write phase");
    assert!(kept_old >= 2, "only {kept_old} kills left the old output");
}

/// A one-second `collect` of one condition and `seed` into `out`.
fn small_collect(out: &std::path::Path, seed: &str) -> std::process::Output {
    run(&[
        "collect",
        "--conditions",
        "6:4.8",
        "--seeds",
        seed,
        "--duration",
        "1",
        "--out",
        s(out),
    ])
}

const BIG_COLLECT: &[&str] = &[
    "--conditions",
    "6:4.8,4:2.4,8:3.2,10:6.4",
    "--seeds",
    "1,2,3,4",
    "--duration",
    "4",
    "--threads",
    "1",
];

#[test]
fn a_killed_collect_leaves_the_old_dataset_or_the_complete_new_one() {
    let dir = scratch("crash-collect");
    let out = dir.join("data");
    success(&small_collect(&out, "9"));
    let mut args = vec!["collect", "--out", s(&out)];
    args.extend_from_slice(BIG_COLLECT);
    kill_at_many_points(&out, &args, &|| {
        read_dataset(&out).is_ok_and(|d| d.runs.len() == 16)
    });
    // The next complete run replaces it and removes every staging directory.
    success(&run(&args));
    assert_eq!(read_dataset(&out).unwrap().runs.len(), 16);
    assert!(staging(&out).is_empty(), "{:?}", staging(&out));
}

#[test]
fn a_killed_identify_leaves_the_old_model_or_the_complete_new_one() {
    let dir = scratch("crash-identify");
    let data = dir.join("data");
    let mut args = vec!["collect", "--out", s(&data)];
    args.extend_from_slice(BIG_COLLECT);
    success(&run(&args));
    let out = dir.join("model");
    success(&run(&[
        "identify",
        "--data",
        s(&data),
        "--out",
        s(&out),
        "--residual-trees",
        "0",
    ]));
    let args = [
        "identify",
        "--data",
        s(&data),
        "--out",
        s(&out),
        "--formulation",
        "paper",
        "--trees",
        "24",
    ];
    kill_at_many_points(&out, &args, &|| {
        read_model(&out, ModelExpectations::default())
            .is_ok_and(|m| m.formulation.name() == "paper")
    });
    success(&run(&args));
    let loaded = read_model(&out, ModelExpectations::default()).unwrap();
    assert_eq!(loaded.formulation.name(), "paper");
    assert!(staging(&out).is_empty(), "{:?}", staging(&out));
}

#[test]
fn an_output_directory_holding_other_files_is_refused_before_the_work() {
    let dir = scratch("crash-foreign");
    let out = dir.join("data");
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("notes.txt"), "mine").unwrap();
    let output = small_collect(&out, "1");
    assert!(!output.status.success());
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(stderr.contains("notes.txt"), "{stderr}");
    assert_eq!(
        std::fs::read_to_string(out.join("notes.txt")).unwrap(),
        "mine"
    );
    assert!(staging(&out).is_empty());
}

/// A child that is killed when dropped (a stopped one if the test fails).
struct Reaped(Option<Child>);

impl Drop for Reaped {
    fn drop(&mut self) {
        if let Some(child) = &mut self.0 {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}

fn signal(child: &Child, name: &str) -> bool {
    Command::new("kill")
        .args([&format!("-{name}"), &child.id().to_string()])
        .stderr(Stdio::null())
        .status()
        .unwrap()
        .success()
}

/// Starts `collect` (`BIG_COLLECT`) into `target` and sends it `name` (`STOP` or `KILL`) the
/// moment its first staged file appears; retries until the signal lands before it ends.
fn signal_collect_while_writing(target: &Path, name: &str) -> Child {
    let mut args = vec!["collect", "--out", s(target)];
    args.extend_from_slice(BIG_COLLECT);
    for _ in 0..20 {
        let mut child = spawn(&args);
        let started = Instant::now();
        // This child's staging (`.tmp-PID.RANDOM-NAME`), not another's beside it.
        let own = format!(".tmp-{}.", child.id());
        let own_staging = || -> Vec<PathBuf> {
            staging(target)
                .into_iter()
                .filter(|p| p.file_name().unwrap().to_string_lossy().starts_with(&own))
                .collect()
        };
        let own_writing = || {
            own_staging()
                .iter()
                .any(|d| std::fs::read_dir(d).is_ok_and(|mut e| e.next().is_some()))
        };
        while child.try_wait().unwrap().is_none() && !own_writing() {
            assert!(started.elapsed() < Duration::from_secs(60));
            std::thread::sleep(Duration::from_micros(200));
        }
        // Stopped, or killed by the signal (not ended by itself), with its staging left.
        let hit = signal(&child, name)
            && match name {
                "KILL" => child.wait().unwrap().code().is_none(),
                _ => child.try_wait().unwrap().is_none(),
            };
        if hit && !own_staging().is_empty() {
            return child;
        }
        let _ = child.kill();
        let _ = child.wait();
    }
    panic!("no {name} hit a collect child's write phase in 20 attempts");
}

/// A second `collect` into a dataset directory that a live `collect` is writing (stopped with
/// SIGSTOP in its write phase) is refused before any work, with a message naming the target,
/// and leaves the live run's staging alone: continued, the live run writes its whole dataset.
/// The staging of killed runs (one of them renamed to this test's own, live process id) does
/// not count as a live run's and is removed by the next run.
#[test]
fn a_second_collect_into_a_live_runs_dataset_is_refused_a_killed_runs_staging_is_swept() {
    let dir = scratch("crash-live-staging");
    let out = dir.join("data");
    // The live run first (a run's start sweeps the parent); killed if the test fails.
    let mut live = Reaped(Some(signal_collect_while_writing(&out, "STOP")));
    let live_staging = staging(&out);
    assert_eq!(live_staging.len(), 1, "{live_staging:?}");
    // Two runs killed while writing into `side/data`, their staging directories and claims'
    // lock files moved beside `out` (as if killed there).
    let me = std::process::id();
    let mut dead = Vec::new();
    for (i, pid_reused) in [false, true].into_iter().enumerate() {
        let side = dir.join(format!("side{i}"));
        std::fs::create_dir_all(&side).unwrap();
        let mut killed = signal_collect_while_writing(&side.join("data"), "KILL");
        killed.wait().unwrap();
        let token = format!(".tmp-{}.", killed.id());
        for entry in std::fs::read_dir(&side).unwrap() {
            let name = entry.unwrap().file_name().to_string_lossy().into_owned();
            if !name.starts_with(&token) {
                continue;
            }
            let moved = if pid_reused {
                name.replacen(&token, &format!(".tmp-{me}."), 1)
            } else {
                name.clone()
            };
            std::fs::rename(side.join(&name), dir.join(&moved)).unwrap();
            dead.push(moved);
        }
    }
    assert_eq!(
        dead.len(),
        4,
        "a staging directory and a lock file each: {dead:?}"
    );
    let staged_files = std::fs::read_dir(&live_staging[0]).unwrap().count();
    let second = small_collect(&out, "9");
    let stderr = String::from_utf8_lossy(&second.stderr).into_owned();
    // The live run's staging is intact (the refusal came before its sweep could touch it).
    let staged_after = std::fs::read_dir(&live_staging[0]).map(|d| d.count());
    let mut child = live.0.take().unwrap();
    assert!(signal(&child, "CONT"));
    let live_status = child.wait().unwrap();
    assert_eq!(second.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("another run")
            && stderr.contains(&format!("process {}", child.id()))
            && stderr.contains(s(&out)),
        "{stderr}"
    );
    assert_eq!(staged_after.ok(), Some(staged_files));
    assert!(live_status.success());
    assert_eq!(read_dataset(&out).unwrap().runs.len(), 16);
    // The dead runs' staging does not make the output busy, and goes with the next run.
    for name in &dead {
        assert!(dir.join(name).exists(), "{name} went before the next run");
    }
    success(&small_collect(&out, "9"));
    assert_eq!(read_dataset(&out).unwrap().runs.len(), 1);
    for name in &dead {
        assert!(!dir.join(name).exists(), "the dead run's {name} is left");
    }
    assert!(staging(&out).is_empty(), "{:?}", staging(&out));
    let left: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with(".tmp-"))
        .collect();
    assert!(left.is_empty(), "{left:?}");
}
