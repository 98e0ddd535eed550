//! The vibration compensation on the platform: the model directory's `compensation.json`
//! (round trip, strict reading), the EM-MPC's compensation settings, and, on a small budget,
//! that our adaptive compensation does not lose to no compensation at a condition the model
//! was not identified at.

use std::path::PathBuf;
use std::sync::OnceLock;

use inertial_platform::control::{
    CompensationKind, CompensationSettings, EmMpc, EmMpcError, EmMpcSettings,
};
use inertial_platform::experiments::generalisation::{
    GeneralisationSettings, GeneralisationTest, RowKind, generalisation,
};
use inertial_platform::experiments::{CollectSettings, Condition, collect};
use inertial_platform::identify::{
    COMPENSATION_FILE, CompensationFitSettings, FittedCompensation, Identified, IdentifyError,
    IdentifySettings, LoadedDataset, MODEL_FILE, ModelExpectations, fit_compensation, identify,
    read_model, write_model_with,
};

fn data(conditions: Vec<Condition>, seeds: Vec<u64>, duration_s: f64) -> LoadedDataset {
    let settings = CollectSettings {
        conditions,
        seeds,
        duration_s,
        ..CollectSettings::default()
    };
    LoadedDataset::from_dataset(&collect(&settings, &|| {}).unwrap())
}

