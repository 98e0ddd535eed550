//! `collect`: the CSV and metadata, regeneration from the metadata, thread-count independence.

use super::common::{run, run_with_env, s, scratch, success};

const HEADER: &str =
    "t_end_s,k,u_pwm,y_p_dps,y_b_dps,amplitude_deg,frequency_hz,seed,theta_deg,theta_base_deg";

#[test]
fn writes_csv_and_metadata_that_regenerate_the_same_csv() {
    let dir = scratch("collect");
    let first = dir.join("first");
    let args = [
        "collect",
        "--out",
        s(&first),
        "--conditions",
        "6:4.8,8:3.2",
        "--seeds",
        "1,2",
        "--duration",
        "4",
        "--gain-jitter",
        "0.3",
    ];
    let stdout = success(&run(&args));
    assert!(stdout.contains("collected 4 runs"), "{stdout}");

    let csv = std::fs::read_to_string(first.join("dataset.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(lines.next().unwrap(), HEADER);
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 4 * 200);
    assert!(rows.iter().all(|r| r.len() == 10));
    // Ordered by condition, then seed; k restarts at 0 per run.
    let key = |r: &Vec<&str>| (r[5].to_owned(), r[6].to_owned(), r[7].to_owned());
    assert_eq!(key(&rows[0]), ("6".into(), "4.8".into(), "1".into()));
    assert_eq!(key(&rows[200]), ("6".into(), "4.8".into(), "2".into()));
    assert_eq!(key(&rows[400]), ("8".into(), "3.2".into(), "1".into()));
    assert_eq!(rows[200][1], "0");
    for r in &rows {
        let u: f64 = r[2].parse().unwrap();
        assert!((40.0..=60.0).contains(&u));
        let theta: f64 = r[8].parse().unwrap();
        assert!(theta.is_finite());
    }
    // The excitation is on by default: commands vary during the calibration-free part even
    // where the PID alone would be smooth, and stay at 50 before 2 s (PID calibrating).
    assert!(rows[..95].iter().all(|r| r[2] == "50"));

    let metadata: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(first.join("metadata.json")).unwrap())
            .unwrap();
    assert_eq!(metadata["format"], "inertial-platform-dataset");
    assert_eq!(metadata["crate_version"], env!("CARGO_PKG_VERSION"));
    assert_eq!(metadata["settings"]["seeds"], serde_json::json!([1, 2]));
    assert_eq!(metadata["settings"]["gain_jitter"], 0.3);
    assert_eq!(metadata["settings"]["plant"]["inertia"], 1.5e-3);
    assert_eq!(metadata["settings"]["noise"]["white_noise"], true);
    assert_eq!(
        metadata["settings"]["excitation"]["step_amplitude_pwm"],
        2.0
    );
    let runs = metadata["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 4);
    assert_eq!(runs[1]["first_row"], 200);
    // Jittered gains differ between seeds.
    assert_ne!(runs[0]["gains"], runs[1]["gains"]);

    let second = dir.join("second");
    let meta_path = first.join("metadata.json");
    success(&run(&[
        "collect",
        "--from-metadata",
        s(&meta_path),
        "--out",
        s(&second),
    ]));
    let regenerated = std::fs::read_to_string(second.join("dataset.csv")).unwrap();
    assert!(regenerated == csv, "regenerated CSV differs");
    assert_eq!(
        std::fs::read_to_string(second.join("metadata.json")).unwrap(),
        std::fs::read_to_string(&meta_path).unwrap()
    );
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn output_does_not_depend_on_the_thread_count() {
    let dir = scratch("threads");
    let mut outputs = Vec::new();
    for threads in ["1", "2", "5"] {
        let out = dir.join(threads);
        success(&run_with_env(
            &[
                "collect",
                "--out",
                s(&out),
                "--conditions",
                "4:2.4,10:6.4,6:3.2",
                "--seeds",
                "3,1",
                "--duration",
                "3",
            ],
            &[("RAYON_NUM_THREADS", threads)],
        ));
        outputs.push(std::fs::read(out.join("dataset.csv")).unwrap());
    }
    assert!(outputs[0] == outputs[1] && outputs[1] == outputs[2]);
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn excitation_off_and_hold_give_constant_commands() {
    let dir = scratch("excitation-off");
    let out = dir.join("run");
    success(&run(&[
        "collect",
        "--out",
        s(&out),
        "--conditions",
        "6:4.8",
        "--seeds",
        "1",
        "--duration",
        "3",
        "--controller",
        "hold",
        "--pwm",
        "53",
        "--excitation",
        "off",
    ]));
    let csv = std::fs::read_to_string(out.join("dataset.csv")).unwrap();
    assert!(
        csv.lines()
            .skip(1)
            .all(|l| l.split(',').nth(2) == Some("53"))
    );
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn metadata_with_unknown_key_is_rejected() {
    let dir = scratch("bad-metadata");
    let meta = dir.join("metadata.json");
    std::fs::write(
        &meta,
        r#"{"format": "inertial-platform-dataset", "extra": 1}"#,
    )
    .unwrap();
    let output = run(&["collect", "--from-metadata", s(&meta), "--out", s(&dir)]);
    assert_eq!(output.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(stderr.contains("metadata.json"), "{stderr}");
    assert!(!dir.join("dataset.csv").exists());
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn config_sets_collect_options_and_the_command_line_overrides() {
    let dir = scratch("collect-config");
    let out = dir.join("data");
    let config = dir.join("config.toml");
    std::fs::write(
        &config,
        format!(
            "threads = 1\n[collect]\nout = \"{}\"\nconditions = [\"6:4.8\", \"4:2.4\"]\n\
             seeds = [1]\nduration = 2.0\nexcitation-steps = 1.5\ngain-jitter = 0.0\n\
             [plant]\ninertia = 2e-3\n",
            s(&out)
        ),
    )
    .unwrap();
    success(&run(&["--config", s(&config), "collect", "--seeds", "7,8"]));
    let metadata: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("metadata.json")).unwrap()).unwrap();
    let settings = &metadata["settings"];
    assert_eq!(settings["seeds"], serde_json::json!([7, 8]));
    assert_eq!(settings["conditions"][1]["amplitude_deg"], 4.0);
    assert_eq!(settings["duration_s"], 2.0);
    assert_eq!(settings["excitation"]["step_amplitude_pwm"], 1.5);
    assert_eq!(settings["gain_jitter"], 0.0);
    assert_eq!(settings["plant"]["inertia"], 2e-3);
    assert_eq!(metadata["runs"].as_array().unwrap().len(), 4);
    std::fs::remove_dir_all(dir).unwrap();
}
