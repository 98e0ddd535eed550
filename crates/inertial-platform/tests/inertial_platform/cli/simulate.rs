//! `simulate`: JSON output, golden agreement, plots, config precedence.

use super::common::{golden_mean, last_line_json, run, s, scratch, success};

const KEYS: [&str; 12] = [
    "controller",
    "diagnostics",
    "amplitude_deg",
    "frequency_hz",
    "seed",
    "mean_abs_angle_deg",
    "mean_abs_angle_gyro_deg",
    "pwm_min",
    "pwm_max",
    "saturated_fraction",
    "step_time_us_median",
    "step_time_us_p99",
];

#[test]
fn json_has_every_key_with_sane_values() {
    let out = success(&run(&[
        "simulate",
        "--controller",
        "pid",
        "--amplitude",
        "6",
        "--frequency",
        "4.8",
        "--seed",
        "1",
        "--json",
    ]));
    let json = last_line_json(&out);
    let mut keys: Vec<&str> = json.keys().map(String::as_str).collect();
    keys.sort_unstable();
    let mut expected = KEYS.to_vec();
    expected.sort_unstable();
    assert_eq!(keys, expected);
    let num = |k: &str| {
        json[k]
            .as_f64()
            .unwrap_or_else(|| panic!("{k} is a number"))
    };
    assert_eq!(json["controller"], "pid");
    assert_eq!(num("amplitude_deg"), 6.0);
    assert_eq!(num("frequency_hz"), 4.8);
    assert_eq!(json["seed"], 1);
    // The PID roughly halves the open-loop error (about 1.3 deg at this condition).
    assert!((0.3..1.2).contains(&num("mean_abs_angle_deg")), "{json:?}");
    assert!(
        (0.3..1.2).contains(&num("mean_abs_angle_gyro_deg")),
        "{json:?}"
    );
    assert!(40.0 <= num("pwm_min") && num("pwm_min") < 50.0);
    assert!(50.0 < num("pwm_max") && num("pwm_max") <= 60.0);
    assert!((0.0..=1.0).contains(&num("saturated_fraction")));
    assert!(num("step_time_us_median") >= 0.0);
    assert!(num("step_time_us_p99") >= num("step_time_us_median"));
    let d = &json["diagnostics"];
    assert_eq!(keys_of(d), DIAGNOSTICS_KEYS, "{d}");
    assert!(all_finite(d), "{d}");
    assert_eq!(d["window_steps"], 450);
    assert_eq!(d["pwm_min"], json["pwm_min"]);
    assert_eq!(d["pwm_max"], json["pwm_max"]);
    assert_eq!(d["frequency_hz"], 4.8);
    for part in ["pwm", "angle_deg"] {
        assert_eq!(keys_of(&d[part]), ["amplitude", "phase_deg"], "{d}");
    }
}

const DIAGNOSTICS_KEYS: [&str; 9] = [
    "angle_deg",
    "base_amplitude_deg",
    "frequency_hz",
    "near_bound_fraction",
    "pwm",
    "pwm_change_rms",
    "pwm_max",
    "pwm_min",
    "window_steps",
];

/// The keys of a JSON object, sorted.
fn keys_of(value: &serde_json::Value) -> Vec<&str> {
    let mut keys: Vec<&str> = value
        .as_object()
        .unwrap_or_else(|| panic!("{value} is an object"))
        .keys()
        .map(String::as_str)
        .collect();
    keys.sort_unstable();
    keys
}

/// Every number in `value` is finite and nothing is null.
fn all_finite(value: &serde_json::Value) -> bool {
    match value {
        serde_json::Value::Null => false,
        serde_json::Value::Number(n) => n.as_f64().is_some_and(f64::is_finite),
        serde_json::Value::Array(items) => items.iter().all(all_finite),
        serde_json::Value::Object(map) => map.values().all(all_finite),
        _ => true,
    }
}

