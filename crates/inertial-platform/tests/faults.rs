//! Sensor faults in the closed loop: a short version of the `faults` experiment against the
//! PID and the EM-MPC (a small model identified here), asserting what must hold for every
//! fault: a valid command on every step, and the faults the readings can show reported
//! within one step of their onset.

use inertial_platform::control::{EmMpc, EmMpcPreset, EmMpcSettings, Pid, SafetyGuard};
use inertial_platform::experiments::{
    CollectSettings, Condition, ControllerUnderTest, FaultSettings, collect, fault_experiment,
};
use inertial_platform::identify::{
    Formulation, IdentifySettings, LoadedDataset, TreeSettings, identify,
};
use inertial_platform::plant::FaultKind;

#[test]
fn every_fault_leaves_a_valid_command_and_the_visible_ones_are_reported_at_once() {
    let data = collect(
        &CollectSettings {
            conditions: vec![Condition::new(8.0, 4.8)],
            seeds: vec![1, 2],
            ..CollectSettings::default()
        },
        &|| {},
    )
    .unwrap();
    let model = identify(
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
    .model;
    // 30 s runs: each fault from 8 s, 18 s and 28 s.
    let settings = FaultSettings {
        steps: 1500,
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
            }
            // Below the jump bound and a plausible signal: not visible in the readings.
            FaultKind::BiasStep | FaultKind::Delay => {
                assert_eq!(row.onset_to_report_steps, None, "{what}");
            }
        }
    }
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
