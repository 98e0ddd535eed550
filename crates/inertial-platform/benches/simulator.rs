//! Simulator throughput: simulated seconds per wall-clock second on one core.
//!
//! Criterion's `thrpt` line for these benches is in simulated seconds per second
//! (one "element" = one simulated second).

// `criterion_group!` generates an undocumented public function.
#![allow(missing_docs)]

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use inertial_platform::control::{Pid, RunSettings, run_closed_loop};
use inertial_platform::plant::{NoiseSettings, Plant, PlantParams, Simulator, VibrationCondition};

const SIMULATED_S: f64 = 14.0;

fn simulator(noise: NoiseSettings) -> Simulator {
    Simulator::new(
        PlantParams::default(),
        VibrationCondition::new(8.0, 4.8),
        noise,
        1,
    )
    .expect("valid settings")
}

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("simulator");
    group.throughput(Throughput::Elements(SIMULATED_S as u64));
    group.sample_size(20);
    let steps = (SIMULATED_S / 0.02).round() as usize;

    for (label, noise) in [
        ("noise_on", NoiseSettings::ON),
        ("noise_off", NoiseSettings::OFF),
    ] {
        let mut sim = simulator(noise);
        group.bench_function(format!("open_loop_14s_{label}"), |b| {
            b.iter(|| {
                sim.reset(1);
                let mut acc = 0.0;
                for k in 0..steps {
                    let u = 50.0 + 5.0 * ((k % 50) as f64 / 50.0 - 0.5);
                    acc += sim.step(u).expect("finite command").y_p;
                }
                std::hint::black_box(acc)
            });
        });
    }

    let mut sim = simulator(NoiseSettings::ON);
    let mut pid = Pid::default();
    let settings = RunSettings {
        record_trajectory: false,
        ..RunSettings::default()
    };
    group.bench_function("pid_closed_loop_14s_noise_on", |b| {
        b.iter(|| {
            sim.reset(1);
            let run = run_closed_loop(&mut sim, &mut pid, &settings).expect("valid run");
            std::hint::black_box(run.metrics.mean_abs_angle_deg)
        });
    });
    group.finish();
}

// No plots: the build machines have no system fonts, which criterion's plotters backend needs.
criterion_group! {
    name = benches;
    config = Criterion::default().without_plots();
    targets = bench
}
criterion_main!(benches);
