//! Sensor faults in the closed loop: a short version of the `faults` experiment against the
//! PID and the EM-MPC (a small model identified here), asserting what must hold for every
//! fault: a valid command on every step, and the faults the readings can show reported
//! within one step of their onset.

use inertial_platform::control::{
    Controller, EmMpc, EmMpcPreset, EmMpcSettings, Hold, MeasurementNeeds, MeasurementPipeline,
    MeasurementSettings, Pid, ReadingFault, SafetyGuard,
};
use inertial_platform::experiments::{
    CollectSettings, Condition, ControllerUnderTest, FaultSettings, collect, fault_experiment,
};
use inertial_platform::identify::{
    Formulation, IdentifySettings, LoadedDataset, TreeSettings, identify,
};
use inertial_platform::plant::{
    FaultKind, FaultSchedule, FaultyGyros, Gyro, GyroParams, NoiseSettings, Plant, PlantParams,
    SensorFault, Simulator, VibrationCondition,
};

#[test]
fn every_fault_leaves_a_valid_command_and_the_visible_ones_are_reported_at_once() {
    let model = small_model();
    // 38 s runs: each fault from 8 s, 18 s and 28 s, each repetition with at least 8 s after
    // it to recover in. A recovery is the first 1 s the gyro-integrated angle stays within
    // the largest |angle| of the 2 s before the fault: an angle regulated as before the fault
    // leaves that band now and then by chance, so the time to the first such second varies
    // (0.1-1.4 s after a regained control, README "The tuned preset across conditions"); the
    // last repetition must not be cut off by the end of the run.
    let settings = FaultSettings {
        steps: 1900,
        repeat_every_s: Some(10.0),
        scenarios: FaultSettings::default_scenarios()
            .iter()
            .map(|s| s.shifted(-12.0))
            .collect(),
        controller_faults: FaultSettings::default_controller_faults()
            .iter()
            .map(|f| f.shifted(-12.0))
            .collect(),
        ..FaultSettings::default()
    };
    let pid = || Ok(Box::new(SafetyGuard::new(Pid::default())) as Box<_>);
    let bare = |deadline_ms: Option<f64>| {
        let settings = EmMpcSettings {
            samples: 50,
            deadline_ms,
            ..EmMpcSettings::preset(EmMpcPreset::Tuned)
        };
        Ok(EmMpc::new(model.clone(), settings).expect("valid settings"))
    };
    let mpc = || Ok(Box::new(SafetyGuard::new(bare(None)?)) as Box<_>);
    let rows = fault_experiment(
        &settings,
        &[
            ControllerUnderTest {
                name: "pid".into(),
                build: &pid,
                em_mpc: None,
            },
            ControllerUnderTest {
                name: "em-mpc".into(),
                build: &mpc,
                em_mpc: Some(&bare),
            },
        ],
    )
    .unwrap();
    println!(
        "{}",
        inertial_platform::experiments::faults::markdown_table(&rows)
    );
    let sensor_rows = 2 * settings.scenarios.len();
    assert_eq!(rows.len(), sensor_rows + settings.controller_faults.len());
    // The controller faults, on the EM-MPC only: every command valid, the fault reported
    // (the command held) on its first step, each repetition recovered (the readings stayed
    // good, so nothing was lost).
    for row in &rows[sensor_rows..] {
        let what = format!("{} {}", row.fault, row.controller);
        assert_eq!(row.controller, "em-mpc", "{what}");
        assert_eq!(row.occurrences, 3, "{what}");
        assert_eq!(row.steps_without_valid_command, 0, "{what}");
        assert_eq!(row.invalid_commands, 0, "{what}");
        assert_eq!(row.affected_readings, 3 * 25, "{what}");
        assert_eq!(row.onset_to_report_steps, Some(0), "{what}");
        assert_eq!(row.reported_occurrences, 3, "{what}");
        assert!(row.recovery_s.is_some(), "{what}");
        assert!(row.angle_error_change_deg < 0.05, "{what}");
    }
    let stuck_steps = settings.measurement.validation.stuck_steps;
    for (row, scenario) in rows[..sensor_rows].iter().zip(
        settings
            .scenarios
            .iter()
            .flat_map(|s| std::iter::repeat_n(s, 2)),
    ) {
        let what = format!("{} {:?} {}", row.fault, row.gyro, row.controller);
        assert_eq!(row.occurrences, 3, "{what}");
        assert_eq!(row.steps_without_valid_command, 0, "{what}");
        assert_eq!(row.invalid_commands, 0, "{what}");
        assert!(row.affected_readings > 0, "{what}");
        match scenario.kind {
            // Visible in the very reading: every changed reading reported, at once.
            FaultKind::Nan | FaultKind::Inf | FaultKind::NegInf | FaultKind::Dropout => {
                assert_eq!(row.onset_to_report_steps, Some(0), "{what}");
                assert_eq!(row.reported_readings, row.affected_readings, "{what}");
            }
            // Spikes above the physical bound: reported at once. A run of
            // `jump_confirm_steps` spikes of one sign is accepted as a new level (documented on
            // `ReadingValidation`; about 1 in 500 steps with spikes on 20 % of them), so a few
            // may pass, never most.
            FaultKind::Spike => {
                assert_eq!(row.onset_to_report_steps, Some(0), "{what}");
                assert!(
                    row.reported_readings * 20 >= row.affected_readings * 19,
                    "{what}: {} of {}",
                    row.reported_readings,
                    row.affected_readings
                );
            }
            // A frozen reading is a plausible one until it has repeated too often.
            FaultKind::Stuck => {
                assert_eq!(row.reported_occurrences, 3, "{what}");
                assert!(row.onset_to_report_steps <= Some(stuck_steps - 1), "{what}");
                // Under vibration both gyros move: within one step (the repeat rules for a
                // moving gyro, tests below).
                assert!(row.onset_to_report_steps <= Some(1), "{what}");
            }
            // A delay replays the readings of `d` steps before: reported on the third
            // replayed one with the default gyro (the replay rule, tests below); after the `d`
            // replayed readings the delayed stream is plausible again.
            FaultKind::Delay => {
                let d = scenario.delay_steps.expect("a delay");
                assert!(row.onset_to_report_steps <= Some(2), "{what}");
                assert_eq!(row.reported_occurrences, 3, "{what}");
                assert!(row.reported_readings <= 3 * d, "{what}");
            }
            // Below the jump bound: a 2 deg/s step of the base gyro is far outside the locked
            // vibration estimate's prediction (the EM-MPC asks for it, the PID does not); the
            // platform's is within the EM-MPC's closed-loop model residual, and the PID has no
            // model (tests below).
            FaultKind::BiasStep => {
                let expected =
                    (scenario.gyro == Gyro::Base && row.controller == "em-mpc").then_some(0);
                assert_eq!(row.onset_to_report_steps, expected, "{what}");
            }
        }
    }
    // The EM-MPC's model bridges a platform-gyro gap (switchable): with it the platform's
    // motion through a dropout is far less lost than with the angle held.
    let dropout = FaultSettings {
        scenarios: settings
            .scenarios
            .iter()
            .filter(|s| s.kind == FaultKind::Dropout && s.intermittent.is_none())
            .copied()
            .collect(),
        controller_faults: vec![],
        ..settings.clone()
    };
    let lost = |bridge_s: f64| {
        let build = || {
            let settings = EmMpcSettings {
                samples: 50,
                platform_bridge_s: bridge_s,
                ..EmMpcSettings::preset(EmMpcPreset::Tuned)
            };
            Ok(Box::new(SafetyGuard::new(
                EmMpc::new(model.clone(), settings).unwrap(),
            )) as Box<_>)
        };
        let rows = fault_experiment(
            &dropout,
            &[ControllerUnderTest {
                name: "em-mpc".into(),
                build: &build,
                em_mpc: None,
            }],
        )
        .unwrap();
        assert_eq!(rows.len(), 1);
        assert_eq!(rows[0].steps_without_valid_command, 0);
        rows[0].angle_error_change_deg
    };
    let (held, bridged) = (lost(0.0), lost(EmMpcSettings::default().platform_bridge_s));
    println!("platform dropout, EM-MPC: lost angle {held:.3} deg held, {bridged:.3} bridged");
    assert!(bridged < 0.5 * held, "{bridged} vs {held}");
}

