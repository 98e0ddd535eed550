//! Crash safety of a command's set of report files in a directory of the user's (`faults
//! --out DIR`: `faults.md`, `faults.csv`, `faults.json`): a `faults` child killed with SIGKILL
//! in its write phase (the moment its last temporary file appears, plus 0 to 4 ms) leaves
//! every file whole, and never a file of the new run beside one of the old run. Before the
//! old files were removed first (`OutputDir::commit_all`), 17 of these 40 kills left a new
//! `faults.md` (and `faults.csv`) beside the old `faults.json`; after, 15 of 40 hit between
//! the old and the new set and left new and missing files only (2026-12-24 23:40 UTC).

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const NAMES: [&str; 3] = ["faults.md", "faults.csv", "faults.json"];

fn faults(out: &Path, seed: &str) -> Command {
    let mut command = Command::new(env!("CARGO_BIN_EXE_inertial-platform"));
    command
        .args([
            "faults",
            "--steps",
            "300",
            "--repeat-every",
            "0",
            "--threads",
            "1",
        ])
        .args(["--seed", seed, "--out"])
        .arg(out)
        .stdout(Stdio::null())
        .stderr(Stdio::null());
    command
}

fn contents(dir: &Path) -> Vec<Option<Vec<u8>>> {
    NAMES
        .iter()
        .map(|n| std::fs::read(dir.join(n)).ok())
        .collect()
}

#[test]
fn a_kill_between_the_renames_never_mixes_two_runs() {
    let root = std::env::temp_dir().join(format!("crash-sets-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    let (old_dir, new_dir, out) = (root.join("old"), root.join("new"), root.join("out"));
    for (dir, seed) in [(&old_dir, "1"), (&new_dir, "2")] {
        assert!(faults(dir, seed).status().unwrap().success());
    }
    // The rows of two runs differ (another seed, and the late commands are wall clock): a file
    // is "new" when it differs from the old one, and must then be whole.
    let old = contents(&old_dir);
    let whole = |name: &str, bytes: &[u8]| match name {
        "faults.json" => serde_json::from_slice::<serde_json::Value>(bytes).is_ok(),
        _ => bytes.ends_with(b"\n") && bytes.len() > 100,
    };
    let (mut hits, mut mixed) = (0, Vec::new());
    for attempt in 0..40 {
        if contents(&out) != old {
            let _ = std::fs::remove_dir_all(&out);
            std::fs::create_dir_all(&out).unwrap();
            for (name, bytes) in NAMES.iter().zip(&old) {
                std::fs::write(out.join(name), bytes.as_ref().unwrap()).unwrap();
            }
        }
        let mut child = faults(&out, "2").spawn().unwrap();
        let started = Instant::now();
        // This child's last temporary file (a killed one's stay behind, hidden).
        let last_temp = out.join(format!(".tmp-{}-faults.json", child.id()));
        while child.try_wait().unwrap().is_none() && !last_temp.exists() {
            assert!(started.elapsed() < Duration::from_secs(60));
        }
        std::thread::sleep(Duration::from_micros(attempt * 100));
        let _ = child.kill();
        let _ = child.wait();
        let now = contents(&out);
        let mut kinds = Vec::new();
        for ((name, found), before) in NAMES.iter().zip(&now).zip(&old) {
            kinds.push(match found {
                None => "missing",
                Some(bytes) if Some(bytes) == before.as_ref() => "old",
                Some(bytes) => {
                    assert!(whole(name, bytes), "attempt {attempt}: {name} is partial");
                    "new"
                }
            });
        }
        if kinds.contains(&"new") && kinds.contains(&"old") {
            mixed.push((attempt, kinds.clone()));
        }
        if kinds.iter().any(|k| *k != "old") && kinds.iter().any(|k| *k != "new") {
            hits += 1;
        }
    }
    let _ = std::fs::remove_dir_all(&root);
    assert!(
        mixed.is_empty(),
        "old and new files side by side: {mixed:?}"
    );
    println!("{hits} of 40 kills left the set between the old and the new one");
}
