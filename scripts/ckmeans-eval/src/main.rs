//! Compares `ckmeans` with sampo-core's `KMeans1d` (compiled from its source file, so this
//! crate does not depend on sampo-core's other modules).
// As in sampo-core, whose kmeans.rs this compiles.
#![allow(clippy::needless_range_loop)]

#[allow(dead_code)]
#[path = "../../../crates/sampo-core/src/compensation/error.rs"]
pub mod error;
#[path = "../../../crates/sampo-core/src/compensation/kmeans_exhaustive.rs"]
mod exhaustive;
#[allow(dead_code)]
#[path = "../../../crates/sampo-core/src/compensation/kmeans.rs"]
mod kmeans;
use exhaustive::brute_force;
/// The module path `kmeans.rs` imports from.
mod compensation {
    pub use crate::error;
}

use kmeans::KMeans1d;
use std::time::Instant;

/// SplitMix64, for seeded data without a rand dependency.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
}

fn ss(clusters: &[Vec<f64>]) -> f64 {
    clusters
        .iter()
        .map(|c| {
            let m = c.iter().sum::<f64>() / c.len() as f64;
            c.iter().map(|x| (x - m).powi(2)).sum::<f64>()
        })
        .sum()
}

fn main() {
    let mut rng = Rng(0x0063_6b6d_6561_6e73);
    let (mut trials, mut ck_exact, mut ours_exact, mut ck_err) = (0, 0, 0, 0);
    for t in 0..2000 {
        let n = 1 + (rng.next() * 8.0) as usize;
        let k = 1 + (rng.next() * n.min(4) as f64) as usize;
        let values: Vec<f64> = (0..n)
            .map(|_| {
                if t % 2 == 0 {
                    rng.next() * 10.0 - 5.0
                } else {
                    (rng.next() * 4.0).floor()
                }
            })
            .collect();
        let mut distinct = values.clone();
        distinct.sort_by(f64::total_cmp);
        distinct.dedup();
        if distinct.len() < k {
            continue;
        }
        trials += 1;
        let exact = brute_force(&values, k);
        let tol = 1e-9 * (1.0 + exact);
        match ckmeans::ckmeans(&values, k as u8) {
            Ok(c) if (ss(&c) - exact).abs() <= tol => ck_exact += 1,
            Ok(_) => {}
            Err(_) => ck_err += 1,
        }
        if (KMeans1d::fit(&values, k).unwrap().within_ss() - exact).abs() <= tol {
            ours_exact += 1;
        }
    }
    println!("exactness vs exhaustive search ({trials} random inputs, n <= 8, k <= 4):");
    println!(
        "  ckmeans optimal on {ck_exact}, errors on {ck_err}; KMeans1d optimal on {ours_exact}"
    );
    let wide = [-94_906_266.0, 0.0, 0.0, 1.0];
    let ck = ckmeans::ckmeans(&wide, 3).unwrap();
    println!(
        "  {wide:?}, k = 3 (optimum 0: {{-94906266}}, {{0, 0}}, {{1}}): ckmeans {}, KMeans1d {}",
        ss(&ck),
        KMeans1d::fit(&wide, 3).unwrap().within_ss()
    );
    println!("speed, k = 20 (best of 5 runs, ms):");
    println!("  n        distinct  ckmeans  KMeans1d  same SS");
    for (n, quantised) in [(10_000, false), (100_000, false), (100_000, true)] {
        let values: Vec<f64> = (0..n)
            .map(|_| {
                let v = 40.0 + 20.0 * rng.next();
                if quantised {
                    (v * 10.0).round() / 10.0
                } else {
                    v
                }
            })
            .collect();
        let time = |f: &dyn Fn() -> f64| {
            let mut best = f64::INFINITY;
            let mut out = 0.0;
            for _ in 0..5 {
                let start = Instant::now();
                out = f();
                best = best.min(start.elapsed().as_secs_f64() * 1e3);
            }
            (best, out)
        };
        let (t_ck, ss_ck) = time(&|| ss(&ckmeans::ckmeans(&values, 20).unwrap()));
        let (t_ours, ss_ours) = time(&|| KMeans1d::fit(&values, 20).unwrap().within_ss());
        let mut d = values.clone();
        d.sort_by(f64::total_cmp);
        d.dedup();
        println!(
            "  {n:<8} {:<9} {t_ck:<8.2} {t_ours:<9.2} {}",
            d.len(),
            (ss_ck - ss_ours).abs() <= 1e-9 * ss_ours
        );
    }
}