#[cfg(feature = "cli")]
#[test]
fn faults_tables_in_the_config_are_strict_and_name_their_entry() {
    use inertial_platform::cli::config::ConfigFile;
    use inertial_platform::cli::faults::{FaultsArgs, faults_settings};

    let text = "[fault-experiment]\nsteps = 500\n\n[[faults]]\nkind = \"nan\"\ngyro = \"base\"\n\
                start-s = 3.0\nend-s = 3.5\n\n[[faults]]\nkind = \"spike\"\ngyro = \"platform\"\n\
                start-s = 4.0\nend-s = 5.0\nmagnitude-dps = 600.0\n\
                intermittent = { on-s = 0.1, off-s = 0.2 }\n";
    let config = ConfigFile::parse(text).unwrap();
    let settings = faults_settings(&FaultsArgs::default(), &config).unwrap();
    assert_eq!(settings.steps, 500);
    assert_eq!(settings.scenarios.len(), 2);
    assert_eq!(settings.scenarios[1].kind, FaultKind::Spike);
    // An unknown key: the parser names it and its line.
    let err = ConfigFile::parse(&text.replace("magnitude-dps", "magnitude")).unwrap_err();
    assert!(err.to_string().contains("line 15"), "{err}");
    assert!(err.to_string().contains("magnitude"), "{err}");
    // A value against the kind's rules: the entry's index and the field.
    let config = ConfigFile::parse(&text.replace("600.0", "-1.0")).unwrap();
    let err = faults_settings(&FaultsArgs::default(), &config).unwrap_err();
    assert!(err.to_string().contains("faults[1]"), "{err}");
    assert!(err.to_string().contains("magnitude_dps"), "{err}");
}

