//! Crash safety of the outputs: `collect` and `identify` killed (SIGKILL) at many points of
//! their run, including while they write, leave the old output readable and byte-identical, or
//! the complete new one; never a mix read as valid. The staging directory a killed run leaves
//! beside the output is removed by the next run.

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

/// The staging directories of `target` in its parent.
fn staging(target: &Path) -> Vec<PathBuf> {
    let prefix = format!(".{}.tmp-", target.file_name().unwrap().to_string_lossy());
    std::fs::read_dir(target.parent().unwrap())
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| {
            p.file_name()
                .unwrap()
                .to_string_lossy()
                .starts_with(&prefix)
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
    success(&run(&[
        "collect",
        "--conditions",
        "6:4.8",
        "--seeds",
        "9",
        "--duration",
        "1",
        "--out",
        s(&out),
    ]));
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
    let output = run(&[
        "collect",
        "--conditions",
        "6:4.8",
        "--seeds",
        "1",
        "--duration",
        "1",
        "--out",
        s(&out),
    ]);
    assert!(!output.status.success());
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(stderr.contains("notes.txt"), "{stderr}");
    assert_eq!(
        std::fs::read_to_string(out.join("notes.txt")).unwrap(),
        "mine"
    );
    assert!(staging(&out).is_empty());
}
