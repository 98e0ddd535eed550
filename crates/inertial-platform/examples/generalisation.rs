//! The generalisation table of the README (issue 10 item 3): the EM-MPC on a model identified
//! at (8 deg, 4.8 Hz) alone, at (5, 3.2), two conditions off the collect grid and with the
//! friction +50 % from half the run; no compensation, the paper's, ours, and the grid-trained
//! model. Everything from scratch (collect, identify, fit, control), 3 seeds, noise on, mean
//! |theta| over (5, 14] s:
//!
//! `cargo run --release -p inertial-platform --example generalisation [-- --quick] [-- --json FILE]
//! [-- --at A:F,A:F] [-- --unguarded] [-- --compensation-p-change X] [-- --other-plant]
//! [-- --residual LEAVES:RATE]` (`--at`: these conditions instead of the default tests;
//! `--unguarded`: our compensation without its guard; `--compensation-p-change`: the EM-MPC's
//! weight on the PWM change while our correction applies; `--other-plant`: the plant of
//! `tests/any_plant.rs`, 2/3 of the inertia, a 1.5 times stiffer cable, twice the cogging, with
//! the default plant's PID gains for the handover; `--residual`: the leaves and the learning
//! rate of both models' residual trees instead of identify's defaults, e.g. `31:0.1`, the
//! earlier default)
//!
//! (`scripts/generalisation_table.sh` runs it and keeps the output.)

use inertial_platform::experiments::generalisation::{
    GeneralisationSettings, GeneralisationTest, generalisation, markdown_table,
};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let quick = args.iter().any(|a| a == "--quick");
    let json = args
        .iter()
        .position(|a| a == "--json")
        .and_then(|i| args.get(i + 1));
    let mut settings = if quick {
        GeneralisationSettings::quick()
    } else {
        GeneralisationSettings::default()
    };
    if args.iter().any(|a| a == "--unguarded") {
        settings.em_mpc.compensation.guard = false;
    }
    if args.iter().any(|a| a == "--other-plant") {
        let d = settings.plant;
        settings.plant.inertia = d.inertia * 2.0 / 3.0;
        settings.plant.cable_stiffness = d.cable_stiffness * 1.5;
        settings.plant.cogging_torque = d.cogging_torque * 2.0;
    }
    if let Some(w) = args
        .iter()
        .position(|a| a == "--compensation-p-change")
        .and_then(|i| args.get(i + 1))
    {
        settings.em_mpc.compensation.p_change = Some(w.parse()?);
    }
    if let Some(list) = args
        .iter()
        .position(|a| a == "--at")
        .and_then(|i| args.get(i + 1))
    {
        settings.tests = list
            .split(',')
            .map(|c| {
                let (a, f) = c.split_once(':').ok_or("--at takes A:F[,A:F...]")?;
                Ok(GeneralisationTest::at(a.parse()?, f.parse()?))
            })
            .collect::<Result<_, Box<dyn std::error::Error>>>()?;
    }
    if let Some(residual) = args
        .iter()
        .position(|a| a == "--residual")
        .and_then(|i| args.get(i + 1))
    {
        let (leaves, rate) = residual
            .split_once(':')
            .ok_or("--residual takes LEAVES:RATE")?;
        settings.identify.residual.num_leaves = leaves.parse()?;
        settings.identify.residual.learning_rate = rate.parse()?;
    }
    let started = std::time::Instant::now();
    let report = generalisation(&settings, &|stage| {
        eprintln!("[{:>6.1} s] {stage}", started.elapsed().as_secs_f64());
    })?;
    print!("{}", markdown_table(&report.rows));
    if let Some(path) = json {
        std::fs::write(path, serde_json::to_string_pretty(&report.rows)?)?;
        eprintln!("wrote {path}");
    }
    Ok(())
}