/// One closed-loop run of `steps` on `plant` (with `faults`), the pipeline estimating the
/// vibration (so the base's forecast rule is on) with the default validation; per step the
/// reading fault of the measurement, `None` when both readings were good.
fn reading_faults(
    plant: PlantParams,
    condition: (f64, f64),
    seed: u64,
    controller: &mut dyn Controller,
    faults: Vec<SensorFault>,
    steps: usize,
) -> Vec<Option<ReadingFault>> {
    let settings = MeasurementSettings::default();
    residual_run(plant, condition, seed, controller, faults, steps, settings)
        .into_iter()
        .map(|(fault, _)| fault)
        .collect()
}

/// The default plant, a lighter one with a stiffer cable and more cogging, and one with a
/// coarser, noisier gyro.
fn plants() -> [PlantParams; 3] {
    let default = PlantParams::default();
    let lighter = PlantParams {
        inertia: default.inertia * 2.0 / 3.0,
        cable_stiffness: default.cable_stiffness * 1.5,
        cogging_torque: default.cogging_torque * 2.0,
        ..default
    };
    let coarse = PlantParams {
        gyro: GyroParams {
            quantum: default.gyro.quantum * 4.0,
            noise_density: default.gyro.noise_density * 2.0,
            ..default.gyro
        },
        ..default
    };
    [default, lighter, coarse]
}

/// Steps from the onset of `fault` (on `fault.gyro` from 40 s) to its first report, `None`
/// if it was not reported (runs end 2 s after the onset).
fn onset_to_report(
    plant: PlantParams,
    condition: (f64, f64),
    seed: u64,
    controller: &mut dyn Controller,
    fault: SensorFault,
) -> Option<usize> {
    let (first, after) = fault.step_span();
    let run = reading_faults(plant, condition, seed, controller, vec![fault], after + 50);
    (first..after)
        .find(|&k| run[k].is_some_and(|f| f.gyro == fault.gyro))
        .map(|report| report - first)
}

fn stuck(gyro: Gyro) -> SensorFault {
    SensorFault::new(FaultKind::Stuck, gyro, 40.0, 40.5)
}

fn delay(gyro: Gyro, steps: usize) -> SensorFault {
    SensorFault {
        delay_steps: Some(steps),
        ..SensorFault::new(FaultKind::Delay, gyro, 40.0, 40.5)
    }
}

