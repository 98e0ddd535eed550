//! Simulated seconds per second of CPU time (process user+system time, so a loaded machine
//! does not distort it as much as wall-clock time): `cargo run --release --example throughput`.

use inertial_platform::plant::{NoiseSettings, Plant, PlantParams, Simulator, VibrationCondition};

fn cpu_seconds() -> f64 {
    // /proc/self/stat fields 14 and 15: utime and stime in clock ticks (100 Hz on Linux).
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let after_name = stat.rsplit_once(')').map(|(_, rest)| rest).unwrap_or("");
    let fields: Vec<&str> = after_name.split_whitespace().collect();
    let ticks = |i: usize| {
        fields
            .get(i)
            .and_then(|f| f.parse::<f64>().ok())
            .unwrap_or(f64::NAN)
    };
    (ticks(11) + ticks(12)) / 100.0
}

fn main() -> Result<(), inertial_platform::Error> {
    let runs = 40;
    let condition = VibrationCondition::new(8.0, 4.8);
    let mut sim = Simulator::new(PlantParams::default(), condition, NoiseSettings::ON, 1)?;
    let (cpu0, wall0) = (cpu_seconds(), std::time::Instant::now());
    let mut acc = 0.0;
    for seed in 0..runs {
        sim.reset(seed);
        for k in 0..700 {
            acc += sim.step(50.0 + 5.0 * ((k % 50) as f64 / 50.0 - 0.5))?.y_p;
        }
    }
    let (cpu, wall) = (cpu_seconds() - cpu0, wall0.elapsed().as_secs_f64());
    let simulated = runs as f64 * 14.0;
    println!(
        "{simulated} simulated s: {:.0} per CPU second, {:.0} per wall-clock second (checksum {acc:.3})",
        simulated / cpu,
        simulated / wall
    );
    Ok(())
}
