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

use inertial_platform::control::{CompensationKind, EmMpcSettings, StepRecord};
use inertial_platform::experiments::collect::collect;
use inertial_platform::experiments::generalisation::{
    GeneralisationSettings, GeneralisationTest, run_seed,
};
use inertial_platform::identify::{LoadedDataset, identify};
use rayon::prelude::*;

fn variant(base: EmMpcSettings, name: &str) -> Result<EmMpcSettings, Box<dyn std::error::Error>> {
    let mut em = base;
    let mut parts = name.split('@');
    let name = parts.next().unwrap_or_default();
    for option in parts {
        let (key, value) = option.split_once('=').ok_or("options are @KEY=VALUE")?;
        match key {
            "pc" => em.p_change = value.parse()?,
            "cpc" => em.compensation.p_change = Some(value.parse()?),
            "rl" if value == "none" => em.rate_limit = None,
            "rl" => em.rate_limit = Some(value.parse()?),
            "n" => em.horizon = value.parse()?,
            "ms" => em.samples = value.parse()?,
            other => return Err(format!("unknown option @{other}").into()),
        }
    }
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

/// The PWM and the angle over the scored window `(5 s, end]` of a run at `frequency_hz`: the
/// PWM range, the share of steps within 1 of a bound, the RMS change per step, and the
/// components at the vibration frequency (amplitude, phase relative to the base angle's, deg)
/// of the PWM's excursion from neutral and of the angle.
fn pwm_and_phases(trajectory: &[StepRecord], frequency_hz: f64) -> String {
    let rows: Vec<&StepRecord> = trajectory.iter().filter(|r| r.t_s > 5.0).collect();
    let n = rows.len().max(1) as f64;
    let (lo, hi) = rows
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), r| {
            (l.min(r.u), h.max(r.u))
        });
    let near = rows.iter().filter(|r| (r.u - 50.0).abs() >= 9.0).count() as f64 / n;
    let du = rows
        .windows(2)
        .map(|w| (w[1].u - w[0].u).powi(2))
        .sum::<f64>()
        / n;
    let component = |signal: &dyn Fn(&StepRecord) -> f64| {
        let w = 2.0 * std::f64::consts::PI * frequency_hz;
        let (c, s) = rows.iter().fold((0.0, 0.0), |(c, s), r| {
            let x = signal(r);
            (c + x * (w * r.t_s).cos(), s + x * (w * r.t_s).sin())
        });
        let (c, s) = (2.0 * c / n, 2.0 * s / n);
        (c.hypot(s), s.atan2(c).to_degrees())
    };
    let base = component(&|r| r.theta_base_deg.unwrap_or(f64::NAN));
    let relative = |(amplitude, phase): (f64, f64)| {
        let d = (phase - base.1 + 540.0).rem_euclid(360.0) - 180.0;
        format!("{amplitude:.3}@{d:+.1}")
    };
    format!(
        "pwm [{lo:.2}, {hi:.2}] near-bound {near:.3} rms-change {:.2}; at f: pwm {} theta {}",
        du.sqrt(),
        relative(component(&|r| r.u - 50.0)),
        relative(component(&|r| r.theta_deg.unwrap_or(f64::NAN))),
    )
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
                .map(|&seed| run_seed(&settings, &model, None, test, kind, seed, true))
                .collect::<Result<Vec<_>, _>>()?;
            let angle = |r: &(inertial_platform::experiments::SimulateResult, _)| {
                r.0.run.metrics.mean_abs_angle_deg.unwrap_or(f64::NAN)
            };
            let mean = runs.iter().map(angle).sum::<f64>() / runs.len() as f64;
            println!("{} {name}: {mean:.4}", test.label);
            let frequency = test.condition.frequency_hz;
            for r in &runs {
                let pwm = pwm_and_phases(&r.0.run.trajectory, frequency);
                let Some(a) =
                    r.1.dynamics()
                        .adaptive()
                        .filter(|_| kind != CompensationKind::None)
                else {
                    println!("   {:.4} {pwm}", angle(r));
                    continue;
                };
                let theta: Vec<String> = a.parameters().iter().map(|t| format!("{t:.3}")).collect();
                println!(
                    "   {:.4} {pwm}; trial {:?} {:?} theta [{}] gain {:.3} explained {:.3}",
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