#[test]
fn stuck_and_replaying_gyros_are_reported_within_one_step_while_they_move_and_never_falsely() {
    let conditions = [(0.0, 0.0), (3.0, 2.0), (8.0, 4.8), (10.0, 6.4)];
    let steps = 3000;
    let mut false_alarms = Vec::new();
    let mut worst_onset = [0_usize; 2];
    let mut worst_rest = 0;
    // Per plant and delay (3 and 5 steps), the worst steps from its onset to its report over
    // both gyros, `None` if one was not reported.
    let mut worst_delay = [[Some(0_usize); 2]; 3];
    for (p, plant) in plants().into_iter().enumerate() {
        for &condition in &conditions {
            for seed in 1..=3 {
                let controllers: [Box<dyn Controller>; 2] =
                    [Box::new(Pid::default()), Box::new(Hold::default())];
                for mut controller in controllers {
                    // Clean: no reading of a gyro at rest or moving is reported (stuck,
                    // replayed or anything else).
                    let clean =
                        reading_faults(plant, condition, seed, &mut *controller, vec![], steps);
                    if let Some((k, fault)) = clean
                        .iter()
                        .enumerate()
                        .find_map(|(k, f)| f.map(|f| (k, f)))
                    {
                        false_alarms.push((
                            p,
                            condition,
                            seed,
                            controller.name().to_owned(),
                            k,
                            fault,
                        ));
                    }
                    if condition.0 == 0.0 {
                        // At rest nothing moves: the repeat rule alone, after stuck_steps.
                        let onset = onset_to_report(
                            plant,
                            condition,
                            seed,
                            &mut *controller,
                            stuck(Gyro::Platform),
                        )
                        .expect("reported");
                        worst_rest = worst_rest.max(onset);
                        continue;
                    }
                    // Under vibration both gyros move: frozen from 40 s, reported within one
                    // step of the first frozen reading (it equals the last good one); a delay
                    // of 2 or 3 steps (by seed) replays readings, reported on its m-th
                    // replayed reading.
                    for gyro in Gyro::BOTH {
                        let g = gyro as usize;
                        let onset =
                            onset_to_report(plant, condition, seed, &mut *controller, stuck(gyro))
                                .expect("reported");
                        worst_onset[g] = worst_onset[g].max(onset);
                        let d = if seed == 2 { 5 } else { 3 };
                        let onset = onset_to_report(
                            plant,
                            condition,
                            seed,
                            &mut *controller,
                            delay(gyro, d),
                        );
                        let worst = &mut worst_delay[p][usize::from(d == 5)];
                        *worst = match (*worst, onset) {
                            (Some(a), Some(b)) => Some(a.max(b)),
                            _ => None,
                        };
                    }
                }
            }
        }
    }
    assert!(false_alarms.is_empty(), "false reports: {false_alarms:?}");
    // The base: its vibration estimate says the reading must move (at a turning point of
    // the rate, one step later); the platform: two repeats after motion.
    assert!(worst_onset[Gyro::Base as usize] <= 1, "{worst_onset:?}");
    assert!(worst_onset[Gyro::Platform as usize] <= 1, "{worst_onset:?}");
    let stuck_steps = MeasurementSettings::default().validation.stuck_steps;
    assert_eq!(worst_rest, stuck_steps - 1);
    // A replay is reported on its m-th replayed reading, m the least with p^m <= 0.001 (p the
    // chance that two readings of one rate coincide): the default gyro's p (about 0.075)
    // gives m = 3, the coarse gyro's (about 0.18) m = 5, so its 3-step delay stays unseen.
    println!("worst delay onset to report, per plant [d = 3, d = 5]: {worst_delay:?}");
    assert_eq!(worst_delay[0], [Some(2); 2]);
    assert_eq!(worst_delay[1], [Some(2); 2]);
    assert_eq!(worst_delay[2], [None, Some(4)]);
}

fn small_model() -> inertial_platform::identify::PlatformModel {
    let data = collect(
        &CollectSettings {
            conditions: vec![Condition::new(8.0, 4.8)],
            seeds: vec![1, 2],
            ..CollectSettings::default()
        },
        &|| {},
    )
    .unwrap();
    identify(
        &[LoadedDataset::from_dataset(&data)],
        &IdentifySettings {
            formulation: Formulation::Hybrid,
            trees: TreeSettings {
                n_estimators: 8,
                ..TreeSettings::paper()
            },
            ..IdentifySettings::default()
        },
    )
    .unwrap()
    .model
}

