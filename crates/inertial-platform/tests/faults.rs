//! Sensor faults in the closed loop: a short version of the `faults` experiment against the
//! PID and the EM-MPC (a small model identified here), asserting what must hold for every
//! fault: a valid command on every step, and the faults the readings can show reported
//! within one step of their onset.

#[path = "support/other_plant.rs"]
mod other_plant;

use inertial_platform::control::{
    CommandSource, Controller, EmMpc, EmMpcPreset, EmMpcSettings, Fault, Hold, InconsistentWith,
    MeasurementPipeline, MeasurementSettings, Pid, ReadingFault, ReadingFaultKind, RunSettings,
    SafetyGuard, StepRecord, run_closed_loop,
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
    // (0.1-1.4 s after a regained control, docs/inertial-platform.md "The tuned preset across
    // conditions"); the last repetition must not be cut off by the end of the run.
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
            // replayed one with the default gyro at the latest (the replay rule; sooner where
            // the model-free prediction makes the replayed values unlikely, tests below);
            // after the `d` replayed readings the delayed stream is plausible again.
            // With the PID the model-free prediction may see the first delayed reading off
            // it (when the rate moved far in 3 steps and the loop was settled), and later
            // ones where the delayed loop leaves it.
            FaultKind::Delay => {
                assert!(row.onset_to_report_steps <= Some(2), "{what}");
                assert_eq!(row.reported_occurrences, 3, "{what}");
                assert!(row.reported_readings <= row.affected_readings, "{what}");
            }
            // Below the jump bound: a 2 deg/s step of the base gyro is far outside the locked
            // vibration estimate's prediction (with either controller: the base is checked
            // whatever the controller reads, `check_base_always`); the platform's is within
            // the EM-MPC's closed-loop model residual, and the PID has no model (tests below).
            FaultKind::BiasStep => {
                let expected = (scenario.gyro == Gyro::Base).then_some(0);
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
        .map(|(fault, _, _)| fault)
        .collect()
}

/// `plant` at `condition` (amplitude deg, frequency Hz) with noise, its gyros under `faults`.
fn faulty_plant(
    plant: PlantParams,
    condition: (f64, f64),
    seed: u64,
    faults: Vec<SensorFault>,
) -> FaultyGyros<Simulator> {
    let sim = Simulator::new(
        plant,
        VibrationCondition::new(condition.0, condition.1),
        NoiseSettings::ON,
        seed,
    )
    .unwrap();
    FaultyGyros::new(sim, FaultSchedule { faults }).unwrap()
}

/// The default plant, a lighter one with a stiffer cable and more cogging, and one with a
/// coarser, noisier gyro.
fn plants() -> [PlantParams; 3] {
    let default = PlantParams::default();
    let lighter = other_plant::other_plant();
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
    // Per plant, the worst steps from a platform freeze at rest to its report.
    let mut worst_rest = [0_usize; 3];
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
                        worst_rest[p] = worst_rest[p].max(onset);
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
    // At rest the repeat rule alone: after the least n repeats with p^n <= stuck_coincidence
    // (1e-7; p about 0.09 on the default gyro, so n = 7, 6 steps after the first frozen
    // reading), at most after stuck_steps (the coarse gyro's p, about 0.18, needs 10).
    let stuck_steps = MeasurementSettings::default().validation.stuck_steps;
    println!("platform frozen at rest, worst steps to report per plant: {worst_rest:?}");
    assert!(
        worst_rest.iter().all(|&w| w < stuck_steps),
        "{worst_rest:?}"
    );
    assert!(
        worst_rest[..2].iter().all(|&w| w < stuck_steps - 1),
        "{worst_rest:?}"
    );
    // A replay is reported on its m-th replayed reading, m the least with p^m <= 0.001 (p the
    // chance that two readings of one rate coincide): the default gyro's p (about 0.075)
    // gives m = 3, the coarse gyro's (about 0.18) m = 5, so that rule alone misses its
    // 3-step delay. The model-free prediction of the platform reading reports a delay sooner
    // where the rate moved far over it (printed), and makes the replayed values unlikely
    // coincidences (the replay rule's chance under it): the coarse gyro's 3-step delay too.
    println!("worst delay onset to report, per plant [d = 3, d = 5]: {worst_delay:?}");
    for worst in &worst_delay[..2] {
        assert!(
            worst.iter().all(|w| w.is_some_and(|w| w <= 2)),
            "{worst_delay:?}"
        );
    }
    assert!(worst_delay[2][1].is_some_and(|w| w <= 4), "{worst_delay:?}");
    assert!(worst_delay[2][0].is_some(), "{worst_delay:?}");
}

/// The guarded EM-MPC of the tuned preset with 50 samples on `model`.
fn guarded_small_mpc(model: &inertial_platform::identify::PlatformModel) -> Box<dyn Controller> {
    let settings = EmMpcSettings {
        samples: 50,
        ..EmMpcSettings::preset(EmMpcPreset::Tuned)
    };
    Box::new(SafetyGuard::new(
        EmMpc::new(model.clone(), settings).unwrap(),
    ))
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

/// One step of [`residual_run`]: the reading fault, the model residuals per gyro (in
/// spreads) and the model-free prediction's residual (in spreads) and spread (deg/s).
type StepVerdict = (Option<ReadingFault>, [Option<f64>; 2], Option<(f64, f64)>);

/// A controller under test, built afresh per run.
type Build<'a> = (&'a str, &'a dyn Fn() -> Box<dyn Controller>);

fn residual_run(
    plant: PlantParams,
    condition: (f64, f64),
    seed: u64,
    controller: &mut dyn Controller,
    faults: Vec<SensorFault>,
    steps: usize,
    settings: MeasurementSettings,
) -> Vec<StepVerdict> {
    commanded_run(plant, condition, seed, controller, faults, steps, settings).1
}

/// The commands and the verdicts of a closed-loop run, the pipeline computing what the
/// controller needs (the base is checked against the vibration estimate with any controller
/// while `settings.validation.check_base_always` is set, as by default).
fn commanded_run(
    plant: PlantParams,
    condition: (f64, f64),
    seed: u64,
    controller: &mut dyn Controller,
    faults: Vec<SensorFault>,
    steps: usize,
    settings: MeasurementSettings,
) -> (Vec<f64>, Vec<StepVerdict>) {
    let mut plant = faulty_plant(plant, condition, seed, faults);
    let mut pipeline = MeasurementPipeline::new(settings, controller.needs()).unwrap();
    controller.reset();
    let (mut commands, mut out) = (Vec::with_capacity(steps), Vec::with_capacity(steps));
    for k in 0..steps {
        let u = if k == 0 {
            controller.first_command().pwm
        } else {
            controller.control(pipeline.measurement()).pwm
        };
        commands.push(u);
        pipeline.note_command(u.clamp(40.0, 60.0));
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
            m.innovation_sigmas().zip(m.innovation_spread_dps()),
        ));
    }
    (commands, out)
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
            let onset = (first..after).find(|&k| run[k].0.is_some_and(|f| f.gyro == gyro));
            if let Some(fault) = onset.and_then(|k| run[k].0) {
                // The base is checked against the vibration estimate, the platform against
                // the controller's model or the model-free prediction.
                let checks: &[InconsistentWith] = match gyro {
                    Gyro::Base => &[InconsistentWith::VibrationEstimate],
                    Gyro::Platform => &[
                        InconsistentWith::ControllerModel,
                        InconsistentWith::ModelFree,
                    ],
                };
                match fault.kind {
                    ReadingFaultKind::Inconsistent => assert!(
                        fault.inconsistent_with.is_some_and(|c| checks.contains(&c)),
                        "{fault:?}"
                    ),
                    _ => assert_eq!(fault.inconsistent_with, None, "{fault:?}"),
                }
                println!("bias {b} deg/s on {gyro:?} reported: {fault:?}");
            }
            onset.map(|k| k - first)
        })
        .collect()
}

