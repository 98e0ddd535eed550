//! The learned-model pipeline: identify -> model directory -> EM-MPC. A short run checks that the
//! EM-MPC beats the tuned PID (so CI keeps the README's claim true), and each way a model
//! directory or a dataset can be wrong gives a typed error naming the file and field.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use inertial_platform::control::{
    Controller, EmMpc, EmMpcError, EmMpcPreset, EmMpcSettings, Pid, PidGains, RunSettings,
    SafetyGuard, run_closed_loop,
};
use inertial_platform::experiments::{CollectSettings, Condition, Dataset, collect};
use inertial_platform::identify::{
    Formulation, Identified, IdentifyError, IdentifySettings, LoadedDataset, ModelExpectations,
    PlatformModel, PlatformRegressor, TreeSettings, identify, narx_spec, read_dataset, read_model,
    write_model,
};
use inertial_platform::plant::{NoiseSettings, PlantParams, Simulator, VibrationCondition};
use inertial_platform::report::csv::write_dataset;
use inertial_platform::report::metadata::DatasetMetadata;
use sampo_core::learned::{LinearModel, NonlinearFeature};

/// `tune-pid`'s gains at (8 deg, 4.8 Hz) (README).
const TUNED: PidGains = PidGains {
    kp: 4.362,
    ki: 0.0021,
    kd: 0.180,
};

/// Three 14 s PID runs at (8, 4.8) with the default excitation.
fn dataset() -> &'static Dataset {
    static DATA: OnceLock<Dataset> = OnceLock::new();
    DATA.get_or_init(|| {
        let settings = CollectSettings {
            conditions: vec![Condition::new(8.0, 4.8)],
            seeds: vec![1, 2, 3],
            ..CollectSettings::default()
        };
        collect(&settings, &|| {}).unwrap()
    })
}

fn small_settings(formulation: Formulation) -> IdentifySettings {
    IdentifySettings {
        formulation,
        trees: TreeSettings {
            n_estimators: 8,
            num_leaves: 31,
            ..TreeSettings::paper()
        },
        ..IdentifySettings::default()
    }
}

fn hybrid() -> &'static Identified {
    static MODEL: OnceLock<Identified> = OnceLock::new();
    MODEL.get_or_init(|| {
        identify(
            &[LoadedDataset::from_dataset(dataset())],
            &small_settings(Formulation::Hybrid),
        )
        .unwrap()
    })
}

fn scratch(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("em_mpc_{name}"));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn mean_abs(controller: &mut dyn Controller, seed: u64) -> f64 {
    let condition = VibrationCondition::new(8.0, 4.8);
    let mut plant =
        Simulator::new(PlantParams::default(), condition, NoiseSettings::ON, seed).unwrap();
    let settings = RunSettings {
        duration_s: 9.0,
        ..RunSettings::default()
    };
    let run = run_closed_loop(&mut plant, controller, &settings).unwrap();
    run.metrics.mean_abs_angle_deg.unwrap()
}

#[test]
fn the_em_mpc_beats_the_tuned_pid_on_a_short_run() {
    let identified = hybrid();
    assert!(
        identified.record.held_out.horizon_angle_deg
            < 0.2 * identified.record.persistence.horizon_angle_deg,
        "{:?}",
        identified.record
    );
    let settings = EmMpcSettings {
        samples: 50,
        pid: TUNED,
        seed: 4,
        ..EmMpcSettings::preset(EmMpcPreset::Tuned)
    };
    let mut mpc = SafetyGuard::new(EmMpc::new(identified.model.clone(), settings).unwrap());
    let mpc_mean = mean_abs(&mut mpc, 4);
    let pid_mean = mean_abs(&mut Pid::with_gains(TUNED).unwrap(), 4);
    let stats = mpc.inner().stats();
    assert!(stats.mpc_fraction() > 0.4, "{stats:?}");
    assert_eq!(stats.numerical_errors, 0);
    assert!(
        mpc_mean < 0.2 * pid_mean,
        "EM-MPC {mpc_mean} deg vs tuned PID {pid_mean} deg"
    );
}