fn residual_run(
    plant: PlantParams,
    condition: (f64, f64),
    seed: u64,
    controller: &mut dyn Controller,
    faults: Vec<SensorFault>,
    steps: usize,
    settings: MeasurementSettings,
) -> Vec<(Option<ReadingFault>, [Option<f64>; 2])> {
    let sim = Simulator::new(
        plant,
        VibrationCondition::new(condition.0, condition.1),
        NoiseSettings::ON,
        seed,
    )
    .unwrap();
    let mut plant = FaultyGyros::new(sim, FaultSchedule { faults }).unwrap();
    let needs = MeasurementNeeds {
        vibration: true,
        forecast_rows: 0,
    }
    .union(controller.needs());
    let mut pipeline = MeasurementPipeline::new(settings, needs).unwrap();
    controller.reset();
    let mut out = Vec::with_capacity(steps);
    for k in 0..steps {
        let u = if k == 0 {
            controller.first_command().pwm
        } else {
            controller.control(pipeline.measurement()).pwm
        };
        let readings = plant.step(u).unwrap();
        let m = pipeline.update_predicted(
            readings,
            plant.sample_freshness(),
            k + 1,
            controller.predicted_platform_rate(),
        );
        out.push((
            m.reading_fault,
            [Gyro::Platform, Gyro::Base].map(|g| m.residual_sigmas(g)),
        ));
    }
    out
}

/// Steps from the onset of each bias step (`magnitudes`, deg/s, on `gyro` from 40 s for
/// 0.5 s) to its report, `None` if it was not reported within the fault.
fn bias_onsets(
    plant: PlantParams,
    condition: (f64, f64),
    seed: u64,
    build: &dyn Fn() -> Box<dyn Controller>,
    gyro: Gyro,
    magnitudes: &[f64],
) -> Vec<Option<usize>> {
    magnitudes
        .iter()
        .map(|&b| {
            let fault = SensorFault {
                magnitude_dps: Some(b),
                ..SensorFault::new(FaultKind::BiasStep, gyro, 40.0, 40.5)
            };
            let (first, after) = fault.step_span();
            let run = residual_run(
                plant,
                condition,
                seed,
                &mut *build(),
                vec![fault],
                after + 10,
                MeasurementSettings::default(),
            );
            (first..after)
                .find(|&k| run[k].0.is_some_and(|f| f.gyro == gyro))
                .map(|k| k - first)
        })
        .collect()
}