/// The EM-MPC's JSON carries the run's diagnostics, and the adaptive compensation's state
/// only when the compensation uses it; the feature options reach the controller.
#[test]
fn em_mpc_json_carries_the_adaptive_state_only_with_the_adaptive_compensation() {
    let model = super::common::small_model();
    let simulate = |options: &[&str]| {
        let mut args = vec![
            "simulate",
            "--controller",
            "em-mpc",
            "--model",
            s(model),
            "--mpc-samples",
            "32",
            "--amplitude",
            "6",
            "--duration",
            "8",
            "--json",
        ];
        args.extend(options);
        last_line_json(&success(&run(&args)))
    };
    let none = simulate(&["--compensation", "none"]);
    assert!(!none.contains_key("compensation"), "{none:?}");
    assert_eq!(keys_of(&none["diagnostics"]), DIAGNOSTICS_KEYS);
    assert!(all_finite(&none["diagnostics"]), "{none:?}");
    assert_eq!(none["diagnostics"]["window_steps"], 150);

    let ours = simulate(&["--compensation", "adaptive"]);
    assert!(all_finite(&ours["diagnostics"]), "{ours:?}");
    let c = &ours["compensation"];
    assert_eq!(
        keys_of(c),
        [
            "applied",
            "coefficients",
            "explained",
            "gain",
            "observations",
            "resets",
            "trial"
        ]
    );
    assert!(all_finite(c), "{c}");
    assert!(c["observations"].as_u64().unwrap() > 0, "{c}");
    assert!((0.0..=1.0).contains(&c["gain"].as_f64().unwrap()), "{c}");
    assert_eq!(
        keys_of(&c["coefficients"]),
        ["base_angle_dps", "base_rate_dps", "bias_dps", "pwm_dps"]
    );
    let trial = &c["trial"];
    assert!(trial["wins"].is_u64() && trial["losses"].is_u64(), "{c}");
    assert!(trial["phase"].is_string(), "{c}");

    let bias = simulate(&[
        "--compensation",
        "adaptive",
        "--compensation-guard",
        "off",
        "--compensation-pwm-feature",
        "off",
        "--compensation-base-features",
        "off",
    ]);
    let c = &bias["compensation"];
    assert!(c["trial"].is_null(), "{c}");
    assert_eq!(c["gain"], 1.0, "{c}");
    let k = &c["coefficients"];
    assert!(k["bias_dps"].as_f64().unwrap().is_finite(), "{c}");
    for feature in ["pwm_dps", "base_rate_dps", "base_angle_dps"] {
        assert!(k[feature].is_null(), "{c}");
    }
}

#[test]
fn noise_free_pid_matches_the_golden_files() {
    for (name, amplitude, frequency, gains) in [
        ("pid_A6_f4.8", "6", "4.8", ["0.5", "1.0", "0.18"]),
        ("pid_A5_f3.2", "5", "3.2", ["0.5", "1.0", "0.18"]),
        ("pid_saturating_A8_f4.8", "8", "4.8", ["1.0", "0.5", "0.3"]),
    ] {
        let out = success(&run(&[
            "simulate",
            "--amplitude",
            amplitude,
            "--frequency",
            frequency,
            "--phase",
            "0",
            "--noise",
            "off",
            "--kp",
            gains[0],
            "--ki",
            gains[1],
            "--kd",
            gains[2],
            "--json",
        ]));
        let mean = last_line_json(&out)["mean_abs_angle_deg"].as_f64().unwrap();
        let golden = golden_mean(name);
        assert!(
            ((mean - golden) / golden).abs() < 1e-6,
            "{name}: {mean} vs golden {golden}"
        );
    }
}

#[test]
fn hold_controller_reports_its_constant_command() {
    let out = success(&run(&[
        "simulate",
        "--controller",
        "hold",
        "--pwm",
        "52",
        "--duration",
        "6",
        "--json",
    ]));
    let json = last_line_json(&out);
    assert_eq!(json["controller"], "hold");
    assert_eq!(json["pwm_min"], 52.0);
    assert_eq!(json["pwm_max"], 52.0);
}

