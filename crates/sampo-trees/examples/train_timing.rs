//! CPU time of the training benchmark's fits (`benches/train.rs`: 10k rows; the paper preset on
//! 2 and 12 features, LightGBM's defaults on 12), the figure to set beside
//! `python3 scripts/lightgbm_train_timing.py 1` (which prints LightGBM's process CPU time too).
//! CPU time, unlike wall-clock time, barely moves when other processes share the machine.
//!
//! Run: `RAYON_NUM_THREADS=1 cargo run --release -p sampo-trees --example train_timing [repeats]`
//! (Linux: the CPU time is read from `/proc/self/task/*/schedstat`).

use std::time::Instant;

#[path = "../benches/common/train_data.rs"]
mod train_data;

/// Nanoseconds all threads of this process have run on a CPU, if the kernel says.
fn cpu_ns() -> Option<u64> {
    let mut total = 0;
    for task in std::fs::read_dir("/proc/self/task").ok()? {
        let stat = std::fs::read_to_string(task.ok()?.path().join("schedstat")).ok()?;
        total += stat.split_whitespace().next()?.parse::<u64>().ok()?;
    }
    Some(total)
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let repeats: usize = std::env::args()
        .nth(1)
        .map(|a| a.parse().expect("repeats: a positive integer"))
        .unwrap_or(7)
        .max(1);
    for (name, params, num_features) in train_data::cases() {
        let data = train_data::dataset(num_features);
        let (mut wall, mut cpu) = (Vec::new(), Vec::new());
        for _ in 0..repeats {
            let (start, start_cpu) = (Instant::now(), cpu_ns());
            let model = params.fit(&data).expect("fit");
            wall.push(start.elapsed().as_secs_f64());
            if let (Some(a), Some(b)) = (start_cpu, cpu_ns()) {
                cpu.push(b.saturating_sub(a) as f64 * 1e-9);
            }
            std::hint::black_box(model);
        }
        let cpu = if cpu.len() == repeats {
            format!("CPU {:.1} ms", median(cpu) * 1e3)
        } else {
            "CPU time unavailable".to_string()
        };
        println!(
            "fit_10k_rows/{name}: sampo-trees {:.1} ms, {cpu} (median of {repeats})",
            median(wall) * 1e3
        );
    }
}