#[test]
fn bias_steps_are_reported_against_the_predictions_and_clean_runs_never() {
    let model = small_model();
    let mpc = || guarded_small_mpc(&model);
    let pid = || -> Box<dyn Controller> { Box::new(Pid::default()) };
    let builds: [Build<'_>; 2] = [("em-mpc", &mpc), ("pid", &pid)];
    let magnitudes = [2.0, 5.0, 10.0];
    let (em_mpc, pid) = (0, 1);
    let mut false_alarms = Vec::new();
    // Per controller (EM-MPC, PID) and gyro, at rest and moving, the worst steps to report
    // per magnitude (`None`: one not reported).
    let mut worst = [[[[Some(0_usize); 3]; 2]; 2]; 2];
    // Per gyro, over the clean EM-MPC runs: the largest |residual| and CUSUM, in spreads;
    // and over all clean runs the largest |residual| of the model-free prediction.
    let mut clean_stats = [(0.0_f64, 0.0_f64); 2];
    let mut innovation_max = 0.0_f64;
    for (p, plant) in plants().into_iter().enumerate() {
        for condition in [(0.0, 0.0), (3.0, 2.0), (8.0, 4.8), (10.0, 6.4)] {
            let moving = usize::from(condition.0 > 0.0);
            for (c, (name, build)) in builds.into_iter().enumerate() {
                for seed in 1..=2 {
                    let clean = residual_run(
                        plant,
                        condition,
                        seed,
                        &mut *build(),
                        vec![],
                        3000,
                        MeasurementSettings::default(),
                    );
                    if let Some((k, f)) = clean
                        .iter()
                        .enumerate()
                        .find_map(|(k, r)| r.0.map(|f| (k, f)))
                    {
                        false_alarms.push((p, condition, name, seed, k, f));
                    }
                    // The model-free prediction: its spread (median over the run, deg/s)
                    // and largest residual.
                    let mut spreads: Vec<f64> =
                        clean.iter().filter_map(|r| r.2.map(|i| i.1)).collect();
                    spreads.sort_by(f64::total_cmp);
                    let largest = clean
                        .iter()
                        .filter_map(|r| r.2.map(|i| i.0.abs()))
                        .fold(0.0_f64, f64::max);
                    innovation_max = innovation_max.max(largest);
                    println!(
                        "plant {p} {condition:?} {name} seed {seed}: model-free prediction \
                         spread {:.3} deg/s (median), largest residual {largest:.2} spreads",
                        spreads.get(spreads.len() / 2).copied().unwrap_or(f64::NAN)
                    );
                    // The model residuals' largest size and CUSUM (drift 1 spread), per gyro.
                    for (g, stat) in clean_stats.iter_mut().enumerate().filter(|_| c == 0) {
                        let z: Vec<f64> = clean.iter().filter_map(|r| r.1[g]).collect();
                        let (mut high, mut low) = (0.0_f64, 0.0_f64);
                        for &z in &z {
                            high = (high + z - 1.0).max(0.0);
                            low = (low - z - 1.0).max(0.0);
                            stat.1 = stat.1.max(high).max(low);
                        }
                        stat.0 = z.iter().fold(stat.0, |a, z| a.max(z.abs()));
                    }
                    // The bias steps on seed 1 only (the test's time); the base's check does
                    // not depend on the controller, so the PID's on the platform only.
                    for gyro in Gyro::BOTH
                        .into_iter()
                        .filter(|&g| seed == 1 && (c == em_mpc || g == Gyro::Platform))
                    {
                        let onsets = bias_onsets(plant, condition, seed, build, gyro, &magnitudes);
                        println!(
                            "plant {p} {condition:?} {name} seed {seed} {gyro:?} bias \
                             {magnitudes:?} deg/s: reported after {onsets:?} steps"
                        );
                        for (w, o) in worst[c][gyro as usize][moving].iter_mut().zip(onsets) {
                            *w = match (*w, o) {
                                (Some(a), Some(b)) => Some(a.max(b)),
                                _ => None,
                            };
                        }
                    }
                }
            }
        }
    }
    println!(
        "worst steps to report, EM-MPC [platform, base][rest, moving][2, 5, 10 deg/s]: {:?}; \
         PID, platform [rest, moving][2, 5, 10 deg/s]: {:?}",
        worst[em_mpc],
        worst[pid][Gyro::Platform as usize]
    );
    println!(
        "clean EM-MPC runs, largest |residual| and CUSUM (drift 1) in spreads [platform, \
         base]: {clean_stats:.2?}; model-free prediction, all clean runs: {innovation_max:.2}"
    );
    assert!(false_alarms.is_empty(), "false reports: {false_alarms:?}");
    // The base against the locked vibration estimate (residual rms about 0.05 deg/s): every
    // bias from 2 deg/s at once; at rest there is no locked estimate to read against (a base
    // that starts to move and a bias step look alike there).
    assert_eq!(worst[em_mpc][Gyro::Base as usize][1], [Some(0); 3]);
    assert_eq!(worst[em_mpc][Gyro::Base as usize][0], [None; 3]);
    // The platform at rest, against the model-free one-step prediction (its spread there is
    // the gyro noise's, about 0.06 deg/s on the default gyro, 0.11 on the coarse one): every
    // bias from 2 deg/s at once on every plant, with either controller. Under vibration the
    // platform rate moves by 1-3 deg/s per step unpredictably (LuGre friction), so only the
    // printout says which were seen.
    assert_eq!(worst[em_mpc][Gyro::Platform as usize][0], [Some(0); 3]);
    assert_eq!(worst[pid][Gyro::Platform as usize][0], [Some(0); 3]);
}

/// The model-free prediction's check after a fault: with the PID a platform fault (a frozen
/// gyro, a delay, spikes) destabilises the loop for a while, and the transient after it or a
/// limit cycle is outside what the regression has learnt. No healthy reading after the
/// fault may be reported (the check waits for 1 s of consistent readings after a gap or a
/// report): a 200 s run with the fault every 20 s, as in the `faults` command.
#[test]
fn no_healthy_reading_is_reported_after_a_platform_fault() {
    let mut false_reports = Vec::new();
    for kind in [FaultKind::Stuck, FaultKind::Delay, FaultKind::Spike] {
        for seed in 1..=3 {
            let faults: Vec<SensorFault> = (0..9)
                .map(|r| {
                    let start = 20.0 + 20.0 * r as f64;
                    SensorFault {
                        delay_steps: (kind == FaultKind::Delay).then_some(3),
                        magnitude_dps: (kind == FaultKind::Spike).then_some(600.0),
                        probability: (kind == FaultKind::Spike).then_some(0.2),
                        ..SensorFault::new(kind, Gyro::Platform, start, start + 0.5)
                    }
                })
                .collect();
            let spans: Vec<(usize, usize)> = faults.iter().map(|f| f.step_span()).collect();
            let run = reading_faults(
                plants()[0],
                (8.0, 4.8),
                seed,
                &mut Pid::default(),
                faults,
                10_000,
            );
            let outside = (0..run.len())
                .filter(|&k| run[k].is_some() && !spans.iter().any(|&(a, b)| k >= a && k < b))
                .count();
            if outside > 0 {
                false_reports.push((kind, seed, outside));
            }
        }
    }
    assert!(false_reports.is_empty(), "{false_reports:?}");
}

/// One step of [`gap_run`].
#[derive(Debug, Clone, Copy)]
struct GapStep {
    /// The base reading was reported.
    reported: bool,
    /// The MPC commanded the step.
    primary: bool,
    /// Handovers and lock losses so far.
    handovers: usize,
    lock_losses: usize,
    /// Imputed samples in the vibration window.
    imputed: usize,
    /// The fault injection changed the reading.
    affected: bool,
}

/// One EM-MPC run (the test's small model) on `plant` at `condition` (deg, Hz) with
/// `faults`, per step.
fn gap_run(
    model: &inertial_platform::identify::PlatformModel,
    plant: PlantParams,
    condition: (f64, f64),
    faults: Vec<SensorFault>,
    steps: usize,
) -> Vec<GapStep> {
    let settings = EmMpcSettings {
        samples: 50,
        ..EmMpcSettings::preset(EmMpcPreset::Tuned)
    };
    let mut mpc = SafetyGuard::new(EmMpc::new(model.clone(), settings).unwrap());
    let mut plant = faulty_plant(plant, condition, 1, faults);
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
        out.push(GapStep {
            reported: m.gyro_fault(Gyro::Base).is_some(),
            primary: counts.primary_steps > primary_before,
            handovers: counts.handovers,
            lock_losses: mpc.inner().stats().lock_losses,
            imputed: m.vibration.map_or(0, |e| e.quality.imputed_samples),
            affected: plant.last_affected(),
        });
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
    let span = |run: &[GapStep]| {
        let (before, end) = (run[onset - 50], run[steps - 1]);
        (
            end.handovers - before.handovers,
            end.lock_losses - before.lock_losses,
        )
    };
    let most_imputed = |run: &[GapStep]| run.iter().map(|r| r.imputed).max().unwrap_or(0);
    for (p, plant) in plants().into_iter().enumerate() {
        for (name, fault) in short {
            let run = gap_run(&model, plant, (8.0, 4.8), vec![fault], steps);
            let reported: Vec<usize> = (0..steps).filter(|&k| run[k].reported).collect();
            println!(
                "plant {p}, {name}: base readings reported at steps {reported:?}, imputed at \
                 most {}, (handovers, lock losses) {:?}",
                most_imputed(&run),
                span(&run),
            );
            assert!(!reported.is_empty(), "plant {p}, {name}: not reported");
            // A bias step is a new level: each `jump_confirm_steps`-th (3rd) agreeing offset
            // reading is accepted and enters the window measured, so its reports never make
            // a run of imputations as long as the bound, however many they are.
            let (mut longest_run, mut run_len) = (0, 0);
            for (i, &k) in reported.iter().enumerate() {
                run_len = if i > 0 && reported[i - 1] + 1 == k {
                    run_len + 1
                } else {
                    1
                };
                longest_run = usize::max(longest_run, run_len);
            }
            if name == "2 deg/s bias step" {
                assert!(longest_run < bound, "plant {p}, {name}: {reported:?}");
            } else {
                assert!(reported.len() <= bound, "plant {p}, {name}: {reported:?}");
            }
            // The MPC commanded every step from before the fault to the end, with no
            // handover and no lost lock.
            assert!(
                (onset - 50..steps).all(|k| run[k].primary),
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
            let run = gap_run(&model, plant, (8.0, 4.8), vec![fault], steps);
            println!(
                "plant {p}, {name}: (handovers, lock losses) {:?}, imputed at most {}",
                span(&run),
                most_imputed(&run),
            );
            let (handovers, losses) = span(&run);
            assert!(handovers >= 1 && losses >= 1, "plant {p}, {name}");
            assert!(
                run[lost_at - 2].primary,
                "plant {p}, {name}: the MPC stopped early"
            );
            assert!(
                !run[lost_at - 1].primary,
                "plant {p}, {name}: the MPC acted without a lock"
            );
            assert!(
                run[steps - 1].primary,
                "plant {p}, {name}: the MPC did not return"
            );
        }
    }
}

/// A train of base-gyro spikes under vibration (50 deg/s, below the jump bound, on 30 % of
/// the steps for 2 s): every spiked reading is reported on its own step (each checked
/// against the vibration estimate renewed after the reading before it, imputed in the
/// window and left out of the fit), no clean reading between them is, and the lock and the
/// MPC hold throughout. Before, only the first spike was reported: the next reading went
/// unchecked, a spike entered the fit and the lock was lost.
#[test]
fn a_base_spike_train_is_reported_spike_by_spike_and_the_lock_holds() {
    let model = small_model();
    let spikes = SensorFault {
        magnitude_dps: Some(50.0),
        probability: Some(0.3),
        seed: 7,
        ..SensorFault::new(FaultKind::Spike, Gyro::Base, 12.0, 14.0)
    };
    let (onset, steps) = (600, 900);
    for (p, plant) in plants().into_iter().enumerate() {
        for condition in [(8.0, 4.8), (5.0, 3.2)] {
            let run = gap_run(&model, plant, condition, vec![spikes], steps);
            let affected: Vec<usize> = (0..steps).filter(|&k| run[k].affected).collect();
            let reported: Vec<usize> = (0..steps).filter(|&k| run[k].reported).collect();
            let (before, end) = (run[onset - 50], run[steps - 1]);
            let lost = (
                end.handovers - before.handovers,
                end.lock_losses - before.lock_losses,
            );
            let most_imputed = run.iter().map(|r| r.imputed).max().unwrap_or(0);
            println!(
                "plant {p} {condition:?}: {} of {} spikes reported, {} reports in all, imputed \
                 at most {most_imputed}, (handovers, lock losses) {lost:?}",
                reported.iter().filter(|&&k| run[k].affected).count(),
                affected.len(),
                reported.len(),
            );
            assert!(affected.len() > 20, "plant {p} {condition:?}: {affected:?}");
            assert_eq!(reported, affected, "plant {p} {condition:?}");
            assert_eq!(lost, (0, 0), "plant {p} {condition:?}");
            assert!(
                (onset - 50..steps).all(|k| run[k].primary),
                "plant {p} {condition:?}: the MPC did not act on every step"
            );
        }
    }
}

/// Steps from the onset of a 3-step platform delay (from 40 s) to its report with
/// `settings`, `None` if not reported within the fault.
fn delay_onset_with(
    plant: PlantParams,
    condition: (f64, f64),
    seed: u64,
    controller: &mut dyn Controller,
    settings: MeasurementSettings,
) -> Option<usize> {
    let fault = delay(Gyro::Platform, 3);
    let (first, after) = fault.step_span();
    let run = residual_run(
        plant,
        condition,
        seed,
        controller,
        vec![fault],
        after + 50,
        settings,
    );
    (first..after)
        .find(|&k| run[k].0.is_some_and(|f| f.gyro == fault.gyro))
        .map(|report| report - first)
}

/// The replay rule's chance from the model-free prediction
/// (`ReadingValidation::replay_predicted_coincidence`): a 3-step platform delay whose replayed
/// readings are unlikely values under the prediction (the loop moved over the delay, or the
/// delayed reading sent the prediction off) is reported within one step of its onset, where
/// the `p^m` rule alone needs 2 steps (its 3rd replayed reading); and no run is reported later
/// than with that rule alone. "Alone": a budget of 1e-300, which only a run hundreds of
/// spreads off the prediction meets (the model-free check reports such a reading anyway).
/// On two plants (the default and the other one), at two conditions, with the EM-MPC (the
/// test's small model) and the PID, plant seeds 1-4; asserted within one step where the
/// readings carry the evidence (printed: the other runs are at 2 steps with both rules,
/// their replayed readings as likely under the prediction as a chance coincidence is in the
/// clean runs).
#[test]
fn a_delay_the_prediction_finds_unlikely_is_reported_within_one_step_on_two_plants() {
    let model = small_model();
    let mpc = || guarded_small_mpc(&model);
    let pid = || -> Box<dyn Controller> { Box::new(Pid::default()) };
    let builds: [Build<'_>; 2] = [("em-mpc", &mpc), ("pid", &pid)];
    let mut alone = MeasurementSettings::default();
    alone.validation.replay_predicted_coincidence = 1e-300;
    let plants = plants();
    // (condition, controller, seeds) where the delay is asserted within one step.
    let within_one: [((f64, f64), &str, &[u64]); 2] = [
        ((3.0, 2.0), "em-mpc", &[1, 2]),
        ((5.0, 3.2), "pid", &[1, 2, 3, 4]),
    ];
    let mut sooner = 0;
    for condition in [(3.0, 2.0), (5.0, 3.2)] {
        for (name, build) in builds {
            for (p, &plant) in plants[..2].iter().enumerate() {
                let mut onsets = Vec::new();
                for seed in 1..=4 {
                    let with =
                        delay_onset_with(plant, condition, seed, &mut *build(), Default::default());
                    let without = delay_onset_with(plant, condition, seed, &mut *build(), alone);
                    onsets.push((without, with));
                    let what = format!("{condition:?} {name} plant {p} seed {seed}");
                    let with = with.unwrap_or_else(|| panic!("{what}: not reported"));
                    assert!(
                        without.is_none_or(|w| with <= w),
                        "{what}: {without:?} -> {with}"
                    );
                    let asserted = within_one.iter().any(|(c, n, seeds)| {
                        *c == condition && *n == name && seeds.contains(&seed)
                    });
                    if asserted {
                        assert!(with <= 1, "{what}: {with} steps");
                        sooner += usize::from(without.is_none_or(|w| w > 1));
                    }
                }
                println!(
                    "3-step delay {condition:?} {name} plant {p}, steps to report (p^m rule \
                     alone, with the prediction's chance) seeds 1-4: {onsets:?}"
                );
            }
        }
    }
    // The p^m rule alone reported some of the asserted runs after 2 steps.
    assert!(sooner > 0, "the prediction's chance made no run sooner");
}

/// The base gyro is checked whatever the controller reads
/// (`ReadingValidation::check_base_always`, default on): under the PID, which asks for no
/// vibration estimate, a 2 deg/s base bias step and a frozen base gyro are reported on their
/// first reading, on 3 plants at two conditions, and the PID's commands are the same as with
/// the check off (the PID reads no base).
#[test]
fn the_base_gyro_is_checked_under_the_pid_too_and_its_commands_stay_the_same() {
    let bias = SensorFault {
        magnitude_dps: Some(2.0),
        ..SensorFault::new(FaultKind::BiasStep, Gyro::Base, 40.0, 40.5)
    };
    let off = {
        let mut settings = MeasurementSettings::default();
        settings.validation.check_base_always = false;
        settings
    };
    for (p, plant) in plants().into_iter().enumerate() {
        for condition in [(8.0, 4.8), (5.0, 3.2)] {
            for fault in [bias, stuck(Gyro::Base)] {
                let (first, after) = fault.step_span();
                let steps = after + 50;
                let onset = |reports: &[Option<ReadingFault>]| {
                    (first..after)
                        .find(|&k| reports[k].is_some_and(|f| f.gyro == Gyro::Base))
                        .map(|k| k - first)
                };
                // The PID's own needs: it asks for no vibration estimate.
                let pid_run = |settings| {
                    let (commands, verdicts) = commanded_run(
                        plant,
                        condition,
                        1,
                        &mut Pid::default(),
                        vec![fault],
                        steps,
                        settings,
                    );
                    let reports: Vec<_> = verdicts.into_iter().map(|v| v.0).collect();
                    (commands, reports)
                };
                let (checked, reports) = pid_run(MeasurementSettings::default());
                let (unchecked, unchecked_reports) = pid_run(off);
                let what = format!("plant {p} {condition:?} {:?}", fault.kind);
                println!(
                    "{what}: reported after {:?} steps (check off: {:?})",
                    onset(&reports),
                    onset(&unchecked_reports)
                );
                assert_eq!(onset(&reports), Some(0), "{what}");
                assert!(reports[..first].iter().all(Option::is_none), "{what}");
                assert_eq!(checked, unchecked, "{what}");
            }
        }
    }
}

/// The trajectory says what happened, as a user reading it sees it, on two plants:
/// - the EM-MPC's model returning NaN for the commands of steps 600..610 (12 s, the MPC
///   acting by then; the readings good): the last safe command held for the hold time
///   (3 steps, each naming the fault), then the PID after the hand-over, then the MPC again
///   once its model works, and no bad reading anywhere;
/// - the platform gyro reading NaN for 0.2 s from 12 s: each of those readings recorded as
///   a bad platform reading, the vibration lock lost with them, so the PID commands at once
///   (bumpless, no hold: the MPC may not act without the lock), and the MPC again later.
#[test]
fn a_fault_runs_records_show_the_hold_then_the_pid_then_the_mpc_again() {
    use sampo_core::faults::{FaultWindow, NanScope, NanSettings};
    let model = small_model();
    let settings = RunSettings {
        duration_s: 16.0,
        ..RunSettings::default()
    };
    let mpc = || {
        let settings = EmMpcSettings {
            samples: 50,
            ..EmMpcSettings::preset(EmMpcPreset::Tuned)
        };
        SafetyGuard::new(EmMpc::new(model.clone(), settings).unwrap())
    };
    let hold_steps = 3;
    for (p, plant) in plants().into_iter().take(2).enumerate() {
        // The model fault.
        let (onset, end) = (600, 610);
        let mut faulty_model = mpc();
        faulty_model
            .inner_mut()
            .set_nan_fault(Some(NanSettings {
                window: FaultWindow {
                    start_step: onset as u64,
                    end_step: Some(end as u64),
                },
                scope: NanScope::ControlStep,
                ..NanSettings::default()
            }))
            .unwrap();
        let mut sim = faulty_plant(plant, (8.0, 4.8), 1, vec![]);
        let run = run_closed_loop(&mut sim, &mut faulty_model, &settings).unwrap();
        let t: &[StepRecord] = &run.trajectory;
        let sources = |range: std::ops::Range<usize>| -> Vec<CommandSource> {
            t[range].iter().map(|r| r.command_source).collect()
        };
        println!("plant {p}, model NaN: {:?}", sources(onset - 2..end + 4));
        use CommandSource::{Fallback as Pid, Hold as Held, Primary as Mpc};
        assert_eq!(sources(onset - 50..onset), [Mpc; 50], "plant {p}");
        assert_eq!(
            sources(onset..onset + hold_steps),
            [Held; 3],
            "plant {p}: not held"
        );
        assert_eq!(
            sources(onset + hold_steps..end),
            [Pid; 7],
            "plant {p}: no hand-over"
        );
        assert_eq!(sources(end..end + 50), [Mpc; 50], "plant {p}: no return");
        for r in t {
            let held = r.command_source == Held;
            assert_eq!(
                r.hold_fault,
                held.then_some(Fault::NonFiniteOutput),
                "plant {p}, step {}",
                r.k
            );
            assert_eq!(r.reading_fault, None, "plant {p}, step {}", r.k);
        }

        // The platform gyro's NaN readings: rows 599..609 (their end times in [12, 12.2)).
        let fault = SensorFault::new(FaultKind::Nan, Gyro::Platform, 12.0, 12.2);
        let (first, after) = (599, 609);
        let mut sim = faulty_plant(plant, (8.0, 4.8), 1, vec![fault]);
        let run = run_closed_loop(&mut sim, &mut mpc(), &settings).unwrap();
        let t: &[StepRecord] = &run.trajectory;
        let nan = Some(ReadingFault {
            gyro: Gyro::Platform,
            kind: ReadingFaultKind::NonFinite,
            inconsistent_with: None,
        });
        let bad: Vec<usize> = t
            .iter()
            .filter(|r| r.reading_fault.is_some())
            .map(|r| r.k)
            .collect();
        assert_eq!(bad, (first..after).collect::<Vec<_>>(), "plant {p}");
        assert!(
            (first..after).all(|k| t[k].reading_fault == nan),
            "plant {p}"
        );
        let back = (after..t.len())
            .find(|&k| t[k].command_source == Mpc)
            .expect("the MPC came back");
        println!(
            "plant {p}, platform NaN: the PID from {}, the MPC from {back}",
            first + 1
        );
        assert_eq!(sources(first - 50..first + 1), [Mpc; 51], "plant {p}");
        assert!(
            t[first + 1..back].iter().all(|r| r.command_source == Pid),
            "plant {p}: {:?}",
            sources(first + 1..back)
        );
        assert!(t.iter().all(|r| r.hold_fault.is_none()), "plant {p}");
    }
}
