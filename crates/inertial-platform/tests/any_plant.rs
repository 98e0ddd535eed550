//! The learned-model pipeline on a plant that is not the default one (a lighter platform, a
//! stiffer cable, twice the cogging): `tune-pid` -> `collect` -> `identify` -> EM-MPC, through
//! the library, must beat that plant's tuned PID by at least 5x; and the commands honour the
//! config file's `[plant]` section and record it in the dataset and the model.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use inertial_platform::control::{
    Controller, EmMpc, EmMpcPreset, EmMpcSettings, MetricWindow, Pid, PidGains, RunSettings,
    SafetyGuard, run_closed_loop,
};
use inertial_platform::experiments::{
    CollectSettings, Condition, ControllerSpec, TuneSettings, collect, tune_pid,
};
use inertial_platform::identify::{
    IdentifyError, IdentifySettings, LoadedDataset, ModelExpectations, identify, read_model,
    write_model,
};
use inertial_platform::plant::{NoiseSettings, PlantParams, Simulator, VibrationCondition};

#[path = "support/other_plant.rs"]
mod other_plant;
use other_plant::other_plant;

const CONDITION: (f64, f64) = (8.0, 4.8);
const SEEDS: [u64; 2] = [1, 2];

/// `tune-pid`'s gains for the other plant (a small grid and refinement budget).
fn tuned_gains() -> PidGains {
    static GAINS: OnceLock<PidGains> = OnceLock::new();
    *GAINS.get_or_init(|| {
        let settings = TuneSettings {
            condition: Condition::new(CONDITION.0, CONDITION.1),
            seeds: SEEDS.to_vec(),
            plant: other_plant(),
            kp_grid: vec![1.0, 2.0, 4.0, 8.0],
            ki_grid: vec![0.01, 0.1],
            kd_grid: vec![0.09, 0.18, 0.36],
            refine_budget: 30,
            ..TuneSettings::default()
        };
        let outcome = tune_pid(&settings).unwrap();
        outcome
            .best
            .and_then(|best| best.gains)
            .expect("some gain set is accepted")
    })
}

/// Mean |theta| over (5, 14] s of one 14 s run on the other plant.
fn mean_abs(controller: &mut dyn Controller, seed: u64) -> f64 {
    let condition = VibrationCondition::new(CONDITION.0, CONDITION.1);
    let mut plant = Simulator::new(other_plant(), condition, NoiseSettings::ON, seed).unwrap();
    let settings = RunSettings {
        duration_s: 14.0,
        metric_window: MetricWindow::default(),
        ..RunSettings::default()
    };
    let run = run_closed_loop(&mut plant, controller, &settings).unwrap();
    run.metrics.mean_abs_angle_deg.unwrap()
}

#[test]
fn the_pipeline_on_another_plant_beats_its_tuned_pid_by_5x() {
    let plant = other_plant();
    let gains = tuned_gains();
    // `collect`'s defaults but for the plant, one condition and three seeds.
    let data = collect(
        &CollectSettings {
            conditions: vec![Condition::new(CONDITION.0, CONDITION.1)],
            seeds: vec![1, 2, 3],
            plant,
            ..CollectSettings::default()
        },
        &|| {},
    )
    .unwrap();
    assert_eq!(
        CollectSettings::default().controller,
        ControllerSpec::default()
    );
    let identified = identify(
        &[LoadedDataset::from_dataset(&data)],
        &IdentifySettings::default(),
    )
    .unwrap();
    // The model records its plant, and reading it back for another plant is refused.
    assert_eq!(identified.record.plant, plant);
    let dir = scratch("model");
    write_model(&dir, &identified).unwrap();
    let expect = |plant| ModelExpectations {
        formulation: None,
        plant: Some(plant),
    };
    let model = read_model(&dir, expect(&plant)).unwrap().model;
    assert!(matches!(
        read_model(&dir, expect(&PlantParams::default())),
        Err(IdentifyError::PlantMismatch { .. })
    ));

    let mut pid_sum = 0.0;
    let mut mpc_sum = 0.0;
    for seed in SEEDS {
        let settings = EmMpcSettings {
            samples: 50,
            pid: gains,
            seed,
            ..EmMpcSettings::preset(EmMpcPreset::Tuned)
        };
        let mut mpc = SafetyGuard::new(EmMpc::new(model.clone(), settings).unwrap());
        mpc_sum += mean_abs(&mut mpc, seed);
        assert!(mpc.inner().stats().mpc_fraction() > 0.5);
        assert_eq!(mpc.inner().stats().numerical_errors, 0);
        pid_sum += mean_abs(&mut Pid::with_gains(gains).unwrap(), seed);
    }
    assert!(
        mpc_sum * 5.0 <= pid_sum,
        "EM-MPC {} deg vs tuned PID {} deg (gains {gains:?})",
        mpc_sum / 2.0,
        pid_sum / 2.0
    );
}

fn scratch(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("any_plant_{name}"));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// The commands (they need the binary, built with the `cli` and `plots` features).
#[cfg(all(feature = "cli", feature = "plots"))]
mod commands {
    use super::{other_plant, scratch};
    use std::path::Path;
    use std::process::{Command, Output};

