//! An input path that is no regular file (a FIFO, a device, a directory) where a command reads
//! a dataset, a model or a metadata file: a typed error naming the path and what it is, exit
//! 2, at once. Before, a FIFO blocked the reader until some process wrote to it and a link to
//! `/dev/zero` was read until the memory ran out (found by the data audit of 2026-12-25).
#![cfg(target_os = "linux")]

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use super::common::{s, scratch, small_dataset, small_model};

/// Runs the binary with `args`, killing it after `limit`: `None` when it had to be killed.
fn run_within(args: &[&str], limit: Duration) -> Option<(i32, String)> {
    let mut child = Command::new(env!("CARGO_BIN_EXE_inertial-platform"))
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the binary starts");
    let start = Instant::now();
    loop {
        if let Some(status) = child.try_wait().expect("wait") {
            let mut stderr = String::new();
            std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut stderr).unwrap();
            return Some((status.code().unwrap_or(-1), stderr));
        }
        if start.elapsed() > limit {
            let _ = child.kill();
            let _ = child.wait();
            return None;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn mkfifo(path: &Path) {
    let status = Command::new("mkfifo")
        .arg(path)
        .status()
        .expect("mkfifo runs");
    assert!(status.success(), "mkfifo {}", path.display());
}

/// Copies every file of `from` into the new directory `to`.
fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        std::fs::copy(entry.path(), to.join(entry.file_name())).unwrap();
    }
}

/// `args` must end within 20 s with exit 2 and one line naming `path` and `kind`.
fn refused(args: &[&str], path: &Path, kind: &str) {
    let (code, stderr) = run_within(args, Duration::from_secs(20))
        .unwrap_or_else(|| panic!("{args:?} still ran after 20 s (reading {kind})"));
    assert_eq!(code, 2, "{args:?}: {stderr}");
    assert_eq!(stderr.trim_end().lines().count(), 1, "{args:?}: {stderr}");
    assert!(stderr.contains(s(path)), "{args:?}: {stderr}");
    assert!(
        stderr.contains(&format!("it is {kind}, not a regular file")),
        "{args:?}: {stderr}"
    );
}

#[test]
fn a_fifo_a_device_or_a_directory_in_a_dataset_is_refused_at_once() {
    let dir = scratch("special-dataset");
    let data = small_dataset(&dir);
    let out = dir.join("model");
    for (name, file, kind) in [
        ("csv-fifo", "dataset.csv", "a FIFO (named pipe)"),
        ("meta-fifo", "metadata.json", "a FIFO (named pipe)"),
        ("csv-zero", "dataset.csv", "a character device"),
        ("meta-zero", "metadata.json", "a character device"),
        ("csv-dir", "dataset.csv", "a directory"),
    ] {
        let case = dir.join(name);
        copy_dir(&data, &case);
        let path = case.join(file);
        std::fs::remove_file(&path).unwrap();
        match kind {
            "a FIFO (named pipe)" => mkfifo(&path),
            "a character device" => std::os::unix::fs::symlink("/dev/zero", &path).unwrap(),
            _ => std::fs::create_dir(&path).unwrap(),
        }
        refused(
            &["identify", "--data", s(&case), "--out", s(&out)],
            &path,
            kind,
        );
        assert!(!out.exists(), "{name}: nothing written");
        if file == "metadata.json" {
            let again = dir.join(format!("{name}-again"));
            refused(
                &["collect", "--from-metadata", s(&path), "--out", s(&again)],
                &path,
                kind,
            );
            assert!(!again.exists(), "{name}: nothing written");
        }
    }
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn a_fifo_or_a_device_in_a_model_directory_is_refused_at_once() {
    let dir = scratch("special-model");
    for (name, file, kind) in [
        ("json-fifo", "model.json", "a FIFO (named pipe)"),
        ("trees-fifo", "trees.txt", "a FIFO (named pipe)"),
        ("trees-zero", "trees.txt", "a character device"),
    ] {
        let model = dir.join(name);
        copy_dir(small_model(), &model);
        let path = model.join(file);
        std::fs::remove_file(&path).unwrap();
        if kind.contains("FIFO") {
            mkfifo(&path);
        } else {
            std::os::unix::fs::symlink("/dev/zero", &path).unwrap();
        }
        refused(
            &[
                "simulate",
                "--controller",
                "em-mpc",
                "--model",
                s(&model),
                "--duration",
                "1",
                "--json",
            ],
            &path,
            kind,
        );
    }
    std::fs::remove_dir_all(dir).unwrap();
}

/// As [`refused`] for messages that name the directory and the file apart (a shard).
fn refused_naming(args: &[&str], parts: &[&str]) {
    let (code, stderr) = run_within(args, Duration::from_secs(20))
        .unwrap_or_else(|| panic!("{args:?} still ran after 20 s"));
    assert_eq!(code, 2, "{args:?}: {stderr}");
    assert_eq!(stderr.trim_end().lines().count(), 1, "{args:?}: {stderr}");
    for part in parts {
        assert!(stderr.contains(part), "{args:?}: `{part}` not in {stderr}");
    }
}

#[test]
fn a_fifo_or_a_device_as_the_config_file_or_a_shards_jobs_file_is_refused_at_once() {
    let dir = scratch("special-config");
    let fifo = dir.join("config.toml");
    mkfifo(&fifo);
    let zero = dir.join("zero.toml");
    std::os::unix::fs::symlink("/dev/zero", &zero).unwrap();
    for (config, kind) in [
        (&fifo, "a FIFO (named pipe)"),
        (&zero, "a character device"),
    ] {
        refused(
            &[
                "--config",
                s(config),
                "simulate",
                "--duration",
                "1",
                "--json",
            ],
            config,
            kind,
        );
    }
    // `reproduce --merge` reads each shard's jobs.json.
    let (one, two, out) = (dir.join("shard-1"), dir.join("shard-2"), dir.join("report"));
    for shard in [&one, &two] {
        std::fs::create_dir(shard).unwrap();
    }
    mkfifo(&one.join("jobs.json"));
    std::os::unix::fs::symlink("/dev/zero", two.join("jobs.json")).unwrap();
    refused_naming(
        &["reproduce", "--merge", s(&one), s(&two), "--out", s(&out)],
        &[
            s(&one),
            "jobs.json",
            "it is a FIFO (named pipe), not a regular file",
        ],
    );
    refused_naming(
        &["reproduce", "--merge", s(&two), "--out", s(&out)],
        &[
            s(&two),
            "jobs.json",
            "it is a character device, not a regular file",
        ],
    );
    assert!(!out.exists());
    std::fs::remove_dir_all(dir).unwrap();
}

/// The library's reader of a compensation file alone (`identify::compensation::read_compensation`).
#[test]
fn a_fifo_as_a_compensation_file_is_refused_at_once() {
    let dir = scratch("special-compensation");
    mkfifo(&dir.join("compensation.json"));
    let (send, receive) = std::sync::mpsc::channel();
    let at = dir.clone();
    std::thread::spawn(move || {
        let result = inertial_platform::identify::compensation::read_compensation(
            &at,
            "compensation.json",
            "0",
        );
        let _ = send.send(result.map(|_| ()).map_err(|e| e.to_string()));
    });
    let result = receive
        .recv_timeout(Duration::from_secs(20))
        .expect("read_compensation still blocked after 20 s");
    let message = result.expect_err("a FIFO is no compensation file");
    assert!(
        message.contains("it is a FIFO (named pipe), not a regular file"),
        "{message}"
    );
    std::fs::remove_dir_all(dir).unwrap();
}
