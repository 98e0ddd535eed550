//! The crate as a control engineer uses it from Rust, through the public API and its docs
//! only, and with `default-features = false` as well (nothing here needs the command line or
//! the plots): another plant, the PID, identification from runs recorded by the user's own
//! loop, the EM-MPC with its compensation and guard on a faulty plant, the vibration
//! estimator alone. Every run is a few simulated seconds.

use inertial_platform::Error;
use inertial_platform::control::{
    CompensationKind, EmMpc, EmMpcError, EmMpcPreset, EmMpcSettings, MetricWindow, Pid, PidGains,
    RunOutput, RunSettings, SafetyGuard, run_closed_loop,
};
use inertial_platform::experiments::{Condition, ExcitationSettings, Excited};
use inertial_platform::identify::{
    IdentifyError, IdentifySettings, LoadedDataset, ModelExpectations, RecordedRun, RecordedStep,
    TreeSettings, identify, read_model, write_model,
};
use inertial_platform::plant::{
    FaultKind, FaultSchedule, FaultyGyros, Gyro, GyroParams, NoiseSettings, PWM_MAX, PWM_MIN,
    PlantParams, SensorFault, Simulator, VibrationCondition,
};
use inertial_platform::vibration::{
    HorizonForecast, MAX_FFT_LEN, VibrationError, VibrationEstimator, VibrationSettings,
    VibrationStatus,
};

/// The user's platform: a heavier payload, more friction, a stiffer cable, within the ranges
/// of docs/plant.md.
fn my_plant() -> PlantParams {
    PlantParams {
        inertia: 2.5e-3,
        coulomb_torque: 0.014,
        static_torque: 0.018,
        cable_stiffness: 0.14,
        ..PlantParams::default()
    }
}

/// The user's vibration condition (not the paper's).
fn my_condition() -> VibrationCondition {
    VibrationCondition::new(5.0, 3.2)
}

/// Runs of `duration_s` with a metric window from 3 s (from the start of the vibration in
/// shorter runs) to the end.
fn short_run(duration_s: f64) -> RunSettings {
    RunSettings {
        duration_s,
        metric_window: MetricWindow {
            start_s: if duration_s > 3.0 { 3.0 } else { 2.0 },
            end_s: duration_s,
        },
        ..RunSettings::default()
    }
}

/// Every command of `run` is a PWM the plant accepts.
fn assert_safe_commands(run: &RunOutput) {
    assert!(!run.trajectory.is_empty());
    for step in &run.trajectory {
        assert!(
            step.u.is_finite() && (PWM_MIN..=PWM_MAX).contains(&step.u),
            "step {}: PWM {}",
            step.k,
            step.u
        );
    }
}

/// Whether two runs recorded the same steps, bit for bit (the NaN readings of a fault too).
fn same_steps(a: &RunOutput, b: &RunOutput) -> bool {
    format!("{:?}", a.trajectory) == format!("{:?}", b.trajectory)
}

/// The field an invalid setting names.
fn field_of(e: &Error) -> String {
    match e {
        Error::InvalidSetting(s) => s.field(),
        Error::Vibration(VibrationError::InvalidSetting(s)) => s.field(),
        other => panic!("not a settings error: {other}"),
    }
}

#[test]
fn my_plant_under_the_pid_stays_in_range_and_is_repeatable() {
    let run = |seed| {
        let mut plant = Simulator::new(my_plant(), my_condition(), NoiseSettings::ON, seed)?;
        let mut pid = Pid::with_gains(PidGains {
            kp: 0.6,
            ki: 1.0,
            kd: 0.2,
        })?;
        run_closed_loop(&mut plant, &mut pid, &short_run(6.0))
    };
    let first = run(11).unwrap();
    assert_safe_commands(&first);
    let metrics = first.metrics;
    let mean = metrics.mean_abs_angle_deg.unwrap();
    assert!(mean.is_finite() && mean > 0.0 && mean < 5.0, "{mean}");
    assert_eq!(metrics.window_steps, 150);
    assert!(metrics.pwm_min >= PWM_MIN && metrics.pwm_max <= PWM_MAX);
    // The step times aside, a seed repeats the run exactly.
    let again = run(11).unwrap();
    assert!(same_steps(&first, &again));
    assert_eq!(metrics.mean_abs_angle_deg, again.metrics.mean_abs_angle_deg);
    assert!(!same_steps(&first, &run(12).unwrap()));
}

