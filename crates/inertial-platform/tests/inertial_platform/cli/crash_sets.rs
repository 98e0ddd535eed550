//! Crash safety of a command's set of report files in a directory of the user's (`faults
//! --out DIR`: `faults.md`, `faults.csv`, `faults.json`): a `faults` child killed with SIGKILL
//! in its write phase (the moment its last temporary file appears, plus 0 to 4 ms) leaves
//! every file whole, and never a file of the new run beside one of the old run. Before the
//! old files were removed first (`OutputDir::commit_all`), 17 of these 40 kills left a new
//! `faults.md` (and `faults.csv`) beside the old `faults.json`; after, 15 of 40 hit between
//! the old and the new set and left new and missing files only (2026-12-24 23:40 UTC).

use std::path::Path;
use std::process::{Child, Command, Stdio};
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

/// The names of the hidden temporary files of the process `pid` in `dir` (`.tmp-PID.RANDOM-NAME`
/// and its claim's lock file `.tmp-PID.RANDOM.lock`), sorted.
fn temporaries(dir: &Path, pid: u32) -> Vec<String> {
    let prefix = format!(".tmp-{pid}.");
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with(&prefix))
        .collect();
    names.sort();
    names
}

/// Starts `faults` into `out` and stops it (`signal`: `KILL` or `STOP`) once its first
/// temporary file is written; retries until one is left (a child may finish its renames before
/// the signal lands). Returns the child and the names of its temporary files and lock file.
fn signal_while_writing(out: &Path, seed: &str, signal: &str) -> (Child, Vec<String>) {
    for _ in 0..20 {
        let mut child = faults(out, seed).spawn().unwrap();
        let (pid, started) = (child.id(), Instant::now());
        while child.try_wait().unwrap().is_none()
            && !temporaries(out, pid)
                .iter()
                .any(|n| n.ends_with("-faults.md"))
        {
            assert!(started.elapsed() < Duration::from_secs(60));
        }
        let sent = Command::new("kill")
            .args([&format!("-{signal}"), &pid.to_string()])
            .stderr(Stdio::null())
            .status()
            .unwrap();
        let left = temporaries(out, pid);
        if sent.success() && left.iter().any(|n| n.ends_with(".lock")) && left.len() > 1 {
            return (child, left);
        }
        let _ = child.kill();
        let _ = child.wait();
    }
    panic!("no signal hit a faults child's write phase in 20 attempts");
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
        // Until this child's last temporary file appears (a killed child's are removed by the
        // next one: `a_killed_runs_temporaries_go_with_the_next_run_a_live_runs_stay`).
        let pid = child.id();
        while child.try_wait().unwrap().is_none()
            && !temporaries(&out, pid)
                .iter()
                .any(|n| n.ends_with("-faults.json"))
        {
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

/// A stopped child, killed when dropped.
struct Stopped(Option<Child>);

impl Drop for Stopped {
    fn drop(&mut self) {
        if let Some(child) = &mut self.0 {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}

/// The names of the entries of `dir`.
fn listing(dir: &Path) -> Vec<String> {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect()
}

/// The next run into a directory removes the temporary files a killed `faults` left there (its
/// claim's lock file is no longer locked), and leaves those of a live run (a `faults` child
/// stopped with SIGSTOP in its write phase, which afterwards completes), also when the dead
/// run's process id is taken by a live process, and every file that is not a claimed
/// temporary: the user's, an older version's unclaimed `.tmp-PID-NAME`, a lock-file name
/// without the claim's mark.
#[test]
fn a_killed_runs_temporaries_go_with_the_next_run_a_live_runs_stay() {
    let root = std::env::temp_dir().join(format!("crash-sweep-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    let (out, side) = (root.join("out"), root.join("side"));
    std::fs::create_dir_all(&out).unwrap();
    std::fs::create_dir_all(&side).unwrap();
    let foreign = [
        ("notes.txt", "the user's"),
        (
            ".tmp-12345-faults.md",
            "an older version's temporary: no claim",
        ),
        (".tmp-1.a.lock", "a lock file's name, not a claim's mark"),
        (".tmp-1.a-faults.md", "named by that lock file"),
    ];
    for (name, text) in foreign {
        std::fs::write(out.join(name), text).unwrap();
    }
    // The live run first (a run's start sweeps the directory); killed if the test fails.
    let (live, alive) = signal_while_writing(&out, "2", "STOP");
    let mut live = Stopped(Some(live));
    // Two runs killed in another directory, their files moved here (as if killed here): the
    // second's renamed to this test's process id, a live process that is not the run.
    let me = std::process::id();
    let mut dead = Vec::new();
    for pid_reused in [false, true] {
        let (mut killed, left) = signal_while_writing(&side, "1", "KILL");
        killed.wait().unwrap();
        for name in left {
            let moved = if pid_reused {
                name.replacen(&format!(".tmp-{}.", killed.id()), &format!(".tmp-{me}."), 1)
            } else {
                name.clone()
            };
            std::fs::rename(side.join(&name), out.join(&moved)).unwrap();
            dead.push(moved);
        }
    }
    let before = listing(&out);
    let next = faults(&out, "3").status().unwrap();
    let after = listing(&out);
    let mut live = live.0.take().unwrap();
    let _ = Command::new("kill")
        .args(["-CONT", &live.id().to_string()])
        .status();
    let live_finished = live.wait().unwrap();
    let after_live = temporaries(&out, live.id());
    let kept: Vec<String> = foreign
        .iter()
        .map(|(name, _)| std::fs::read_to_string(out.join(name)).unwrap_or_default())
        .collect();
    let _ = std::fs::remove_dir_all(&root);
    assert!(next.success());
    for name in dead.iter().chain(&alive) {
        assert!(
            before.contains(name),
            "{name} missing before the next run: {before:?}"
        );
    }
    for name in &dead {
        assert!(
            !after.contains(name),
            "the dead run's {name} is left: {after:?}"
        );
    }
    for name in &alive {
        assert!(
            after.contains(name),
            "the live run's {name} was removed: {after:?}"
        );
    }
    // The live run's files were intact: it renamed them into place and released its claim.
    assert!(live_finished.success());
    assert!(after_live.is_empty(), "{after_live:?}");
    for ((name, text), found) in foreign.iter().zip(&kept) {
        assert_eq!(found, text, "{name}");
    }
}

/// Two runs committing their sets into one directory at once take turns: a `faults` child
/// whose files are written waits while the directory is locked (as another run's commit locks
/// it, `OutputDir::commit_all`), the old set intact, and puts its whole set in once the lock
/// is released. Before, the removes and renames of two `faults` runs started together into one
/// directory could interleave: 1 of 40 such pairs left the `faults.md` of one run beside the
/// `faults.csv` and `faults.json` of the other (2026-12-25 10:10 UTC), and this child committed
/// at once, lock or not.
#[test]
fn a_set_is_committed_only_while_no_other_run_commits_into_the_directory() {
    let root = std::env::temp_dir().join(format!("crash-turns-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    let out = root.join("out");
    assert!(faults(&out, "1").status().unwrap().success());
    let old = contents(&out);
    let lock = std::fs::File::open(&out).unwrap();
    lock.lock().unwrap();
    let mut child = faults(&out, "2").spawn().unwrap();
    let (pid, started) = (child.id(), Instant::now());
    while child.try_wait().unwrap().is_none()
        && !temporaries(&out, pid)
            .iter()
            .any(|n| n.ends_with("-faults.json"))
    {
        assert!(started.elapsed() < Duration::from_secs(60));
    }
    std::thread::sleep(Duration::from_secs(2));
    let waiting = child.try_wait().unwrap().is_none();
    let during = contents(&out);
    lock.unlock().unwrap();
    let finished = child.wait().unwrap();
    let after = contents(&out);
    let left = temporaries(&out, pid);
    let _ = std::fs::remove_dir_all(&root);
    assert!(
        waiting,
        "the child committed while the directory was locked"
    );
    assert!(
        during == old,
        "the old set changed while the directory was locked"
    );
    assert!(finished.success());
    for (name, (new, old)) in NAMES.iter().zip(after.iter().zip(&old)) {
        let new = new.as_ref().unwrap_or_else(|| panic!("{name} missing"));
        assert!(Some(new) != old.as_ref(), "{name} is the old one");
    }
    assert!(left.is_empty(), "{left:?}");
}