    fn run(args: &[&str]) -> Output {
        Command::new(env!("CARGO_BIN_EXE_inertial-platform"))
            .args(args)
            .output()
            .expect("the binary runs")
    }

    fn stdout(output: &Output) -> String {
        assert!(
            output.status.success(),
            "stderr: {}",
            String::from_utf8_lossy(&output.stderr)
        );
        String::from_utf8(output.stdout.clone()).unwrap()
    }

    fn json_file(path: &Path) -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
    }

    fn last_json(text: &str) -> serde_json::Value {
        serde_json::from_str(text.lines().last().unwrap()).unwrap()
    }

    #[test]
    fn the_commands_honour_the_configs_plant_and_record_it() {
        let plant = other_plant();
        let dir = scratch("cli");
        std::fs::create_dir_all(&dir).unwrap();
        let config = dir.join("config.toml");
        std::fs::write(
            &config,
            format!(
                "[plant]\ninertia = {:e}\ncable_stiffness = {}\ncogging_torque = {:e}\n",
                plant.inertia, plant.cable_stiffness, plant.cogging_torque
            ),
        )
        .unwrap();
        let config = config.to_str().unwrap();
        let data = dir.join("data");
        let model = dir.join("model");
        let (data_s, model_s) = (data.to_str().unwrap(), model.to_str().unwrap());
        stdout(&run(&[
            "collect",
            "--config",
            config,
            "--conditions",
            "8:4.8",
            "--seeds",
            "1,2,3",
            "--duration",
            "9",
            "--out",
            data_s,
        ]));
        let metadata = json_file(&data.join("metadata.json"));
        let inertia = |v: &serde_json::Value| v["inertia"].as_f64().unwrap();
        assert_eq!(inertia(&metadata["settings"]["plant"]), plant.inertia);
        stdout(&run(&[
            "identify", "--config", config, "--data", data_s, "--out", model_s,
        ]));
        let written = json_file(&model.join("model.json"));
        assert_eq!(inertia(&written["training"]["plant"]), plant.inertia);
        assert_eq!(
            written["training"]["plant"]["cogging_torque"].as_f64(),
            Some(plant.cogging_torque)
        );
        // The model drives the configured plant, and is refused for the default one.
        let simulate = |with_config: bool| {
            let mut args = vec![
                "simulate",
                "--controller",
                "em-mpc",
                "--model",
                model_s,
                "--mpc-samples",
                "20",
                "--duration",
                "6",
                "--json",
            ];
            if with_config {
                args.extend(["--config", config]);
            }
            run(&args)
        };
        let line = last_json(&stdout(&simulate(true)));
        assert!(line["mpc_fraction"].as_f64().unwrap() > 0.0, "{line}");
        let refused = simulate(false);
        assert!(!refused.status.success());
        let message = String::from_utf8_lossy(&refused.stderr);
        assert!(message.contains("another plant"), "{message}");
        // tune-pid judges the configured plant: its PWM-at-50 baseline differs from the default's.
        let tune = |with_config: bool| {
            let mut args = vec![
                "tune-pid",
                "--seeds",
                "1",
                "--kp-grid",
                "2",
                "--ki-grid",
                "0.01",
                "--kd-grid",
                "0.18",
                "--budget",
                "0",
                "--json",
            ];
            if with_config {
                args.extend(["--config", config]);
            }
            let line = last_json(&stdout(&run(&args)));
            line["outcome"]["baseline_hold"]["mean_abs_angle_deg"]
                .as_f64()
                .unwrap()
        };
        assert_ne!(tune(true), tune(false));
    }
}

/// `configs/other-plant.toml` (the plant `scripts/generalisation_table.sh --other-plant` runs
/// on) is this file's other plant: its `[plant]` section read as the config file reads it
/// (serde into `PlantParams`), so this runs without the `cli` feature too.
#[test]
fn the_other_plant_config_file_is_this_plant() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/other-plant.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let mut table: toml::Table = toml::from_str(&text).unwrap();
    let plant = table.remove("plant").expect("a [plant] section");
    assert!(table.is_empty(), "only [plant]: {table:?}");
    let file: PlantParams = plant.try_into().unwrap();
    #[cfg(feature = "cli")]
    {
        let config = inertial_platform::cli::config::ConfigFile::read(&path).unwrap();
        assert_eq!(config.plant, file);
    }
    let ours = other_plant();
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-12 * b.abs();
    assert!(close(file.inertia, ours.inertia), "{file:?}");
    assert!(
        close(file.cable_stiffness, ours.cable_stiffness),
        "{file:?}"
    );
    assert!(close(file.cogging_torque, ours.cogging_torque), "{file:?}");
    // Every other parameter is the default one.
    let rest = PlantParams {
        inertia: ours.inertia,
        cable_stiffness: ours.cable_stiffness,
        cogging_torque: ours.cogging_torque,
        ..file
    };
    assert_eq!(rest, ours);
}
