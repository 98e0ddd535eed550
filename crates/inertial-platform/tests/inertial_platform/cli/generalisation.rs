//! `generalisation`: the command line, a tiny run and its files.

use super::common::{run, s, scratch, success};

fn stderr_of(output: &std::process::Output) -> String {
    String::from_utf8_lossy(&output.stderr).into_owned()
}

#[test]
fn help_lists_the_command_and_its_options() {
    let help = success(&run(&["--help"]));
    assert!(help.contains("generalisation"), "{help}");
    let help = success(&run(&["generalisation", "--help"]));
    for option in [
        "--quick",
        "--at",
        "--seeds",
        "--kp",
        "--residual-leaves",
        "--residual-learning-rate",
        "--out",
        "--json",
        "--compensation-guard",
        "--compensation-p-change",
        "--mpc-samples",
        "--config",
    ] {
        assert!(
            help.contains(option),
            "{option} missing from generalisation --help"
        );
    }
    // The EM-MPC options that do not apply here (refused if given) are not offered.
    for option in ["--model", "--compensation ", "--allow-plant-mismatch"] {
        assert!(!help.contains(option), "{option} in generalisation --help");
    }
}

#[test]
fn bad_input_exits_2_naming_the_option_before_any_work() {
    for (args, named) in [
        (vec!["generalisation", "--at", "5"], "--at"),
        (vec!["generalisation", "--at", "5:3.2,x:4"], "--at"),
        (vec!["generalisation", "--at", "95:3.2"], "--at"),
        (
            vec!["generalisation", "--residual-leaves", "1"],
            "--residual-leaves",
        ),
        (vec!["generalisation", "--model", "m"], "--model"),
    ] {
        let output = run(&args);
        let stderr = stderr_of(&output);
        assert_eq!(output.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.contains(named), "{args:?}: {stderr}");
    }
    let dir = scratch("generalisation-config");
    let config = dir.join("bad.toml");
    std::fs::write(&config, "[generalisation]\nseeds = [1]\nquik = true\n").unwrap();
    let output = run(&["--config", s(&config), "generalisation"]);
    let stderr = stderr_of(&output);
    assert_eq!(output.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("quik"), "{stderr}");
    std::fs::remove_dir_all(dir).unwrap();
}

/// A tiny run (the quick budget, one test, one seed; about a second in release) writes
/// rows.json with every row's per-seed figures and diagnostics and table.md as printed, the
/// same for one and two threads.
#[test]
fn a_tiny_run_writes_its_rows_and_table_for_any_thread_count() {
    let dir = scratch("generalisation-run");
    let rows_of = |threads: &str| {
        let out = dir.join(format!("threads-{threads}"));
        let stdout = success(&run(&[
            "--threads",
            threads,
            "generalisation",
            "--quick",
            "--at",
            "5:3.2",
            "--seeds",
            "2",
            "--out",
            s(&out),
        ]));
        let table = std::fs::read_to_string(out.join("table.md")).unwrap();
        assert_eq!(stdout, table);
        // Header, separator and the four rows (none, paper's, ours, grid-trained).
        assert_eq!(table.lines().count(), 6, "{table}");
        assert!(table.lines().skip(2).all(|l| l.starts_with("| (5, 3.2) |")));
        let text = std::fs::read_to_string(out.join("rows.json")).unwrap();
        let rows: Vec<serde_json::Value> = serde_json::from_str(&text).unwrap();
        assert_eq!(rows.len(), 4);
        for row in &rows {
            assert_eq!(row["seeds"], serde_json::json!([2]));
            let theta = row["per_seed_deg"][0].as_f64().unwrap();
            assert!(theta.is_finite() && theta > 0.0, "{row}");
            let d = &row["per_seed_diagnostics"][0];
            assert_eq!(d["frequency_hz"].as_f64(), Some(3.2), "{row}");
            assert!(d["pwm_change_rms"].as_f64().unwrap().is_finite(), "{row}");
        }
        let adaptive = rows
            .iter()
            .find(|r| r["compensation"] == "adaptive")
            .unwrap();
        assert!(
            adaptive["per_seed_compensation"][0].is_object(),
            "{adaptive}"
        );
        // Without the wall-clock step times the rows do not depend on the thread count.
        rows.into_iter()
            .map(|mut r| {
                let map = r.as_object_mut().unwrap();
                map.remove("step_time_us_median");
                map.remove("step_time_us_p99");
                r
            })
            .collect::<Vec<_>>()
    };
    assert_eq!(rows_of("1"), rows_of("2"));
    std::fs::remove_dir_all(dir).unwrap();
}