#[test]
fn a_model_directory_round_trips() {
    let dir = scratch("round_trip");
    write_model(&dir, hybrid()).unwrap();
    let loaded = read_model(&dir, ModelExpectations::default()).unwrap();
    assert_eq!(loaded.formulation, Formulation::Hybrid);
    // JSON keeps every setting; the errors within the text's last digit.
    let (a, b) = (&loaded.record, &hybrid().record);
    assert_eq!(
        (&a.settings, &a.plant, &a.runs, a.training_rows),
        (&b.settings, &b.plant, &b.runs, b.training_rows)
    );
    assert!((a.held_out.horizon_angle_deg - b.held_out.horizon_angle_deg).abs() < 1e-12);
    // The same predictions: the same one-step errors on the same data.
    let series: Vec<_> = LoadedDataset::from_dataset(dataset())
        .runs
        .iter()
        .map(|r| {
            inertial_platform::identify::PlatformSeries::from_steps(&r.steps, Default::default())
                .unwrap()
        })
        .collect();
    let recordings: Vec<_> = series
        .iter()
        .map(|s| s.recording(Formulation::Hybrid))
        .collect();
    assert_eq!(
        loaded.model.rollout_errors(&recordings, 6).unwrap(),
        hybrid().model.rollout_errors(&recordings, 6).unwrap()
    );
}

fn written(name: &str) -> PathBuf {
    let dir = scratch(name);
    write_model(&dir, hybrid()).unwrap();
    dir
}

fn edit_json(dir: &Path, edit: impl FnOnce(&mut serde_json::Value)) {
    let path = dir.join("model.json");
    let mut value: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    edit(&mut value);
    std::fs::write(&path, value.to_string()).unwrap();
}

fn model_field(error: IdentifyError) -> String {
    match error {
        IdentifyError::Model { field, .. } => field,
        other => panic!("expected a model-file error, got {other:?}"),
    }
}

#[test]
fn a_missing_file_is_an_io_error_naming_it() {
    let dir = written("missing");
    std::fs::remove_file(dir.join("trees.txt")).unwrap();
    match read_model(&dir, ModelExpectations::default()) {
        Err(IdentifyError::Io { path, .. }) => assert!(path.ends_with("trees.txt")),
        other => panic!("{other:?}"),
    }
    std::fs::remove_file(dir.join("model.json")).unwrap();
    match read_model(&dir, ModelExpectations::default()) {
        Err(IdentifyError::Io { path, .. }) => assert!(path.ends_with("model.json")),
        other => panic!("{other:?}"),
    }
}

#[test]
fn a_corrupted_trees_file_is_caught_by_its_hash() {
    let dir = written("corrupted");
    let path = dir.join("trees.txt");
    let mut text = std::fs::read_to_string(&path).unwrap();
    text = text.replacen("leaf_value=", "leaf_value=1", 1);
    std::fs::write(&path, text).unwrap();
    let e = read_model(&dir, ModelExpectations::default()).unwrap_err();
    assert_eq!(model_field(e), "trees.sha256");
}

#[test]
fn a_spec_or_feature_names_that_do_not_match_are_rejected() {
    let dir = written("spec");
    edit_json(&dir, |v| v["spec"]["dt"] = 0.01.into());
    assert_eq!(
        model_field(read_model(&dir, ModelExpectations::default()).unwrap_err()),
        "spec"
    );
    let dir = written("names");
    edit_json(&dir, |v| v["feature_names"][0] = "y(k)".into());
    assert_eq!(
        model_field(read_model(&dir, ModelExpectations::default()).unwrap_err()),
        "feature_names"
    );
    let dir = written("linear");
    edit_json(&dir, |v| {
        v["linear"]["coefficients"].as_array_mut().unwrap().pop();
    });
    assert!(
        model_field(read_model(&dir, ModelExpectations::default()).unwrap_err())
            .starts_with("linear")
    );
    let dir = written("unknown");
    edit_json(&dir, |v| v["extra"] = 1.into());
    let e = read_model(&dir, ModelExpectations::default()).unwrap_err();
    assert!(e.to_string().contains("unknown field"), "{e}");
}

#[test]
fn another_formulation_or_plant_is_rejected() {
    let dir = written("expectations");
    match read_model(
        &dir,
        ModelExpectations {
            formulation: Some(Formulation::Paper),
            plant: None,
        },
    ) {
        Err(IdentifyError::FormulationMismatch {
            expected, found, ..
        }) => {
            assert_eq!((expected, found), ("paper", "hybrid"));
        }
        other => panic!("{other:?}"),
    }
    let lighter = PlantParams {
        inertia: 0.5 * PlantParams::default().inertia,
        ..PlantParams::default()
    };
    match read_model(
        &dir,
        ModelExpectations {
            formulation: None,
            plant: Some(&lighter),
        },
    ) {
        Err(IdentifyError::PlantMismatch { field, .. }) => assert_eq!(field, "inertia"),
        other => panic!("{other:?}"),
    }
    let e = read_model(
        &dir,
        ModelExpectations {
            formulation: Some(Formulation::Hybrid),
            plant: Some(&PlantParams::default()),
        },
    );
    assert!(e.is_ok());
}

