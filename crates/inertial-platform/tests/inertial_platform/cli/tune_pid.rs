//! `tune-pid` on a tiny grid.

use super::common::{last_line_json, run, success};

#[test]
fn tiny_search_improves_on_or_equals_its_start_and_reports_the_default() {
    let out = success(&run(&[
        "tune-pid",
        "--amplitude",
        "6",
        "--frequency",
        "4.8",
        "--seeds",
        "1",
        "--duration",
        "7",
        "--kp-grid",
        "0.5",
        "--ki-grid",
        "1",
        "--kd-grid",
        "0.18",
        "--budget",
        "6",
        "--json",
    ]));
    let json = last_line_json(&out);
    let outcome = &json["outcome"];
    assert_eq!(outcome["grid_evaluations"], 1);
    assert_eq!(outcome["refine_evaluations"], 6);
    let default = outcome["default_pid"]["mean_abs_angle_deg"]
        .as_f64()
        .unwrap();
    let best = outcome["best"]["mean_abs_angle_deg"].as_f64().unwrap();
    let baseline = outcome["baseline_hold"]["mean_abs_angle_deg"]
        .as_f64()
        .unwrap();
    // The grid's only point is the default PID, so the best can only be as good or better.
    assert!(best <= default, "{best} > {default}");
    assert!(default < baseline);
    assert_eq!(outcome["best"]["verdict"], "accepted");
    assert!(outcome["best"]["saturated_fraction"].as_f64().unwrap() <= 0.01);
}

#[test]
fn saturating_gains_are_rejected() {
    let out = success(&run(&[
        "tune-pid",
        "--seeds",
        "1",
        "--duration",
        "7",
        "--kp-grid",
        "1.0",
        "--ki-grid",
        "0.5",
        "--kd-grid",
        "0.3",
        "--budget",
        "0",
        "--json",
    ]));
    let outcome = &last_line_json(&out)["outcome"];
    // (1.0, 0.5, 0.3) saturates the PWM about 19% of the time at (8, 4.8).
    assert_eq!(outcome["accepted"], 0);
    assert!(outcome["best"].is_null());
}