/// A model at (8, 4.8) and its compensation fitted on four other conditions.
fn fitted() -> &'static (Identified, FittedCompensation) {
    static FITTED: OnceLock<(Identified, FittedCompensation)> = OnceLock::new();
    FITTED.get_or_init(|| {
        let main = data(vec![Condition::new(8.0, 4.8)], vec![1, 2], 10.0);
        let identified = identify(&[main], &IdentifySettings::default()).unwrap();
        let grid = data(
            vec![
                Condition::new(6.0, 3.2),
                Condition::new(6.0, 4.8),
                Condition::new(10.0, 3.2),
                Condition::new(10.0, 4.8),
            ],
            vec![1],
            8.0,
        );
        let fit = CompensationFitSettings {
            clusters: 6,
            ..CompensationFitSettings::default()
        };
        let c = fit_compensation(
            &identified.model,
            &[grid],
            IdentifySettings::default().gyro,
            &fit,
        )
        .unwrap();
        (identified, c)
    })
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!(
        "sampo-generalisation-{name}-{}",
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

#[test]
fn the_compensation_round_trips_through_the_model_directory() {
    let (identified, c) = fitted();
    assert_eq!(c.conditions.len(), 4);
    assert_eq!(c.paper.num_clusters(), 6);
    let dir = temp_dir("round-trip");
    let paths = write_model_with(&dir, identified, Some(c)).unwrap();
    assert!(paths.iter().any(|p| p.ends_with(COMPENSATION_FILE)));
    let loaded = read_model(&dir, ModelExpectations::default()).unwrap();
    let back = loaded
        .compensation
        .expect("the compensation is listed in model.json");
    assert_eq!(back.paper.to_parts(), c.paper.to_parts());
    assert_eq!(back.conditions, c.conditions);
    // A model without one reads back without one.
    let plain = temp_dir("plain");
    write_model_with(&plain, identified, None).unwrap();
    assert!(
        read_model(&plain, ModelExpectations::default())
            .unwrap()
            .compensation
            .is_none()
    );
    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::fs::remove_dir_all(&plain);
}

#[test]
fn a_damaged_compensation_file_is_a_typed_error() {
    let (identified, c) = fitted();
    let dir = temp_dir("damaged");
    write_model_with(&dir, identified, Some(c)).unwrap();
    let file = dir.join(COMPENSATION_FILE);
    let text = std::fs::read_to_string(&file).unwrap();
    // Changed content: the SHA-256 in model.json no longer matches.
    std::fs::write(
        &file,
        text.replace("\"format_version\": 1", "\"format_version\": 2"),
    )
    .unwrap();
    match read_model(&dir, ModelExpectations::default()) {
        Err(IdentifyError::Model { path, message, .. }) => {
            assert!(path.ends_with(COMPENSATION_FILE));
            assert!(message.contains("SHA-256"), "{message}");
        }
        other => panic!("{other:?}"),
    }
    // Missing file.
    std::fs::remove_file(&file).unwrap();
    assert!(matches!(
        read_model(&dir, ModelExpectations::default()),
        Err(IdentifyError::Io { .. })
    ));
    // model.json naming another file.
    std::fs::write(&file, &text).unwrap();
    let model = dir.join(MODEL_FILE);
    let json = std::fs::read_to_string(&model).unwrap();
    std::fs::write(
        &model,
        json.replace("\"compensation.json\"", "\"other.json\""),
    )
    .unwrap();
    match read_model(&dir, ModelExpectations::default()) {
        Err(IdentifyError::Model { field, .. }) => assert_eq!(field, "compensation.file"),
        other => panic!("{other:?}"),
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_papers_compensation_needs_a_fitted_one_and_settings_are_validated() {
    let (identified, c) = fitted();
    let paper = EmMpcSettings {
        compensation: CompensationSettings {
            kind: CompensationKind::Paper,
            ..CompensationSettings::default()
        },
        ..EmMpcSettings::default()
    };
    match EmMpc::new(identified.model.clone(), paper) {
        Err(EmMpcError::InvalidSetting(e)) => {
            assert_eq!(e.field(), "compensation.kind");
        }
        other => panic!("{:?}", other.map(|_| ())),
    }
    EmMpc::with_compensation(identified.model.clone(), Some(c.paper.clone()), paper).unwrap();
    type Change = fn(&mut CompensationSettings);
    let cases: [(Change, &str); 4] = [
        (|s| s.forgetting = 0.0, "compensation.forgetting"),
        (
            |s| s.max_correction_dps = f64::NAN,
            "compensation.max_correction_dps",
        ),
        (|s| s.reset_tolerance = -1.0, "compensation.reset_tolerance"),
        (
            |s| s.features.rate_scale = 0.0,
            "compensation.features.rate_scale",
        ),
    ];
    for (change, name) in cases {
        let mut settings = EmMpcSettings::default();
        change(&mut settings.compensation);
        match settings.validate() {
            Err(EmMpcError::InvalidSetting(e)) => assert_eq!(e.field(), name),
            other => panic!("{name}: {other:?}"),
        }
    }
}

/// The target on a small budget: the model identified at (8, 4.8) alone, controlled at
/// (5, 3.2) with our adaptive compensation, does not lose to no compensation (by more than
/// the seeds' spread allows) and stays in the PWM bounds.
#[test]
fn ours_does_not_lose_to_no_compensation_off_the_training_condition() {
    let settings = none_and_ours_at(5.0, 3.2, &[1, 2]);
    let report = generalisation(&settings, &|_| {}).unwrap();
    let [none, ours] = &report.rows[..] else {
        panic!("{:?}", report.rows)
    };
    for r in [none, ours] {
        assert!(r.mean_abs_angle_deg.is_finite());
        assert!(r.pwm_min >= 40.0 && r.pwm_max <= 60.0, "{r:?}");
        // Per seed the run's diagnostics over (5, 10] s, the same PWM range as the row's.
        assert_eq!(r.per_seed_diagnostics.len(), 2);
        for d in &r.per_seed_diagnostics {
            let d = d.expect("the runs are recorded");
            assert_eq!((d.window_steps, d.frequency_hz), (250, 3.2));
            assert!(d.pwm_min >= r.pwm_min && d.pwm_max <= r.pwm_max, "{d:?}");
            assert!(d.pwm.is_some() && d.angle_deg.is_some(), "{d:?}");
        }
    }
    // The adaptive state on ours' rows only, with its trial (the guard is on by default).
    assert_eq!(none.per_seed_compensation, [None, None]);
    for c in &ours.per_seed_compensation {
        let c = c.expect("ours has an adaptive state");
        assert!(c.observations > 0 && c.trial.is_some(), "{c:?}");
    }
    assert!(
        ours.mean_abs_angle_deg <= 1.05 * none.mean_abs_angle_deg,
        "ours {} vs none {}",
        ours.mean_abs_angle_deg,
        none.mean_abs_angle_deg
    );
}

/// Where the actuator saturates (11 deg at 5.6 Hz, beyond the grid), the correction that
/// removes half the one-step error energy makes the EM-MPC worse (through the preset's weight
/// on the PWM change, see the next test); the guard's
/// closed-loop trial finds it out and keeps ours close to no compensation (the trial's own
/// candidate blocks cost a little), while without the guard ours loses clearly. On this small
/// budget (the test prints them; on 6c37956): none 0.128, ours 0.139, unguarded 0.237 deg.
#[test]
fn the_guard_keeps_ours_from_losing_where_the_actuator_saturates() {
    let base = GeneralisationSettings {
        duration_s: 14.0,
        ..none_and_ours_at(11.0, 5.6, &[1, 2])
    };
    let mut unguarded = base.clone();
    unguarded.rows = vec![RowKind::Main(CompensationKind::Adaptive)];
    unguarded.em_mpc.compensation.guard = false;
    let guarded = generalisation(&base, &|_| {}).unwrap();
    let [none, ours] = &guarded.rows[..] else {
        panic!("{:?}", guarded.rows)
    };
    let unguarded = generalisation(&unguarded, &|_| {}).unwrap();
    let (none, ours, raw) = (
        none.mean_abs_angle_deg,
        ours.mean_abs_angle_deg,
        unguarded.rows[0].mean_abs_angle_deg,
    );
    eprintln!("none {none} ours {ours} unguarded {raw}");
    assert!(raw > 1.2 * none, "unguarded {raw} vs none {none}");
    assert!(ours <= 1.15 * none, "ours {ours} vs none {none}");
    assert!(
        ours - none < 0.25 * (raw - none),
        "the guard removed too little of the loss: none {none} ours {ours} unguarded {raw}"
    );
}

/// What makes the correction lose where the PWM nears its bounds (docs/inertial-platform.md,
/// "What makes the correction lose at (9, 5.6) and (11, 5.6)"): the preset's weight on the squared PWM
/// change, not the saturation. At (9, 5.6) the unguarded correction loses to no compensation
/// with the weight of the preset of that time (0.03, rate limit 10, N 4) and wins without it
/// (and without the rate limit). On this small budget: with 0.03 none 0.150, ours 0.303;
/// without the change term and the rate limit none 0.205, ours 0.157.
#[test]
fn the_correction_loses_at_9_5_6_only_through_the_pwm_change_weight() {
    let run = |p_change: f64, rate_limit: Option<f64>| {
        let mut settings = GeneralisationSettings {
            duration_s: 14.0,
            ..none_and_ours_at(9.0, 5.6, &[1, 2])
        };
        settings.em_mpc.compensation.guard = false;
        settings.em_mpc.horizon = 4;
        settings.em_mpc.p_change = p_change;
        settings.em_mpc.rate_limit = rate_limit;
        let report = generalisation(&settings, &|_| {}).unwrap();
        let [none, ours] = &report.rows[..] else {
            panic!("{:?}", report.rows)
        };
        (none.mean_abs_angle_deg, ours.mean_abs_angle_deg)
    };
    // The horizon, change weight and rate limit of the tuned preset when this was measured
    // (2026-12-24, before N 3 and 0.005), fixed here so the claim does not move with the preset.
    let (none, ours) = run(0.03, Some(10.0));
    let (none_free, ours_free) = run(0.0, None);
    eprintln!(
        "0.03 on the change: none {none} ours {ours}; no change term none {none_free} ours {ours_free}"
    );
    assert!(
        ours > 1.2 * none,
        "with the change weight: ours {ours} none {none}"
    );
    assert!(
        ours_free < 0.9 * none_free,
        "without it: ours {ours_free} none {none_free}"
    );
}

/// `compensation.p_change`: the weight on the PWM change while our correction applies, the
/// EM-MPC's own otherwise (so the trial compares the two settings as wholes). At (9, 5.6),
/// with the correction always applied (unguarded): the uncorrected loop does not see the
/// option, the EM-MPC's own weight given as the option changes nothing, and another weight
/// changes ours (on this small budget, seed 1: 0.255 -> 0.146 with 0; none 0.133).
#[test]
fn the_change_weight_while_correcting_acts_on_the_corrected_steps_only() {
    let run = |p_change: Option<f64>| {
        let mut settings = none_and_ours_at(9.0, 5.6, &[1]);
        settings.em_mpc.p_change = 0.03;
        settings.em_mpc.compensation.guard = false;
        settings.em_mpc.compensation.p_change = p_change;
        let report = generalisation(&settings, &|_| {}).unwrap();
        let [none, ours] = &report.rows[..] else {
            panic!("{:?}", report.rows)
        };
        (none.mean_abs_angle_deg, ours.mean_abs_angle_deg)
    };
    let (none, ours) = run(None);
    let (none_same, ours_same) = run(Some(0.03));
    let (none_zero, ours_zero) = run(Some(0.0));
    eprintln!("none {none} ours {ours}; 0.03 while correcting {ours_same}; 0 {ours_zero}");
    assert_eq!((none, ours), (none_same, ours_same));
    assert_eq!(none, none_zero);
    assert!(
        (ours_zero - ours).abs() > 1e-4,
        "ours {ours} with 0 {ours_zero}"
    );
}

/// Quick settings with two rows, no compensation and ours (adaptive), at one test condition.
fn none_and_ours_at(
    amplitude_deg: f64,
    frequency_hz: f64,
    seeds: &[u64],
) -> GeneralisationSettings {
    GeneralisationSettings {
        tests: vec![GeneralisationTest::at(amplitude_deg, frequency_hz)],
        rows: vec![
            RowKind::Main(CompensationKind::None),
            RowKind::Main(CompensationKind::Adaptive),
        ],
        seeds: seeds.to_vec(),
        ..GeneralisationSettings::quick()
    }
}