#[test]
fn bad_plant_parameters_name_their_field() {
    type Change = fn(&mut PlantParams);
    let cases: [(Change, &str); 9] = [
        (|p| p.inertia = f64::NAN, "inertia"),
        (|p| p.inertia = 0.0, "inertia"),
        (|p| p.coulomb_torque = -0.01, "coulomb_torque"),
        (|p| p.static_torque = 0.001, "static_torque"),
        (|p| p.resistance = f64::INFINITY, "resistance"),
        (|p| p.cable_damping = -1.0, "cable_damping"),
        (|p| p.command_latency_s = 0.02, "command_latency_s"),
        (|p| p.pivot_h = f64::NAN, "pivot_h"),
        (
            |p| {
                p.gyro = GyroParams {
                    cutoff_hz: 600.0,
                    ..GyroParams::default()
                }
            },
            "gyro.cutoff_hz",
        ),
    ];
    for (change, field) in cases {
        let mut params = my_plant();
        change(&mut params);
        let e = Simulator::new(params, my_condition(), NoiseSettings::ON, 1).unwrap_err();
        assert_eq!(field_of(&e), field, "{e}");
    }
    let bad_condition = VibrationCondition::new(f64::NAN, 3.2);
    let e = Simulator::new(my_plant(), bad_condition, NoiseSettings::ON, 1).unwrap_err();
    assert_eq!(field_of(&e), "condition.amplitude_deg");
    let e = Simulator::new(
        my_plant(),
        VibrationCondition::new(5.0, -1.0),
        NoiseSettings::ON,
        1,
    )
    .unwrap_err();
    assert_eq!(field_of(&e), "condition.frequency_hz");
}

#[test]
fn bad_run_and_controller_settings_name_their_field() {
    let mut plant = Simulator::new(my_plant(), my_condition(), NoiseSettings::OFF, 1).unwrap();
    let mut pid = Pid::default();
    type Change = fn(&mut RunSettings);
    let cases: [(Change, &str); 5] = [
        (|s| s.duration_s = f64::NAN, "duration_s"),
        (|s| s.duration_s = 0.0, "duration_s"),
        (|s| s.metric_window.end_s = 1.0, "metric_window.end_s"),
        (|s| s.metric_window.start_s = -1.0, "metric_window.start_s"),
        (
            |s| s.measurement.gyro.sample_period_s = 0.0,
            "sample_period_s",
        ),
    ];
    for (change, field) in cases {
        let mut settings = short_run(4.0);
        change(&mut settings);
        let e = run_closed_loop(&mut plant, &mut pid, &settings).unwrap_err();
        assert!(field_of(&e).ends_with(field), "{field}: {e}");
    }
    let e = Pid::with_gains(PidGains {
        ki: f64::NAN,
        ..PidGains::default()
    })
    .unwrap_err();
    assert_eq!(field_of(&e), "gains.ki");
    let mut vibration = VibrationSettings::default();
    vibration.fft_len = vibration.window_len - 1;
    let e = VibrationEstimator::new(vibration).unwrap_err();
    assert!(matches!(&e, VibrationError::InvalidSetting(s) if s.field() == "fft_len"));
}