fn write_dataset_dir(name: &str) -> PathBuf {
    let dir = scratch(name);
    std::fs::create_dir_all(&dir).unwrap();
    let data = dataset();
    let mut csv = Vec::new();
    write_dataset(&mut csv, data).unwrap();
    std::fs::write(dir.join("dataset.csv"), csv).unwrap();
    let metadata = DatasetMetadata::new(data, "dataset.csv");
    std::fs::write(dir.join("metadata.json"), metadata.to_json()).unwrap();
    dir
}

#[test]
fn a_dataset_reads_back_with_hashes_and_bad_rows_name_their_line() {
    let dir = write_dataset_dir("dataset");
    let loaded = read_dataset(&dir).unwrap();
    assert_eq!(loaded.runs, LoadedDataset::from_dataset(dataset()).runs);
    assert_eq!(loaded.files.len(), 2);
    assert!(loaded.files.iter().all(|f| f.sha256.len() == 64));
    let path = dir.join("dataset.csv");
    let text = std::fs::read_to_string(&path).unwrap();
    let mut lines: Vec<&str> = text.lines().collect();
    let broken = lines[5].replacen(',', ",NaN,", 1);
    lines[5] = &broken;
    std::fs::write(&path, lines.join("\n")).unwrap();
    match read_dataset(&dir) {
        Err(IdentifyError::Csv { line, .. }) => assert_eq!(line, 6),
        other => panic!("{other:?}"),
    }
    let dir = write_dataset_dir("dataset_short");
    let path = dir.join("dataset.csv");
    let text = std::fs::read_to_string(&path).unwrap();
    let short: Vec<&str> = text.lines().take(100).collect();
    std::fs::write(&path, short.join("\n")).unwrap();
    assert!(matches!(read_dataset(&dir), Err(IdentifyError::Csv { .. })));
}

#[test]
fn invalid_identify_settings_name_the_field() {
    let s = IdentifySettings {
        horizon: 0,
        ..IdentifySettings::default()
    };
    match s.validate() {
        Err(IdentifyError::InvalidSetting(e)) => assert_eq!(e.field(), "horizon"),
        other => panic!("expected InvalidSetting, got {other:?}"),
    }
    let s = IdentifySettings {
        friction_scales_dps: vec![0.0],
        ..IdentifySettings::default()
    };
    match s.validate() {
        Err(IdentifyError::InvalidSetting(e)) => assert_eq!(e.field(), "friction_scales_dps[0]"),
        other => panic!("expected InvalidSetting, got {other:?}"),
    }
    let all_held = IdentifySettings {
        held_out_per_condition: 3,
        ..small_settings(Formulation::Hybrid)
    };
    assert!(matches!(
        identify(&[LoadedDataset::from_dataset(dataset())], &all_held),
        Err(IdentifyError::Data(_))
    ));
}

#[test]
fn every_formulation_fits_and_drives_the_plant_safely() {
    for formulation in [Formulation::Paper, Formulation::NarxTrees] {
        let identified = identify(
            &[LoadedDataset::from_dataset(dataset())],
            &small_settings(formulation),
        )
        .unwrap();
        let dir = scratch(formulation.name());
        write_model(&dir, &identified).unwrap();
        let loaded = read_model(&dir, ModelExpectations::default()).unwrap();
        let settings = EmMpcSettings {
            pid: TUNED,
            ..EmMpcSettings::preset(EmMpcPreset::Paper)
        };
        if formulation == Formulation::Paper {
            // v(k+1) = f(v(k), u(k)) keeps no past PWM, so no weight on the PWM change reads
            // one: neither the EM-MPC's own nor the one while the correction applies.
            let mut own = settings;
            own.p_change = 0.01;
            let mut corrected = settings;
            corrected.compensation.p_change = Some(0.01);
            for (s, field) in [(own, "p_change"), (corrected, "compensation.p_change")] {
                match EmMpc::new(loaded.model.clone(), s) {
                    Err(EmMpcError::InvalidSetting(e)) => assert_eq!(e.field(), field),
                    other => panic!("expected InvalidSetting for {field}, got {other:?}"),
                }
            }
        }
        let mut mpc = SafetyGuard::new(EmMpc::new(loaded.model, settings).unwrap());
        let condition = VibrationCondition::new(8.0, 4.8);
        let mut plant =
            Simulator::new(PlantParams::default(), condition, NoiseSettings::ON, 2).unwrap();
        let run = run_closed_loop(
            &mut plant,
            &mut mpc,
            &RunSettings {
                duration_s: 6.0,
                ..RunSettings::default()
            },
        )
        .unwrap();
        assert!(run.trajectory.iter().all(|r| (40.0..=60.0).contains(&r.u)));
        assert!(mpc.inner().stats().mpc_steps > 0, "{formulation:?}");
    }
}