#[test]
fn out_writes_csv_and_valid_svg_and_png() {
    let dir = scratch("plots");
    let out_dir = dir.join("run");
    let stdout = success(&run(&[
        "simulate",
        "--duration",
        "6",
        "--out",
        s(&out_dir),
        "--json",
    ]));
    let json = last_line_json(&stdout);
    let csv = std::fs::read_to_string(out_dir.join("trajectory.csv")).unwrap();
    let mut lines = csv.lines();
    // The first eight columns as before; what happened at each step follows.
    assert_eq!(
        lines.next().unwrap(),
        "k,t_end_s,u_pwm,y_p_dps,y_b_dps,theta_deg,theta_base_deg,gyro_angle_deg,\
         command_source,hold_fault,bad_reading_gyro,bad_reading_kind,\
         bad_reading_inconsistent_with"
    );
    assert_eq!(lines.count(), 300);
    let png = std::fs::read(out_dir.join("trajectory.png")).unwrap();
    assert!(png.len() > 1000);
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    let svg = std::fs::read_to_string(out_dir.join("trajectory.svg")).unwrap();
    let body = svg.trim_start();
    let body = match body.strip_prefix("<?xml") {
        Some(rest) => &rest[rest.find("?>").unwrap() + 2..],
        None => body,
    };
    assert!(body.trim_start().starts_with("<svg"), "{}", &svg[..80]);
    assert!(svg.trim_end().ends_with("</svg>"));
    assert!(svg.contains("platform angle"));
    let summary = std::fs::read_to_string(out_dir.join("summary.json")).unwrap();
    let summary: serde_json::Value = serde_json::from_str(&summary).unwrap();
    assert_eq!(summary["mean_abs_angle_deg"], json["mean_abs_angle_deg"]);
    // No temporary files are left behind.
    let leftovers: Vec<_> = std::fs::read_dir(&out_dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().starts_with('.'))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn command_line_overrides_config_file() {
    let dir = scratch("precedence");
    let config = dir.join("config.toml");
    std::fs::write(
        &config,
        "[simulate]\namplitude = 5.0\nfrequency = 3.2\nseed = 3\nduration = 6.0\n\
         controller = \"hold\"\npwm = 51.0\n",
    )
    .unwrap();
    let from_file = last_line_json(&success(&run(&[
        "--config",
        s(&config),
        "simulate",
        "--json",
    ])));
    assert_eq!(from_file["amplitude_deg"], 5.0);
    assert_eq!(from_file["frequency_hz"], 3.2);
    assert_eq!(from_file["seed"], 3);
    assert_eq!(from_file["controller"], "hold");
    assert_eq!(from_file["pwm_max"], 51.0);

    let overridden = last_line_json(&success(&run(&[
        "simulate",
        "--config",
        s(&config),
        "--amplitude",
        "6",
        "--controller",
        "pid",
        "--json",
    ])));
    assert_eq!(overridden["amplitude_deg"], 6.0);
    assert_eq!(overridden["frequency_hz"], 3.2);
    assert_eq!(overridden["seed"], 3);
    assert_eq!(overridden["controller"], "pid");
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn config_plant_section_changes_the_plant() {
    let dir = scratch("plant");
    let config = dir.join("config.toml");
    std::fs::write(&config, "[plant]\nmotor_on = false\n").unwrap();
    let args = [
        "simulate",
        "--amplitude",
        "6",
        "--phase",
        "0",
        "--noise",
        "off",
        "--controller",
        "hold",
        "--json",
    ];
    let mut with_config = vec!["--config", s(&config)];
    with_config.extend_from_slice(&args);
    let json = last_line_json(&success(&run(&with_config)));
    let mean = json["mean_abs_angle_deg"].as_f64().unwrap();
    let golden = golden_mean("motor_off_A6_f4.8");
    assert!(
        ((mean - golden) / golden).abs() < 1e-6,
        "{mean} vs {golden}"
    );
    let motor_on = last_line_json(&success(&run(&args)));
    assert_ne!(motor_on["mean_abs_angle_deg"], json["mean_abs_angle_deg"]);
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn help_lists_every_option() {
    let help = success(&run(&["simulate", "--help"]));
    for option in [
        "--controller",
        "--amplitude",
        "--frequency",
        "--phase",
        "--seed",
        "--duration",
        "--noise",
        "--white-noise",
        "--sensor-errors",
        "--metric-start",
        "--metric-end",
        "--kp",
        "--ki",
        "--kd",
        "--pwm",
        "--out",
        "--json",
        "--config",
    ] {
        assert!(help.contains(option), "{option} missing from --help");
    }
    let help = success(&run(&["collect", "--help"]));
    for option in [
        "--out",
        "--conditions",
        "--seeds",
        "--excitation",
        "--from-metadata",
        "--decorrelate",
        "--white-noise",
    ] {
        assert!(
            help.contains(option),
            "{option} missing from collect --help"
        );
    }
    let help = success(&run(&["tune-pid", "--help"]));
    for option in [
        "--amplitude",
        "--seeds",
        "--budget",
        "--kp-grid",
        "--json",
        "--initial-step",
        "--min-step",
        "--divergence-angle",
        "--growth-ratio",
        "--metric-start",
        "--sensor-errors",
    ] {
        assert!(
            help.contains(option),
            "{option} missing from tune-pid --help"
        );
    }
}

#[test]
fn help_is_plain_terminal_text() {
    // Doc comments become help text: no rustdoc links or code spans may leak into it.
    for command in [
        vec!["--help"],
        vec!["simulate", "--help"],
        vec!["collect", "--help"],
        vec!["tune-pid", "--help"],
        vec!["identify", "--help"],
        vec!["faults", "--help"],
        vec!["generalisation", "--help"],
        vec!["reproduce", "--help"],
    ] {
        let help = success(&run(&command));
        for syntax in ["`", "[`", "](", "::"] {
            assert!(
                !help.contains(syntax),
                "{command:?} help shows `{syntax}`:\n{help}"
            );
        }
    }
}

#[test]
fn simulate_and_tune_pid_honour_the_config_plant() {
    let dir = scratch("plant-config");
    std::fs::create_dir_all(&dir).unwrap();
    let config = dir.join("light.toml");
    // A lighter platform on a stiffer cable with stronger cogging.
    std::fs::write(
        &config,
        "[plant]\ninertia = 1.0e-3\ncable_stiffness = 0.2\ncogging_torque = 3e-3\n",
    )
    .unwrap();
    for command in [
        vec!["simulate", "--duration", "8", "--json"],
        vec![
            "tune-pid",
            "--seeds",
            "1",
            "--duration",
            "8",
            "--kp-grid",
            "0.5,1",
            "--ki-grid",
            "1",
            "--kd-grid",
            "0.18",
            "--budget",
            "0",
            "--json",
        ],
    ] {
        let default = success(&run(&command));
        let mut with_config = command.clone();
        with_config.extend(["--config", s(&config)]);
        let light = success(&run(&with_config));
        assert_ne!(
            last_line_json(&default),
            last_line_json(&light),
            "{command:?} ignored the [plant] table"
        );
    }
    std::fs::remove_dir_all(dir).unwrap();
}