/// The user's own recording loop: their plant under a PID with the crate's excitation added,
/// one [`RecordedStep`] per control step, as a real rig would log it.
fn record_run(plant: PlantParams, condition: Condition, seed: u64, duration_s: f64) -> RecordedRun {
    let mut sim = Simulator::new(plant, condition.vibration(), NoiseSettings::ON, seed).unwrap();
    let pid = Pid::default();
    let mut controller = Excited::new(pid, ExcitationSettings::default(), seed).unwrap();
    let settings = RunSettings {
        duration_s,
        ..short_run(duration_s)
    };
    let run = run_closed_loop(&mut sim, &mut controller, &settings).unwrap();
    RecordedRun::from_trajectory(condition, seed, &run.trajectory)
}

/// Fewer, smaller trees than the defaults: enough for a short test.
fn quick_identify() -> IdentifySettings {
    IdentifySettings {
        residual: TreeSettings {
            n_estimators: 4,
            num_leaves: 15,
            ..TreeSettings::residual()
        },
        ..IdentifySettings::default()
    }
}

fn my_dataset() -> LoadedDataset {
    let conditions = [Condition::new(5.0, 3.2), Condition::new(7.0, 4.8)];
    let runs = conditions
        .iter()
        .flat_map(|&c| (1..=3).map(move |seed| record_run(my_plant(), c, seed, 6.0)))
        .collect();
    LoadedDataset::from_runs(my_plant(), runs).unwrap()
}

/// A copy of `run` with `change` made to its step 120.
fn spoiled(run: &RecordedRun, change: fn(&mut RecordedStep)) -> RecordedRun {
    let mut run = run.clone();
    change(&mut run.steps[120]);
    run
}

type StepChange = fn(&mut RecordedStep);

/// Values a dataset file may not hold either, and the field each spoils.
const BAD_STEPS: [(StepChange, &str); 4] = [
    (|s| s.pwm = f64::NAN, "pwm"),
    (|s| s.pwm = 75.0, "pwm"),
    (|s| s.y_p = f64::INFINITY, "y_p"),
    (|s| s.y_b = f64::NAN, "y_b"),
];

#[test]
fn recorded_runs_with_bad_values_are_refused_naming_the_run_and_step() {
    let good = record_run(my_plant(), Condition::new(5.0, 3.2), 1, 3.0);
    for (change, field) in BAD_STEPS {
        let runs = vec![good.clone(), spoiled(&good, change)];
        let message = LoadedDataset::from_runs(my_plant(), runs)
            .unwrap_err()
            .to_string();
        assert!(
            message.contains("run 2") && message.contains("step 120") && message.contains(field),
            "{message}"
        );
    }
    let empty = RecordedRun {
        steps: Vec::new(),
        ..good.clone()
    };
    assert!(LoadedDataset::from_runs(my_plant(), vec![empty]).is_err());
    assert!(LoadedDataset::from_runs(my_plant(), Vec::new()).is_err());
    let mut bad_plant = my_plant();
    bad_plant.inertia = -1.0;
    let e = LoadedDataset::from_runs(bad_plant, vec![good]).unwrap_err();
    assert!(e.to_string().contains("inertia"), "{e}");
}

/// A dataset changed by hand after it was made is checked by `identify` as a file is: before,
/// a PWM of 75 and non-finite readings were fitted (the readings as missing ones), and a NaN
/// PWM failed as `inputs[25] must be finite`, naming neither run nor step.
#[test]
fn identify_refuses_bad_steps_in_a_dataset_changed_by_hand() {
    let runs: Vec<_> = (1..=2)
        .map(|seed| record_run(my_plant(), Condition::new(5.0, 3.2), seed, 3.0))
        .collect();
    let settings = IdentifySettings {
        held_out_per_condition: 0,
        ..quick_identify()
    };
    let dataset = LoadedDataset::from_runs(my_plant(), runs).unwrap();
    identify(std::slice::from_ref(&dataset), &settings).unwrap();
    for (change, field) in BAD_STEPS {
        let mut changed = dataset.clone();
        changed.runs[1] = spoiled(&changed.runs[1], change);
        let e = identify(&[changed], &settings).unwrap_err();
        let message = e.to_string();
        assert!(
            matches!(e, IdentifyError::Data(_))
                && message.contains("run 2")
                && message.contains("step 120")
                && message.contains(field),
            "{message}"
        );
    }
}