/// A linear model over the NARX layout with `coefficients` (cycled over the features), one
/// cube term: with huge coefficients its predictions overflow to infinities and NaN.
fn random_model(coefficients: &[f64], intercept: f64, cube: f64) -> PlatformModel {
    let spec = narx_spec();
    let n = spec.num_features();
    let linear = LinearModel::new(
        (0..n)
            .map(|i| coefficients[i % coefficients.len()])
            .collect(),
        intercept,
        vec![NonlinearFeature::Cube { feature: 0 }],
        vec![cube],
    )
    .unwrap();
    PlatformModel::new(spec, PlatformRegressor::Linear(linear)).unwrap()
}

/// One segment of base readings after the warm-up.
#[derive(Debug, Clone)]
enum Segment {
    /// The base vibrating (the estimate may lock).
    Vibrating(usize),
    /// The base still (the estimate loses its lock).
    Quiet(usize),
    /// Arbitrary readings: huge, NaN, infinite.
    Readings(Vec<(f64, f64)>),
}

fn segment() -> impl proptest::strategy::Strategy<Value = Segment> {
    use proptest::prelude::*;
    let value = || {
        prop_oneof![
            -500.0..500.0f64,
            Just(f64::NAN),
            Just(f64::INFINITY),
            Just(f64::NEG_INFINITY),
            -1e9..1e9f64
        ]
    };
    prop_oneof![
        (10usize..120).prop_map(Segment::Vibrating),
        (10usize..120).prop_map(Segment::Quiet),
        proptest::collection::vec((value(), value()), 1..20).prop_map(Segment::Readings),
    ]
}

/// Drives `mpc` with the readings of `segments` after a vibrating warm-up of `warm` steps;
/// checks every PWM is finite and in [40, 60], and returns (non-finite platform readings,
/// lock losses) as the controller should have counted them.
fn drive(mpc: &mut EmMpc, warm: usize, segments: &[Segment]) -> (usize, usize) {
    use inertial_platform::control::{MeasurementPipeline, MeasurementSettings};
    use inertial_platform::estimate::GyroEstimate;
    use inertial_platform::plant::{Gyro, GyroReadings};
    mpc.reset();
    let mut pipeline =
        MeasurementPipeline::new(MeasurementSettings::default(), mpc.needs()).unwrap();
    let first = mpc.first_command().pwm;
    assert!((40.0..=60.0).contains(&first));
    let vibrating = |k: usize| {
        let t = k as f64 * 0.02;
        let b = 241.0 * (2.0 * std::f64::consts::PI * 4.8 * t).cos();
        GyroReadings { y_p: 0.3, y_b: -b }
    };
    let mut readings: Vec<GyroReadings> = (1..warm).map(vibrating).collect();
    for segment in segments {
        let k0 = readings.len() + 1;
        match segment {
            Segment::Vibrating(n) => readings.extend((k0..k0 + n).map(vibrating)),
            Segment::Quiet(n) => {
                readings.extend((0..*n).map(|_| GyroReadings { y_p: 0.0, y_b: 0.0 }))
            }
            Segment::Readings(values) => {
                readings.extend(values.iter().map(|&(y_p, y_b)| GyroReadings { y_p, y_b }))
            }
        }
    }
    let (mut non_finite, mut losses, mut tracked, mut locked) = (0, 0, 0, false);
    let warmup = mpc.settings().warmup_steps;
    for (i, &reading) in readings.iter().enumerate() {
        let measurement = pipeline.update(reading, i + 1);
        // The controller's own bookkeeping, mirrored from the measurement: a reading the
        // validation rejects (non-finite, or a jump no rate can make) breaks the history,
        // unless the measurement bridged it (the base with the vibration estimate; the
        // platform never here: no prediction is handed to the pipeline).
        let usable = |gyro| measurement.gyro_fault(gyro).is_none() || measurement.bridged(gyro);
        if usable(Gyro::Platform) && usable(Gyro::Base) {
            let tracking = |e: &GyroEstimate| matches!(e, GyroEstimate::Tracking { .. });
            if tracking(&measurement.platform) && tracking(&measurement.base) {
                tracked += 1;
            }
            let now = tracked >= warmup && measurement.locked_vibration().is_some();
            losses += usize::from(locked && !now);
            locked = now;
        } else {
            tracked = 0;
        }
        // A non-finite platform reading is held (nothing can read it); a non-finite base
        // reading alone is not when the PID acts (it reads the platform gyro only).
        non_finite += usize::from(!reading.y_p.is_finite());
        let out = mpc.control(measurement);
        assert!(
            out.pwm.is_finite() && (40.0..=60.0).contains(&out.pwm),
            "step {i}: {out:?}"
        );
    }
    (non_finite, losses)
}

