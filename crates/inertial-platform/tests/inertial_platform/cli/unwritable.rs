//! An output directory where nothing can be written (sysfs refuses new files, to root too):
//! `identify` refuses it before the fit, with exit 2 and nothing written, as `collect` does
//! before its runs. Before (data audit, 2026-12-25), `identify` fitted the model first and
//! then failed to write it, with exit 1.
#![cfg(target_os = "linux")]

use std::path::Path;

use super::common::{run, s, scratch, small_dataset};

#[test]
fn an_output_in_a_place_that_cannot_be_written_is_refused_before_the_work() {
    let dir = scratch("unwritable");
    let data = small_dataset(&dir);
    for (out, unwritable) in [
        ("/sys/kernel/inertial-platform-test-model", "`/sys/kernel`"),
        ("/sys/inertial-platform-test/model", "`/sys`"),
    ] {
        for args in [
            vec!["identify", "--data", s(&data), "--out", out],
            vec![
                "collect",
                "--conditions",
                "8:4.8",
                "--seeds",
                "1",
                "--duration",
                "1",
                "--out",
                out,
            ],
        ] {
            let output = run(&args);
            let stderr = String::from_utf8_lossy(&output.stderr);
            assert_eq!(output.status.code(), Some(2), "{args:?}: {stderr}");
            assert_eq!(stderr.trim_end().lines().count(), 1, "{stderr}");
            assert!(stderr.contains(unwritable), "{args:?}: {stderr}");
            assert!(output.stdout.is_empty(), "{args:?}: the work ran");
            assert!(!Path::new(out).exists());
        }
    }
    std::fs::remove_dir_all(dir).unwrap();
}