#[test]
fn identified_model_drives_the_em_mpc_through_sensor_faults() {
    let identified = identify(&[my_dataset()], &quick_identify()).unwrap();
    let record = &identified.record;
    assert_eq!(record.plant, my_plant());
    assert!(record.held_out.horizon_angle_deg.is_finite());
    assert!(
        record.held_out.one_step_rate_dps < record.persistence.one_step_rate_dps,
        "{:?} vs persistence {:?}",
        record.held_out,
        record.persistence
    );

    // Through a model directory, as another program would load it.
    let dir = std::env::temp_dir().join(format!("library-user-model-{}", std::process::id()));
    write_model(&dir, &identified).unwrap();
    let expect = ModelExpectations {
        plant: Some(&my_plant()),
        ..ModelExpectations::default()
    };
    let loaded = read_model(&dir, expect).unwrap();
    // A model of another plant is refused, naming the parameter.
    let other = PlantParams::default();
    let e = read_model(
        &dir,
        ModelExpectations {
            plant: Some(&other),
            ..ModelExpectations::default()
        },
    )
    .unwrap_err();
    // The first differing parameter by key.
    let changed = [
        "inertia",
        "coulomb_torque",
        "static_torque",
        "cable_stiffness",
    ];
    assert!(
        matches!(&e, IdentifyError::PlantMismatch { field, .. } if changed.contains(&field.as_str())),
        "{e}"
    );
    std::fs::remove_dir_all(&dir).unwrap();

    let settings = EmMpcSettings {
        seed: 3,
        ..EmMpcSettings::preset(EmMpcPreset::Tuned)
    };
    let faults = FaultSchedule {
        faults: vec![
            SensorFault::new(FaultKind::Nan, Gyro::Platform, 6.0, 6.1),
            SensorFault::new(FaultKind::Dropout, Gyro::Base, 7.0, 7.3),
            SensorFault {
                // Above the jump bound (500 deg/s in a step), as the fault table's.
                magnitude_dps: Some(600.0),
                ..SensorFault::new(FaultKind::Spike, Gyro::Platform, 8.0, 8.5)
            },
        ],
    };
    let run = |threads: usize| {
        let mut controller = SafetyGuard::new(EmMpc::from_loaded(&loaded, settings).unwrap());
        let sim = Simulator::new(my_plant(), my_condition(), NoiseSettings::ON, 5).unwrap();
        let mut plant = FaultyGyros::new(sim, faults.clone()).unwrap();
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let out = pool
            .install(|| run_closed_loop(&mut plant, &mut controller, &short_run(10.0)))
            .unwrap();
        (out, controller.inner().stats())
    };
    let (one, stats) = run(1);
    assert_safe_commands(&one);
    assert!(stats.mpc_steps > 100, "{stats:?}");
    let counts = one.metrics.fallback.expect("the EM-MPC reports its guard");
    assert_eq!(counts.primary_steps, stats.mpc_steps, "{counts:?}");
    let mean = one.metrics.mean_abs_angle_deg.unwrap();
    assert!(mean < 1.0, "{mean}");
    // Independent of the thread count and repeatable.
    let (two, _) = run(2);
    assert!(same_steps(&one, &two));
    assert_eq!(
        one.metrics.mean_abs_angle_deg,
        two.metrics.mean_abs_angle_deg
    );
}