#[test]
fn bias_steps_are_reported_against_the_predictions_and_clean_runs_never() {
    let model = small_model();
    let mpc = || -> Box<dyn Controller> {
        let settings = EmMpcSettings {
            samples: 50,
            ..EmMpcSettings::preset(EmMpcPreset::Tuned)
        };
        Box::new(SafetyGuard::new(
            EmMpc::new(model.clone(), settings).unwrap(),
        ))
    };
    let pid = || -> Box<dyn Controller> { Box::new(Pid::default()) };
    let magnitudes = [2.0, 5.0, 10.0];
    let mut false_alarms = Vec::new();
    // Per gyro, at rest and moving, the worst steps to report per magnitude (`None`: one
    // not reported).
    let mut worst = [[[Some(0_usize); 3]; 2]; 2];
    // Per gyro, over the clean runs: the largest |residual| and CUSUM, in spreads.
    let mut clean_stats = [(0.0_f64, 0.0_f64); 2];
    // The platform at rest, 10 deg/s, per plant.
    let mut rest_platform = [Some(0_usize); 3];
    for (p, plant) in plants().into_iter().enumerate() {
        for condition in [(0.0, 0.0), (3.0, 2.0), (8.0, 4.8), (10.0, 6.4)] {
            let moving = usize::from(condition.0 > 0.0);
            for seed in 1..=2 {
                let clean = residual_run(
                    plant,
                    condition,
                    seed,
                    &mut *mpc(),
                    vec![],
                    3000,
                    MeasurementSettings::default(),
                );
                if let Some((k, f)) = clean
                    .iter()
                    .enumerate()
                    .find_map(|(k, r)| r.0.map(|f| (k, f)))
                {
                    false_alarms.push((p, condition, seed, k, f));
                }
                // The residuals' largest size and CUSUM (drift 1 spread), per gyro.
                for (g, stat) in clean_stats.iter_mut().enumerate() {
                    let z: Vec<f64> = clean.iter().filter_map(|r| r.1[g]).collect();
                    let (mut high, mut low) = (0.0_f64, 0.0_f64);
                    for &z in &z {
                        high = (high + z - 1.0).max(0.0);
                        low = (low - z - 1.0).max(0.0);
                        stat.1 = stat.1.max(high).max(low);
                    }
                    stat.0 = z.iter().fold(stat.0, |a, z| a.max(z.abs()));
                }
                // The bias steps on seed 1 only (the test's time).
                for gyro in Gyro::BOTH.into_iter().filter(|_| seed == 1) {
                    let onsets = bias_onsets(plant, condition, seed, &mpc, gyro, &magnitudes);
                    println!(
                        "plant {p} {condition:?} seed {seed} {gyro:?} bias {magnitudes:?} deg/s: \
                         reported after {onsets:?} steps"
                    );
                    if gyro == Gyro::Platform && moving == 0 {
                        rest_platform[p] = rest_platform[p].zip(onsets[2]).map(|(a, b)| a.max(b));
                    }
                    for (w, o) in worst[gyro as usize][moving].iter_mut().zip(onsets) {
                        *w = match (*w, o) {
                            (Some(a), Some(b)) => Some(a.max(b)),
                            _ => None,
                        };
                    }
                }
            }
        }
    }
    println!("worst steps to report [platform, base][rest, moving][2, 5, 10 deg/s]: {worst:?}");
    println!(
        "clean runs, largest |residual| and CUSUM (drift 1) in spreads [platform, base]: \
         {clean_stats:.2?}"
    );
    assert!(false_alarms.is_empty(), "false reports: {false_alarms:?}");
    // The base against the locked vibration estimate (residual rms about 0.05 deg/s): every
    // bias from 2 deg/s at once; at rest there is no locked estimate to read against.
    assert_eq!(worst[Gyro::Base as usize][1], [Some(0); 3]);
    assert_eq!(worst[Gyro::Base as usize][0], [None; 3]);
    // The platform against the EM-MPC's model: 10 deg/s at rest at once (16 spreads of its
    // closed-loop residual) on the default and the lighter plant (the coarse gyro's noise
    // makes it 8 spreads, at the threshold); under vibration the spread is larger and the
    // model's state takes the offset in after one step, so nothing is asserted but its
    // printout.
    println!("platform at rest, 10 deg/s, per plant: {rest_platform:?}");
    assert_eq!(rest_platform[..2], [Some(0); 2]);
    // The PID has no model: a platform bias step stays invisible to it.
    let onsets = bias_onsets(
        plants()[0],
        (8.0, 4.8),
        1,
        &pid,
        Gyro::Platform,
        &magnitudes,
    );
    assert_eq!(onsets, [None; 3]);
}

/// One EM-MPC run (the test's small model) on `plant` at (8 deg, 4.8 Hz) with `faults`: per
/// step, whether the base reading was reported, whether the MPC commanded it, the handovers
/// and lock losses so far, and the imputed samples in the vibration window.
fn gap_run(
    model: &inertial_platform::identify::PlatformModel,
    plant: PlantParams,
    faults: Vec<SensorFault>,
    steps: usize,
) -> Vec<(bool, bool, usize, usize, usize)> {
    let settings = EmMpcSettings {
        samples: 50,
        ..EmMpcSettings::preset(EmMpcPreset::Tuned)
    };
    let mut mpc = SafetyGuard::new(EmMpc::new(model.clone(), settings).unwrap());
    let sim = Simulator::new(
        plant,
        VibrationCondition::new(8.0, 4.8),
        NoiseSettings::ON,
        1,
    )
    .unwrap();
    let mut plant = FaultyGyros::new(sim, FaultSchedule { faults }).unwrap();
    let mut pipeline =
        MeasurementPipeline::new(MeasurementSettings::default(), mpc.needs()).unwrap();
    mpc.reset();
    let mut out = Vec::with_capacity(steps);
    let mut u = mpc.first_command().pwm;
    for k in 1..=steps {
        let readings = plant.step(u).unwrap();
        let m = pipeline.update_predicted(
            readings,
            plant.sample_freshness(),
            k,
            mpc.predicted_platform_rate(),
        );
        let primary_before = mpc.inner().fallback_counts().primary_steps;
        u = mpc.control(m).pwm;
        let counts = mpc.inner().fallback_counts();
        out.push((
            m.gyro_fault(Gyro::Base).is_some(),
            counts.primary_steps > primary_before,
            counts.handovers,
            mpc.inner().stats().lock_losses,
            m.vibration.map_or(0, |e| e.quality.imputed_samples),
        ));
    }
    out
}

