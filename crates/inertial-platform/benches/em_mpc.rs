//! One EM-MPC optimisation (one control step) on identified platform models: preset `paper`
//! on the 64-tree `narx-trees` model (paper tree settings) and preset `tuned` on the `hybrid`
//! model. The models are identified first from three 14 s PID runs at (8 deg, 4.8 Hz).
//!
//! `cargo bench -p inertial-platform --bench em_mpc`

// `criterion_group!` generates an undocumented public function.
#![allow(missing_docs)]

use criterion::{Criterion, criterion_group, criterion_main};
use inertial_platform::control::{
    Controller, EmMpc, EmMpcPreset, EmMpcSettings, PidGains, RunSettings, run_closed_loop,
};
use inertial_platform::experiments::{CollectSettings, Condition, collect};
use inertial_platform::identify::{Formulation, IdentifySettings, LoadedDataset, identify};
use inertial_platform::plant::{NoiseSettings, PlantParams, Simulator, VibrationCondition};

fn warmed(formulation: Formulation, preset: EmMpcPreset, data: &LoadedDataset) -> EmMpc {
    let settings = IdentifySettings {
        formulation,
        ..IdentifySettings::default()
    };
    let model = identify(std::slice::from_ref(data), &settings)
        .unwrap()
        .model;
    let mut mpc = EmMpc::new(
        model,
        EmMpcSettings {
            pid: PidGains {
                kp: 4.362,
                ki: 0.0021,
                kd: 0.180,
            },
            ..EmMpcSettings::preset(preset)
        },
    )
    .unwrap();
    // Six seconds in closed loop: the vibration estimate is locked and the MPC in charge.
    let mut plant = Simulator::new(
        PlantParams::default(),
        VibrationCondition::new(8.0, 4.8),
        NoiseSettings::ON,
        1,
    )
    .unwrap();
    let run = RunSettings {
        duration_s: 6.0,
        ..RunSettings::default()
    };
    run_closed_loop(&mut plant, &mut mpc, &run).unwrap();
    assert!(mpc.stats().mpc_steps > 0, "{}", mpc.name());
    mpc
}

fn bench(c: &mut Criterion) {
    let settings = CollectSettings {
        conditions: vec![Condition::new(8.0, 4.8)],
        seeds: vec![1, 2, 3],
        ..CollectSettings::default()
    };
    let data = LoadedDataset::from_dataset(&collect(&settings, &|| {}).unwrap());
    let mut group = c.benchmark_group("em_mpc_step");
    for (name, formulation, preset) in [
        (
            "paper_preset_narx_trees_64",
            Formulation::NarxTrees,
            EmMpcPreset::Paper,
        ),
        (
            "tuned_preset_hybrid",
            Formulation::Hybrid,
            EmMpcPreset::Tuned,
        ),
    ] {
        // Identified and warmed up on first use, so that a filtered run (or a profile of one
        // benchmark) only builds the model it measures.
        let mut mpc = None;
        group.bench_function(name, |b| {
            let mpc = mpc.get_or_insert_with(|| warmed(formulation, preset, &data));
            b.iter(|| mpc.plan(700))
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