#[test]
fn em_mpc_settings_and_models_are_checked() {
    let identified = identify(&[my_dataset()], &quick_identify()).unwrap();
    type Change = fn(&mut EmMpcSettings);
    let cases: [(Change, &str); 6] = [
        (|s| s.horizon = 0, "horizon"),
        (|s| s.samples = 1, "samples"),
        (|s| s.alpha = f64::NAN, "alpha"),
        (|s| s.initial_variance = -1.0, "initial_variance"),
        (|s| s.hold_time_s = f64::INFINITY, "hold_time_s"),
        (|s| s.pid.kp = -0.1, "pid.kp"),
    ];
    for (change, field) in cases {
        let mut settings = EmMpcSettings::default();
        change(&mut settings);
        match EmMpc::new(identified.model.clone(), settings) {
            Err(EmMpcError::InvalidSetting(e)) => assert_eq!(e.field(), field),
            other => panic!("{field}: {other:?}"),
        }
    }
    // The paper's compensation needs a fitted one.
    let mut settings = EmMpcSettings::default();
    settings.compensation.kind = CompensationKind::Paper;
    assert!(EmMpc::new(identified.model.clone(), settings).is_err());
}

/// Window and FFT lengths beyond any run are refused, naming the field: before, an estimator
/// (and so a closed-loop run) with `window_len = fft_len = 2^61` panicked allocating its
/// buffers ("capacity overflow").
#[test]
fn an_oversized_vibration_window_is_an_error_not_a_panic() {
    for (window_len, fft_len) in [(1 << 18, 1 << 19), (1 << 61, 1 << 61)] {
        let settings = VibrationSettings {
            window_len,
            fft_len,
            ..VibrationSettings::default()
        };
        let e = VibrationEstimator::new(settings).unwrap_err();
        assert!(
            matches!(&e, VibrationError::InvalidSetting(s) if s.field() == "fft_len"),
            "{e}"
        );
        let mut run = short_run(4.0);
        run.measurement.vibration = settings;
        let mut plant = Simulator::new(my_plant(), my_condition(), NoiseSettings::OFF, 1).unwrap();
        let e = run_closed_loop(&mut plant, &mut Pid::default(), &run).unwrap_err();
        assert_eq!(field_of(&e), "fft_len");
    }
    // The longest accepted window is analysed.
    let settings = VibrationSettings {
        window_len: MAX_FFT_LEN,
        fft_len: MAX_FFT_LEN,
        ..VibrationSettings::default()
    };
    let mut estimator = VibrationEstimator::new(settings).unwrap();
    for k in 0..100 {
        estimator.push((0.3 * k as f64).sin());
    }
    assert!(estimator.estimate().is_ok());
}

#[test]
fn vibration_estimator_alone_on_a_synthetic_base_signal() {
    use std::f64::consts::TAU;
    let settings = VibrationSettings::default();
    let mut estimator = VibrationEstimator::new(settings).unwrap();
    let (amplitude, frequency, phase) = (3.0, 5.5, 0.4);
    let omega = TAU * frequency;
    let filter = settings.gyro_filter.response(frequency);
    // A deterministic pseudo-noise of 0.05 deg/s and a 0.3 deg/s bias.
    let noise = |k: usize| 0.05 * ((k as f64 * 12.9898).sin() * 43_758.545).fract();
    for k in 0..150 {
        let t = settings.sample_period_s * k as f64;
        let rate = omega * amplitude * (omega * t + phase + filter.phase_rad).cos();
        estimator.push(0.3 + filter.gain * rate + noise(k));
    }
    let estimate = estimator.estimate().unwrap();
    assert_eq!(estimate.status, VibrationStatus::Locked);
    assert!(
        (estimate.frequency_hz - frequency).abs() < 0.01,
        "{estimate:?}"
    );
    assert!(
        (estimate.amplitude_deg - amplitude).abs() < 0.03,
        "{estimate:?}"
    );
    let mut forecast = HorizonForecast::new(4);
    estimate.forecast_into(&mut forecast);
    assert!(
        forecast
            .angle_deg()
            .iter()
            .all(|a| a.abs() <= 1.01 * amplitude)
    );

    // A NaN sample makes the window unusable until it has left it, naming it.
    estimator.push(f64::NAN);
    assert!(matches!(
        estimator.estimate(),
        Err(VibrationError::NonFiniteSample { index: 74, .. })
    ));
    for _ in 0..settings.window_len {
        estimator.push(0.3);
    }
    assert_eq!(estimator.estimate().unwrap().status, VibrationStatus::Quiet);
}