#[test]
fn a_model_that_overflows_everywhere_hands_every_step_to_the_pid_and_counts_it() {
    // 1e308 on every feature: every prediction is infinite or NaN.
    let model = random_model(&[1e308], 0.0, 0.0);
    let settings = EmMpcSettings {
        samples: 16,
        iterations: 2,
        warmup_steps: 1,
        pid: TUNED,
        ..EmMpcSettings::default()
    };
    let mut mpc = EmMpc::new(model, settings).unwrap();
    drive(&mut mpc, 300, &[]);
    let stats = mpc.stats();
    assert!(stats.numerical_errors > 50, "{stats:?}");
    assert_eq!(stats.mpc_steps, 0, "{stats:?}");
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(16))]

    /// Whatever the model (finite, or returning infinities and NaN) and the readings (huge,
    /// NaN, infinite, the base vibrating and going still so the estimate locks and loses its
    /// lock), the EM-MPC commands a finite PWM in [40, 60], before any guard; it counts every
    /// non-finite platform reading as a fault and every lost lock, and the failed optimisations as
    /// numerical errors, never as MPC decisions; with the state estimate on or off.
    #[test]
    fn the_em_mpc_never_commands_an_unsafe_pwm_and_counts_every_fault(
        coefficients in proptest::collection::vec(
            proptest::prop_oneof![
                -2.0..2.0f64,
                proptest::strategy::Just(0.0),
                proptest::strategy::Just(1e300),
                proptest::strategy::Just(-1e308),
            ],
            1..8),
        intercept in proptest::prop_oneof![-5.0..5.0f64, proptest::strategy::Just(1e308)],
        cube in proptest::prop_oneof![proptest::strategy::Just(0.0), -1.0..1.0f64, proptest::strategy::Just(1e300)],
        learned in proptest::bool::ANY,
        angle_filter in proptest::bool::ANY,
        segments in proptest::collection::vec(segment(), 0..6),
        warm in 100usize..300,
    ) {
        let model = if learned {
            hybrid().model.clone()
        } else {
            random_model(&coefficients, intercept, cube)
        };
        let mut settings = EmMpcSettings { samples: 16, iterations: 2, warmup_steps: 1, ..EmMpcSettings::default() };
        // The state estimate reads the same model: its errors must not reach the command.
        settings.angle_filter.enabled = angle_filter;
        let mut mpc = EmMpc::new(model, settings).unwrap();
        let (non_finite, losses) = drive(&mut mpc, warm, &segments);
        let stats = mpc.stats();
        proptest::prop_assert!(mpc.fault_count() >= non_finite, "{} < {non_finite}", mpc.fault_count());
        proptest::prop_assert_eq!(stats.lock_losses, losses);
        proptest::prop_assert!(stats.mpc_steps + stats.numerical_errors + stats.invalid_steps <= stats.steps);
    }
}

#[path = "em_mpc/guard.rs"]
mod guard;
#[path = "em_mpc/hold_plan.rs"]
mod hold_plan;
#[path = "support/other_plant.rs"]
mod other_plant;
