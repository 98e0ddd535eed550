//! Diagnostics of our adaptive compensation (README, vibration compensation and
//! generalisation): the EM-MPC on the model identified at (8, 4.8) alone (the generalisation
//! experiment's main model, from scratch), at the given conditions, seeds 1-3, for each
//! variant of the compensation; per seed the mean |theta|, the trial's record and phase, the
//! estimate, its validated gain and the share of the one-step error energy it explains.
//!
//! `cargo run --release -p inertial-platform --example compensation_variants -- 11:5.6 5:3.2
//! [--variants none,unguarded,guarded,no-pwm,no-base,bias,forgetting=0.998]`
//!
//! Variants: `none` (no compensation), `guarded` (the default), `unguarded` (no gain, no
//! trial); `no-pwm`, `no-base`, `bias` and `forgetting=X` are unguarded with those features or
//! that forgetting factor.

use inertial_platform::control::{CompensationKind, EmMpcSettings};
use inertial_platform::experiments::collect::collect;
use inertial_platform::experiments::generalisation::{
    GeneralisationSettings, GeneralisationTest, run_seed,
};
use inertial_platform::identify::{LoadedDataset, identify};
use rayon::prelude::*;

fn variant(base: EmMpcSettings, name: &str) -> Result<EmMpcSettings, Box<dyn std::error::Error>> {
    let mut em = base;
    let c = &mut em.compensation;
    c.kind = CompensationKind::Adaptive;
    c.guard = false;
    match name {
        "none" => c.kind = CompensationKind::None,
        "guarded" => c.guard = true,
        "unguarded" => {}
        "no-pwm" => c.features.pwm = false,
        "no-base" => c.features.base = false,
        "bias" => (c.features.pwm, c.features.base) = (false, false),
        other => match other.strip_prefix("forgetting=") {
            Some(x) => c.forgetting = x.parse()?,
            None => return Err(format!("unknown variant {other}").into()),
        },
    }
    Ok(em)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let variants = args
        .iter()
        .position(|a| a == "--variants")
        .and_then(|i| args.get(i + 1))
        .map_or("none,unguarded,guarded", String::as_str);
    let mut tests = Vec::new();
    for a in args.iter().filter(|a| a.contains(':')) {
        let (amp, f) = a.split_once(':').ok_or("conditions are A:F")?;
        tests.push(GeneralisationTest::at(amp.parse()?, f.parse()?));
    }
    let g = GeneralisationSettings::default();
    let main = LoadedDataset::from_dataset(&collect(&g.main, &|| {})?);
    let model = identify(std::slice::from_ref(&main), &g.identify)?.model;
    for test in &tests {
        for name in variants.split(',') {
            let settings = GeneralisationSettings {
                em_mpc: variant(g.em_mpc, name)?,
                ..g.clone()
            };
            let kind = settings.em_mpc.compensation.kind;
            let runs = g
                .seeds
                .par_iter()
                .map(|&seed| run_seed(&settings, &model, None, test, kind, seed, false))
                .collect::<Result<Vec<_>, _>>()?;
            let angle = |r: &(inertial_platform::experiments::SimulateResult, _)| {
                r.0.run.metrics.mean_abs_angle_deg.unwrap_or(f64::NAN)
            };
            let mean = runs.iter().map(angle).sum::<f64>() / runs.len() as f64;
            println!("{} {name}: {mean:.4}", test.label);
            for r in &runs {
                let Some(a) =
                    r.1.dynamics()
                        .adaptive()
                        .filter(|_| kind != CompensationKind::None)
                else {
                    println!("   {:.4}", angle(r));
                    continue;
                };
                let theta: Vec<String> = a.parameters().iter().map(|t| format!("{t:.3}")).collect();
                println!(
                    "   {:.4} trial {:?} {:?} theta [{}] gain {:.3} explained {:.3}",
                    angle(r),
                    a.trial().map(|t| t.record()),
                    a.trial().map(|t| t.phase()),
                    theta.join(", "),
                    a.gain(),
                    a.explained()
                );
            }
        }
    }
    Ok(())
}