/// Issue 11 item 1, found by an audit: a train of platform-gyro spikes below the jump bound
/// (500 deg/s in a step) was reported only for its first spike, since the model-free check
/// stood down for 50 steps after any large residual, its own reports included, and the
/// later spikes entered the integrated angle (measured on f96277b: 2 of 5 at 300 and 450
/// deg/s). The check now tells a spike from a new level on the reading after a report
/// ([`ReadingValidation::innovation_reports_in_a_row`]): every spike of a train is reported,
/// on two plants, at rest and vibrating, and no healthy reading is.
#[test]
fn a_platform_spike_train_below_the_jump_bound_is_reported_spike_by_spike() {
    use inertial_platform::control::{Controller, MeasurementPipeline, MeasurementSettings};
    use inertial_platform::plant::Plant;
    let mut missed = Vec::new();
    for (plant, condition) in [
        (my_plant(), my_condition()),
        (PlantParams::default(), VibrationCondition::new(8.0, 4.8)),
        (PlantParams::default(), VibrationCondition::new(0.0, 0.0)),
    ] {
        for magnitude in [30.0, 100.0, 300.0, 450.0] {
            for seed in 1..=3 {
                let spikes = SensorFault {
                    magnitude_dps: Some(magnitude),
                    probability: Some(0.3),
                    ..SensorFault::new(FaultKind::Spike, Gyro::Platform, 8.0, 9.0)
                };
                let sim = Simulator::new(plant, condition, NoiseSettings::ON, seed).unwrap();
                let schedule = FaultSchedule {
                    faults: vec![spikes],
                };
                let mut plant = FaultyGyros::new(sim, schedule).unwrap();
                let mut pid = Pid::default();
                let mut pipeline =
                    MeasurementPipeline::new(MeasurementSettings::default(), pid.needs()).unwrap();
                let mut u = pid.first_command().pwm;
                let (mut spiked, mut reported, mut healthy_reported) = (0, 0, 0);
                for k in 0..1000 {
                    pipeline.note_command(u);
                    let readings = plant.step(u).unwrap();
                    let freshness = plant.sample_freshness();
                    let m = pipeline.update_predicted(readings, freshness, k + 1, None);
                    let report = m.reading_fault.is_some();
                    if plant.last_affected() {
                        spiked += 1;
                        reported += usize::from(report);
                    } else if report {
                        healthy_reported += 1;
                    }
                    u = pid.control(m).pwm;
                }
                assert!(spiked >= 5, "{spiked}");
                if reported != spiked || healthy_reported > 0 {
                    missed.push((
                        condition,
                        magnitude,
                        seed,
                        spiked,
                        reported,
                        healthy_reported,
                    ));
                }
            }
        }
    }
    assert!(
        missed.is_empty(),
        "(condition, deg/s, seed, spikes, reported, healthy readings reported): {missed:?}"
    );
}