#[test]
fn a_short_base_gap_keeps_the_lock_and_the_mpc_and_a_longer_one_hands_over() {
    let model = small_model();
    let vibration = inertial_platform::vibration::VibrationSettings::default();
    let bound = (vibration.max_imputed_share * vibration.window_len as f64).floor() as usize;
    // Faults from 12 s (the MPC acts by then), the run 4 s longer.
    let nan = |gyro, steps: usize| {
        SensorFault::new(FaultKind::Nan, gyro, 12.0, 12.0 + 0.02 * steps as f64)
    };
    let spike = SensorFault {
        magnitude_dps: Some(400.0),
        probability: Some(1.0),
        ..SensorFault::new(FaultKind::Spike, Gyro::Base, 12.0, 12.02)
    };
    let bias = SensorFault {
        magnitude_dps: Some(2.0),
        ..SensorFault::new(FaultKind::BiasStep, Gyro::Base, 12.0, 12.5)
    };
    let stuck = SensorFault::new(FaultKind::Stuck, Gyro::Base, 12.0, 12.1);
    let short: [(&str, SensorFault); 5] = [
        ("one NaN", nan(Gyro::Base, 1)),
        ("gap at the bound", nan(Gyro::Base, bound)),
        ("one spike", spike),
        ("2 deg/s bias step", bias),
        ("stuck 0.1 s", stuck),
    ];
    let (onset, steps) = (600, 800);
    // Handovers and lock losses from 1 s before the fault to the end.
    let span = |run: &[(bool, bool, usize, usize, usize)]| {
        let (before, end) = (run[onset - 50], run[steps - 1]);
        (end.2 - before.2, end.3 - before.3)
    };
    let most_imputed =
        |run: &[(bool, bool, usize, usize, usize)]| run.iter().map(|r| r.4).max().unwrap_or(0);
    for (p, plant) in plants().into_iter().enumerate() {
        for (name, fault) in short {
            let run = gap_run(&model, plant, vec![fault], steps);
            let reported: Vec<usize> = (0..steps).filter(|&k| run[k].0).collect();
            println!(
                "plant {p}, {name}: base readings reported at steps {reported:?}, imputed at \
                 most {}, (handovers, lock losses) {:?}",
                most_imputed(&run),
                span(&run),
            );
            assert!(!reported.is_empty(), "plant {p}, {name}: not reported");
            assert!(reported.len() <= bound, "plant {p}, {name}: {reported:?}");
            // The MPC commanded every step from before the fault to the end, with no
            // handover and no lost lock.
            assert!(
                (onset - 50..steps).all(|k| run[k].1),
                "plant {p}, {name}: the MPC did not act on every step"
            );
            assert_eq!(span(&run), (0, 0), "plant {p}, {name}");
            assert!(most_imputed(&run) > 0, "plant {p}, {name}: nothing imputed");
        }
        // One bad base reading more than the bound, and one bad platform reading (it spoils
        // the base reading too, and nothing measured is left): a gap, the lock lost and the
        // PID in charge, then the MPC back once the gap has left the window.
        for (name, fault, lost_at) in [
            (
                "gap over the bound",
                nan(Gyro::Base, bound + 1),
                onset + bound,
            ),
            ("one platform NaN", nan(Gyro::Platform, 1), onset),
        ] {
            let run = gap_run(&model, plant, vec![fault], steps);
            println!(
                "plant {p}, {name}: (handovers, lock losses) {:?}, imputed at most {}",
                span(&run),
                most_imputed(&run),
            );
            let (handovers, losses) = span(&run);
            assert!(handovers >= 1 && losses >= 1, "plant {p}, {name}");
            assert!(
                run[lost_at - 2].1,
                "plant {p}, {name}: the MPC stopped early"
            );
            assert!(
                !run[lost_at - 1].1,
                "plant {p}, {name}: the MPC acted without a lock"
            );
            assert!(
                run[steps - 1].1,
                "plant {p}, {name}: the MPC did not return"
            );
        }
    }
}