/// The other hypothesis after a report of the model-free check: a bias step below the jump
/// bound (10 deg/s on a resting platform gyro, the PID) is reported on its first
/// `jump_confirm_steps - 1` readings, whose residuals agree, and then accepted as the new
/// level (no report while it lasts); its end, a step back, at most as often (where the
/// check has re-armed by then). So a bias step costs at most two bridged readings at each
/// edge, and the check does not report a level reading by reading.
#[test]
fn a_platform_bias_step_is_reported_at_its_onset_then_accepted_as_a_level() {
    use inertial_platform::control::{
        Controller, InconsistentWith, MeasurementPipeline, MeasurementSettings, ReadingFaultKind,
    };
    use inertial_platform::plant::Plant;
    let confirm = MeasurementSettings::default().validation.jump_confirm_steps;
    for seed in 1..=3 {
        let step = SensorFault {
            magnitude_dps: Some(10.0),
            ..SensorFault::new(FaultKind::BiasStep, Gyro::Platform, 8.0, 10.0)
        };
        let (first, after) = step.step_span();
        let sim = Simulator::new(
            PlantParams::default(),
            VibrationCondition::new(0.0, 0.0),
            NoiseSettings::ON,
            seed,
        )
        .unwrap();
        let schedule = FaultSchedule { faults: vec![step] };
        let mut plant = FaultyGyros::new(sim, schedule).unwrap();
        let mut pid = Pid::default();
        let mut pipeline =
            MeasurementPipeline::new(MeasurementSettings::default(), pid.needs()).unwrap();
        let mut u = pid.first_command().pwm;
        let mut reported = Vec::new();
        for k in 0..800 {
            pipeline.note_command(u);
            let readings = plant.step(u).unwrap();
            let freshness = plant.sample_freshness();
            let m = pipeline.update_predicted(readings, freshness, k + 1, None);
            if let Some(fault) = m.reading_fault {
                reported.push(k);
                // The PID gives no prediction: the model-free check is the one that reports.
                assert_eq!(
                    (fault.gyro, fault.kind, fault.inconsistent_with),
                    (
                        Gyro::Platform,
                        ReadingFaultKind::Inconsistent,
                        Some(InconsistentWith::ModelFree)
                    ),
                    "seed {seed}, step {k}"
                );
            }
            u = pid.control(m).pwm;
        }
        let onset: Vec<usize> = (first..first + confirm - 1).collect();
        let during: Vec<usize> = reported.iter().copied().filter(|&k| k < after).collect();
        assert_eq!(during, onset, "seed {seed}");
        // Its end, where the check is armed again (the PID's loop moved with the level).
        let end = reported.len() - during.len();
        assert!(end < confirm, "seed {seed}: {reported:?}");
    }
}

/// The bounds' messages are written out as text (the settings checks take a fixed rule);
/// they must state the constants the checks and the command-line help use.
#[test]
fn the_bound_messages_state_the_bounds_the_checks_use() {
    use inertial_platform::control::{MAX_HORIZON, MAX_SAMPLES};
    use inertial_platform::identify::MAX_TREES;
    use sampo_trees::train::{GbdtParams, MAX_LEAVES};
    let mpc = |settings: EmMpcSettings| settings.validate().unwrap_err().to_string();
    let horizon = mpc(EmMpcSettings {
        horizon: MAX_HORIZON + 1,
        ..EmMpcSettings::default()
    });
    assert!(
        horizon.contains(&format!("at most {MAX_HORIZON} ")),
        "{horizon}"
    );
    let samples = mpc(EmMpcSettings {
        samples: MAX_SAMPLES + 1,
        ..EmMpcSettings::default()
    });
    assert_eq!(MAX_SAMPLES, (1_usize << 32) - 1);
    assert!(samples.contains("at most 2^32 - 1"), "{samples}");
    let identify = |trees: TreeSettings| {
        IdentifySettings {
            trees,
            ..IdentifySettings::default()
        }
        .validate()
        .unwrap_err()
        .to_string()
    };
    let defaults = IdentifySettings::default().trees;
    let trees = identify(TreeSettings {
        n_estimators: MAX_TREES + 1,
        ..defaults
    });
    assert!(trees.contains(&format!("at most {MAX_TREES}")), "{trees}");
    let leaves = identify(TreeSettings {
        num_leaves: MAX_LEAVES + 1,
        ..defaults
    });
    assert!(leaves.contains(&format!("2..={MAX_LEAVES}")), "{leaves}");
    let trainer = GbdtParams {
        num_leaves: MAX_LEAVES + 1,
        ..GbdtParams::default()
    }
    .validate()
    .unwrap_err()
    .to_string();
    assert!(trainer.contains(&format!("2..={MAX_LEAVES}")), "{trainer}");
}
