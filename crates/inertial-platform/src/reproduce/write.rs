//! Writing the report directory: `report.md`, a self-contained `report.html` (inline SVG),
//! the figures as SVG and PNG, `results.json`, `jobs.json` and the CSVs behind every figure
//! and table. Everything is written into a directory the caller renames into place.

use std::fmt::Write as _;
use std::path::Path;

use super::error::ReproduceResult;
use super::jobs::{
    ControllerChoice, Experiment, Job, JobOutput, ModelSource, PlantChange, RowSpec,
};
use super::results::{Results, RowSummary};
use super::settings::{FaultSection, PAPER_CONDITION, ReproduceSettings};
use super::shard::{JOBS_FILE, JobsFile};
use crate::control::{CompensationKind, EmMpcPreset, EmMpcSettings};
use crate::experiments::{Condition, faults};
use crate::identify::Formulation;
use crate::report::plot::{Figure, Line, Panel, stage_figure};
use crate::report::{OutputDir, Staged};

/// The paper's numbers (Section 4.1-4.2).
pub mod paper {
    /// Mean |theta| with the PID at (8, 4.8), deg.
    pub const PID_DEG: f64 = 0.6907;
    /// Mean |theta| with the data-driven MPC at (8, 4.8), deg.
    pub const MPC_DEG: f64 = 0.0155;
    /// Optimisation time per step with M_I = 5, M_s = 50, s.
    pub const OPTIMISATION_S: f64 = 0.01;
    /// Mean squared error of the identification (units not given).
    pub const IDENTIFICATION_MSE: f64 = 3.85e-5;
}

/// The report file names.
pub const REPORT_MD: &str = "report.md";
/// The self-contained HTML report.
pub const REPORT_HTML: &str = "report.html";
/// The rows of the results.
pub const RESULTS_JSON: &str = "results.json";
/// The rows of the fault section (`experiments::FaultRow`), apart from `results.json`.
pub const FAULTS_JSON: &str = "faults.json";

/// A piece of the report, rendered both as Markdown and as HTML.
enum Block {
    Heading(u8, String),
    Text(String),
    Code(String),
    Table(Vec<String>, Vec<Vec<String>>),
    Figure {
        stem: String,
        caption: String,
        svg: String,
    },
}

fn f4(x: Option<f64>) -> String {
    x.map_or("-".to_owned(), |v| format!("{v:.4}"))
}

fn f1(x: Option<f64>) -> String {
    x.map_or("-".to_owned(), |v| format!("{v:.1}"))
}

fn cond(c: Condition) -> String {
    format!("({}, {})", c.amplitude_deg, c.frequency_hz)
}

fn csv_opt(x: Option<f64>) -> String {
    x.map_or(String::new(), |v| v.to_string())
}

/// Writes the report of the merged `file` into `dir` (an empty directory); returns the
/// headline table (Markdown) for the terminal.
///
/// # Errors
/// A failed write or plot.
pub fn write_report(dir: &Path, file: &JobsFile) -> ReproduceResult<String> {
    let settings = &file.settings;
    let outputs: Vec<(Job, JobOutput)> = file
        .jobs
        .iter()
        .map(|e| (e.job, e.output.clone()))
        .collect();
    let results = Results::new(settings, &outputs);
    let out = OutputDir::prepare(dir)?;
    let mut staged = Staged::default();
    let stage_text = |staged: &mut Staged, name: &str, text: &str| -> ReproduceResult<()> {
        let temp = out.write_temp(name, |w| w.write_all(text.as_bytes()))?;
        staged.push(temp, name);
        Ok(())
    };
    stage_text(&mut staged, JOBS_FILE, &file.to_json())?;
    let rows: Vec<_> = results.rows.iter().map(|r| &r.row).collect();
    stage_text(
        &mut staged,
        RESULTS_JSON,
        &(serde_json::to_string_pretty(&rows).unwrap_or_default() + "\n"),
    )?;
    for (name, text) in csvs(&results) {
        stage_text(&mut staged, &name, &text)?;
    }
    if settings.faults.is_some() {
        stage_text(
            &mut staged,
            FAULTS_JSON,
            &(serde_json::to_string_pretty(&results.faults).unwrap_or_default() + "\n"),
        )?;
        let mut csv = String::from(faults::CSV_HEADER);
        csv.push('\n');
        for row in &results.faults {
            csv.push_str(&faults::csv_row(row));
            csv.push('\n');
        }
        stage_text(&mut staged, "faults.csv", &csv)?;
    }
    let mut blocks = Vec::new();
    let headline = headline(&results);
    blocks.extend(intro(settings));
    blocks.push(Block::Heading(2, "The paper's numbers and ours".to_owned()));
    blocks.push(headline_table(&headline));
    let figures = figures(settings, &results);
    let mut svgs = Vec::new();
    for (stem, figure) in &figures {
        svgs.push(stage_figure(&out, &mut staged, stem, figure)?);
    }
    blocks.extend(sections(settings, &results, &figures, svgs));
    stage_text(&mut staged, REPORT_MD, &markdown(&blocks))?;
    stage_text(&mut staged, REPORT_HTML, &html(&blocks))?;
    out.commit_all(staged)?;
    let Block::Table(header, body) = headline_table(&headline) else {
        return Ok(String::new());
    };
    Ok(markdown(&[Block::Table(header, body)]))
}

/// (quantity, paper, ours, explanation) of the headline table.
type Headline = Vec<(String, String, String, String)>;

/// The settings a preset row is run with, as the headline table explains them (taken from the
/// preset itself, so the text follows the preset).
fn preset_text(settings: &EmMpcSettings) -> String {
    let rate = settings.rate_limit.map_or("no rate limit".to_owned(), |r| {
        format!("a rate limit of {r} PWM per step")
    });
    format!(
        "N {}, M_I {}, M_s {}, {rate}, P {} on (u - 50)^2, {} on the squared PWM change",
        settings.horizon,
        settings.iterations,
        settings.samples,
        settings.p_level,
        settings.p_change
    )
}

fn ratio_text(ours: f64, paper: f64) -> String {
    let r = ours / paper;
    if r >= 1.0 {
        format!("ours is {r:.2}x the paper's")
    } else {
        format!("ours is {:.2}x smaller than the paper's", 1.0 / r)
    }
}

fn headline(results: &Results) -> Headline {
    let hybrid = Formulation::Hybrid;
    let at_paper = |controller| RowSpec {
        experiment: Experiment::Control,
        condition: PAPER_CONDITION,
        plant: PlantChange::None,
        controller,
    };
    let value = |spec: RowSpec| results.row(&spec).and_then(|r| r.row.mean_abs_angle_deg);
    let pid = value(at_paper(ControllerChoice::Pid));
    let tuned_spec = at_paper(ControllerChoice::em_mpc(
        hybrid,
        EmMpcPreset::Tuned,
        ModelSource::Grid,
    ));
    let tuned = results.row(&tuned_spec);
    let paper_spec = at_paper(ControllerChoice::em_mpc(
        hybrid,
        EmMpcPreset::Paper,
        ModelSource::Grid,
    ));
    let paper_row = results.row(&paper_spec);
    let gains = results
        .tuned
        .iter()
        .find(|(c, _)| *c == PAPER_CONDITION)
        .map(|(_, t)| t.gains);
    let mut rows = Headline::new();
    let with_ratio = |ours: Option<f64>, paper: f64| {
        ours.map_or("not measured".to_owned(), |o| ratio_text(o, paper))
    };
    rows.push((
        "PID, mean abs theta at (8 deg, 4.8 Hz), deg".to_owned(),
        format!("{}", paper::PID_DEG),
        f4(pid),
        format!(
            "{}. Our plant is a simulation (the reference model of docs/plant.md), not the authors' platform, and our PID is tune-pid's best for it ({}), which drives Ki to about 0 and Kp to the edge of saturation; the paper's gains are not given.",
            with_ratio(pid, paper::PID_DEG),
            gains.map_or("no gains accepted: the defaults".to_owned(), |g| format!(
                "Kp {:.3}, Ki {:.4}, Kd {:.3}",
                g.kp, g.ki, g.kd
            ))
        ),
    ));
    let tuned_value = tuned.and_then(|r| r.row.mean_abs_angle_deg);
    rows.push((
        "EM-MPC, mean abs theta at (8, 4.8), deg".to_owned(),
        format!("{}", paper::MPC_DEG),
        f4(tuned_value),
        format!(
            "{} (tuned preset, hybrid model: {}). The model is phase-aware: it sees the base gyro's rate and angle and their forecast, which v(k+1) = f(v(k), u(k)) cannot; the controller acts on the gyro-integrated angle (mean abs {} deg here), which drifts from the true one by the gyro's residual bias and scale error.",
            with_ratio(tuned_value, paper::MPC_DEG),
            preset_text(&EmMpcSettings::preset(EmMpcPreset::Tuned)),
            f4(tuned.map(|r| r.row.mean_abs_angle_gyro_deg))
        ),
    ));
    let paper_value = paper_row.and_then(|r| r.row.mean_abs_angle_deg);
    rows.push((
        "EM-MPC with the paper's settings (M_s 50, P 0.2 on (u - 50)^2), deg".to_owned(),
        format!("{}", paper::MPC_DEG),
        f4(paper_value),
        format!(
            "{}. With P = 0.2 on (u - 50)^2 beside Q = 10 on theta^2, a PWM 5 away from 50 costs 5 while an angle of 0.05 deg costs 0.025: on this plant the optimum the paper's weights define lies near PWM 50, so the preset cannot reach the angles the tuned one does.",
            with_ratio(paper_value, paper::MPC_DEG)
        ),
    ));
    let time_s = paper_row
        .and_then(|r| r.optimisation_us)
        .map(|us| us * 1e-6);
    rows.push((
        "optimisation time per step, M_I 5, M_s 50, s".to_owned(),
        format!("{}", paper::OPTIMISATION_S),
        time_s.map_or("timing off".to_owned(), |t| format!("{t:.2e}")),
        format!(
            "{}: the paper's figure is for the authors' Intel i5 PC and implementation; ours is compiled Rust with one batched model call per horizon step, measured as wall clock on a shared 2-core machine (tuned preset, M_s {}: {} s).",
            with_ratio(time_s, paper::OPTIMISATION_S),
            EmMpcSettings::preset(EmMpcPreset::Tuned).samples,
            tuned
                .and_then(|r| r.optimisation_us)
                .map_or("-".to_owned(), |us| format!("{:.2e}", us * 1e-6))
        ),
    ));
    if let Some(&condition) = results
        .rows
        .iter()
        .find(|r| r.spec.experiment == Experiment::Generalisation)
        .map(|r| &r.spec.condition)
    {
        let value = |controller| {
            f4(results
                .row(&RowSpec {
                    experiment: Experiment::Generalisation,
                    condition,
                    plant: PlantChange::None,
                    controller,
                })
                .and_then(|r| r.row.mean_abs_angle_deg))
        };
        let main =
            ControllerChoice::em_mpc(hybrid, EmMpcPreset::Tuned, ModelSource::PaperCondition);
        rows.push((
            format!("generalisation: model of (8, 4.8) alone at {}, deg", cond(condition)),
            "qualitative (Fig. 6: closer to 0 with compensation)".to_owned(),
            format!(
                "none {}, paper's {}, ours {}; grid-trained {}",
                value(main),
                value(main.compensated(CompensationKind::Paper)),
                value(main.compensated(CompensationKind::Adaptive)),
                value(ControllerChoice::em_mpc(hybrid, EmMpcPreset::Tuned, ModelSource::Grid))
            ),
            "The paper shows trajectories, no number; the tuned EM-MPC on the main model with each compensation, against the model trained on the whole grid (what compensation could reach at best).".to_owned(),
        ));
    }
    let identified = results
        .identified
        .iter()
        .find(|(f, m, _)| (*f, *m) == (hybrid, ModelSource::Grid));
    let mse = identified.map(|(_, _, i)| i.held_out.one_step_rate_dps.powi(2));
    let persistence = identified.map(|(_, _, i)| i.persistence.one_step_rate_dps.powi(2));
    rows.push((
        "identification, one-step mean squared error".to_owned(),
        format!("{:e}", paper::IDENTIFICATION_MSE),
        mse.map_or("-".to_owned(), |m| format!("{m:.3e} (deg/s)^2")),
        format!(
            "Not comparable as a number: the paper gives neither the units nor the data; ours is the held-out one-step rate error of the hybrid model on the simulated gyro (noise included), against {} for persistence on the same runs.",
            persistence.map_or("-".to_owned(), |p| format!("{p:.3e}"))
        ),
    ));
    rows
}

fn headline_table(rows: &Headline) -> Block {
    Block::Table(
        vec![
            "quantity".to_owned(),
            "paper".to_owned(),
            "ours".to_owned(),
            "why they differ".to_owned(),
        ],
        rows.iter()
            .map(|(a, b, c, d)| vec![a.clone(), b.clone(), c.clone(), d.clone()])
            .collect(),
    )
}

fn intro(settings: &ReproduceSettings) -> Vec<Block> {
    vec![
        Block::Heading(
            1,
            "Reproduction of Zhao, Yang and Li (Electronics 2024, 13, 4945) on the simulated platform".to_owned(),
        ),
        Block::Text(format!(
            "Everything below was computed from scratch by `inertial-platform reproduce` (version {}): data collection with the PID and a seeded excitation, identification, a PID search per condition, and closed-loop runs of {} s with seeds {:?} (noise on, mean |theta| over (5, 14] s clipped to the run). Every figure has its CSV beside it; `results.json` holds one object per row, `jobs.json` every job's output. {}",
            env!("CARGO_PKG_VERSION"),
            settings.duration_s,
            settings.seeds,
            if settings.timing {
                "The step times are wall clock; every other number is bit-identical for any thread count."
            } else {
                "Timing was off (no wall-clock figure), so the whole directory is bit-identical for any thread count."
            }
        )),
    ]
}

fn zoom_window(duration_s: f64) -> (f64, f64) {
    if duration_s >= 11.0 {
        (10.0, 11.0)
    } else {
        ((duration_s - 1.0).max(0.0), duration_s)
    }
}

fn trajectory_lines(
    rows: &[&RowSummary],
    value: impl Fn(&super::jobs::TrajectoryPoint) -> Option<f64>,
) -> Vec<Line> {
    rows.iter()
        .filter_map(|r| {
            let t = r.trajectory.as_ref()?;
            Some(Line {
                name: r.spec.controller.label(),
                points: t
                    .trajectory
                    .iter()
                    .filter_map(|p| value(p).map(|v| (p.t_s, v)))
                    .collect(),
            })
        })
        .collect()
}

fn time_panel(y: &str, lines: Vec<Line>, x_range: Option<(f64, f64)>) -> Panel {
    Panel {
        x_label: "t (s)".to_owned(),
        y_label: y.to_owned(),
        lines,
        x_range,
        y_range: None,
    }
}

/// The figures, by file stem.
fn figures(settings: &ReproduceSettings, results: &Results) -> Vec<(String, Figure)> {
    let mut figures = Vec::new();
    let size = (1000, 900);
    // Fig. 3: identification.
    let trace = results
        .identified
        .iter()
        .find(|(f, m, _)| (*f, *m) == (Formulation::Hybrid, ModelSource::Grid))
        .map(|(_, _, i)| i.trace.clone())
        .unwrap_or_default();
    let line = |name: &str, f: &dyn Fn(&super::jobs::TracePoint) -> f64| Line {
        name: name.to_owned(),
        points: trace.iter().map(|p| (p.t_s, f(p))).collect(),
    };
    figures.push((
        "fig3_identification".to_owned(),
        Figure {
            title: "Fig. 3: identification, hybrid model, held-out run at (8, 4.8)".to_owned(),
            panels: vec![
                time_panel("PWM", vec![line("PWM", &|p| p.pwm)], None),
                time_panel(
                    "platform rate (deg/s)",
                    vec![
                        line("measured", &|p| p.measured_dps),
                        line("predicted one step ahead", &|p| p.predicted_dps),
                    ],
                    None,
                ),
                time_panel(
                    "error (deg/s)",
                    vec![line("predicted - measured", &|p| {
                        p.predicted_dps - p.measured_dps
                    })],
                    None,
                ),
            ],
            size,
        },
    ));
    // Fig. 4: PID vs EM-MPC at the paper's condition.
    let control: Vec<&RowSummary> = results
        .rows
        .iter()
        .filter(|r| {
            r.spec.experiment == Experiment::Control
                && r.spec.condition == PAPER_CONDITION
                && r.trajectory.is_some()
        })
        .collect();
    let zoom = Some(zoom_window(settings.duration_s));
    figures.push((
        "fig4_control".to_owned(),
        Figure {
            title: "Fig. 4: PID vs EM-MPC at (8 deg, 4.8 Hz), seed ".to_owned()
                + &settings.seeds[0].to_string(),
            panels: vec![
                time_panel(
                    "platform angle (deg)",
                    trajectory_lines(&control, |p| p.theta_deg),
                    None,
                ),
                time_panel("PWM", trajectory_lines(&control, |p| Some(p.pwm)), None),
                time_panel(
                    "angle, 1 s zoom (deg)",
                    trajectory_lines(&control, |p| p.theta_deg),
                    zoom,
                ),
                time_panel(
                    "PWM, 1 s zoom",
                    trajectory_lines(&control, |p| Some(p.pwm)),
                    zoom,
                ),
            ],
            size: (1000, 1200),
        },
    ));
    // Fig. 5: learning curves.
    let mut panels = Vec::new();
    for (parameter, label) in [
        ("samples", "sample number M_s"),
        ("elites", "elite number"),
        ("phi", "phi"),
    ] {
        let lines = results
            .curves
            .iter()
            .filter(|(s, _)| s.parameter() == parameter)
            .map(|(s, c)| Line {
                name: format!("{label} = {}", s.value()),
                points: c
                    .mean_cost
                    .iter()
                    .enumerate()
                    .map(|(i, &v)| ((i + 1) as f64, v))
                    .collect(),
            })
            .collect();
        panels.push(Panel {
            x_label: "EM iteration".to_owned(),
            y_label: "mean sample cost".to_owned(),
            lines,
            x_range: None,
            y_range: None,
        });
    }
    figures.push((
        "fig5_learning_curves".to_owned(),
        Figure {
            title: "Fig. 5: learning curves (cold start mu 50, Sigma 50), mean over situations"
                .to_owned(),
            panels,
            size,
        },
    ));
    // Fig. 6: generalisation.
    if let Some(&condition) = settings.generalisation.first() {
        let rows: Vec<&RowSummary> = results
            .rows
            .iter()
            .filter(|r| {
                r.spec.experiment == Experiment::Generalisation
                    && r.spec.condition == condition
                    && r.spec.plant == PlantChange::None
                    && r.trajectory.is_some()
            })
            .collect();
        figures.push((
            "fig6_generalisation".to_owned(),
            Figure {
                title: format!(
                    "Fig. 6: generalisation at {}, model of (8, 4.8) alone with and without compensation",
                    cond(condition)
                ),
                panels: vec![
                    time_panel(
                        "platform angle (deg)",
                        trajectory_lines(&rows, |p| p.theta_deg),
                        None,
                    ),
                    time_panel(
                        "angle, 1 s zoom (deg)",
                        trajectory_lines(&rows, |p| p.theta_deg),
                        zoom,
                    ),
                ],
                size: (1000, 700),
            },
        ));
    }
    figures
}

/// The row's condition, with its plant change if any: `(8, 4.8), friction x1.5 from 7 s`.
fn condition_label(spec: &RowSpec) -> String {
    match spec.plant.label() {
        Some(change) => format!("{}, {change}", cond(spec.condition)),
        None => cond(spec.condition),
    }
}

fn row_table(rows: &[&RowSummary]) -> Block {
    Block::Table(
        [
            "controller",
            "(A, f)",
            "mean abs theta",
            "gyro-integrated",
            "per seed",
            "PWM range",
            "MPC steps",
        ]
        .map(str::to_owned)
        .to_vec(),
        rows.iter()
            .map(|r| {
                vec![
                    r.spec.controller.label(),
                    condition_label(&r.spec),
                    f4(r.row.mean_abs_angle_deg),
                    f4(Some(r.row.mean_abs_angle_gyro_deg)),
                    r.per_seed
                        .iter()
                        .map(|v| f4(*v))
                        .collect::<Vec<_>>()
                        .join(" "),
                    format!("[{:.1}, {:.1}]", r.row.pwm_min, r.row.pwm_max),
                    r.mpc_fraction
                        .map_or("-".to_owned(), |f| format!("{:.0} %", 100.0 * f)),
                ]
            })
            .collect(),
    )
}

fn figure_block(
    figures: &[(String, Figure)],
    svgs: &[String],
    stem: &str,
    caption: &str,
) -> Option<Block> {
    let i = figures.iter().position(|(s, _)| s == stem)?;
    Some(Block::Figure {
        stem: stem.to_owned(),
        caption: caption.to_owned(),
        svg: svgs.get(i).cloned().unwrap_or_default(),
    })
}

fn sections(
    settings: &ReproduceSettings,
    results: &Results,
    figures: &[(String, Figure)],
    svgs: Vec<String>,
) -> Vec<Block> {
    let mut b = Vec::new();
    // Identification.
    b.push(Block::Heading(
        2,
        "Identification (Section 4.1, Fig. 3)".to_owned(),
    ));
    b.push(Block::Text(format!(
        "Models identified on the PID data with excitation ({} conditions x {} seeds x {} s; the last seed per condition held out), scored on the held-out runs with a perfect forecast of the base signals; {}-step errors are open loop. CSV: `identification.csv`, `fig3_identification.csv`.",
        settings.collect.conditions.len(),
        settings.collect.seeds.len(),
        settings.collect.duration_s,
        settings.identify.horizon
    )));
    b.push(Block::Table(
        [
            "formulation",
            "data",
            "training rows",
            "1-step rate (deg/s)",
            "1-step angle (deg)",
            "N-step angle (deg)",
            "persistence 1-step rate",
        ]
        .map(str::to_owned)
        .to_vec(),
        results
            .identified
            .iter()
            .map(|(f, m, i)| {
                vec![
                    f.name().to_owned(),
                    m.name().to_owned(),
                    i.training_rows.to_string(),
                    f4(Some(i.held_out.one_step_rate_dps)),
                    format!("{:.2e}", i.held_out.one_step_angle_deg),
                    f4(Some(i.held_out.horizon_angle_deg)),
                    f4(Some(i.persistence.one_step_rate_dps)),
                ]
            })
            .collect(),
    ));
    b.extend(figure_block(
        figures,
        &svgs,
        "fig3_identification",
        "Fig. 3: the PWM of a held-out run at (8, 4.8), the measured platform rate beside the hybrid model's one-step prediction, and the error over time.",
    ));
    // PID search.
    b.push(Block::Heading(
        2,
        "The PID baseline per condition".to_owned(),
    ));
    b.push(Block::Text(format!(
        "tune-pid's search at each condition (seeds {:?}, grid of {} gain sets, then up to {} compass steps); every PID row and every EM-MPC's PID (which runs until the vibration estimate locks) uses these gains. CSV: `pid_tuning.csv`.",
        settings.tune.seeds,
        settings.tune.kp_grid.len() * settings.tune.ki_grid.len() * settings.tune.kd_grid.len(),
        settings.tune.refine_budget
    )));
    b.push(Block::Table(
        [
            "(A, f)",
            "Kp",
            "Ki",
            "Kd",
            "best",
            "default PID",
            "PWM at 50",
        ]
        .map(str::to_owned)
        .to_vec(),
        results
            .tuned
            .iter()
            .map(|(c, t)| {
                vec![
                    cond(*c),
                    format!("{:.3}", t.gains.kp),
                    format!("{:.4}", t.gains.ki),
                    format!("{:.3}", t.gains.kd),
                    f4(t.best_deg),
                    f4(Some(t.default_pid_deg)),
                    f4(Some(t.hold_deg)),
                ]
            })
            .collect(),
    ));
    // Control.
    b.push(Block::Heading(
        2,
        "PID vs EM-MPC (Section 4.2, Fig. 4)".to_owned(),
    ));
    b.push(Block::Text(
        "Mean |theta| in deg (true angle; the controllers see the gyro-integrated one, next column), mean over the seeds. CSV: `rows.csv`, `fig4_control.csv`.".to_owned(),
    ));
    let control: Vec<&RowSummary> = results
        .rows
        .iter()
        .filter(|r| r.spec.experiment != Experiment::Generalisation)
        .collect();
    b.push(row_table(&control));
    b.extend(figure_block(
        figures,
        &svgs,
        "fig4_control",
        "Fig. 4: platform angle and PWM of the tuned PID and the tuned EM-MPC at (8, 4.8), with a zoom on one second.",
    ));
    // Timing.
    b.push(Block::Heading(2, "Optimisation time per step".to_owned()));
    b.push(Block::Text(format!(
        "Wall clock on this machine (median over seeds of each run's mean optimisation time; the controller step time adds the measurement and the PID before the lock), against the paper's {} s. CSV: `timing.csv`.",
        paper::OPTIMISATION_S
    )));
    b.push(Block::Table(
        [
            "controller",
            "(A, f)",
            "optimisation (us)",
            "step median (us)",
            "step p99 (us)",
            "paper (us)",
        ]
        .map(str::to_owned)
        .to_vec(),
        results
            .rows
            .iter()
            .filter(|r| matches!(r.spec.controller, ControllerChoice::EmMpc { .. }))
            .map(|r| {
                vec![
                    r.spec.controller.label(),
                    condition_label(&r.spec),
                    f1(r.optimisation_us),
                    f1(r.row.step_time_us_median),
                    f1(r.row.step_time_us_p99),
                    format!("{}", paper::OPTIMISATION_S * 1e6),
                ]
            })
            .collect(),
    ));
    // Learning curves.
    b.push(Block::Heading(
        2,
        "Learning curves (Section 4.2, Fig. 5)".to_owned(),
    ));
    b.push(Block::Text(format!(
        "Cost per EM iteration of one cold-started optimisation (the paper preset: mu 50, Sigma 50, P 0.2, the dual; {} iterations) from {} situations per seed recorded in tuned EM-MPC runs at (8, 4.8) from {} s on, one parameter changed at a time as in the paper: M_s with {} elites and phi 0.02; the elite number with M_s 50 and phi 0.02; phi with M_s 50 and 40 elites. CSV: `fig5_learning_curves.csv`.",
        settings.sweeps.iterations,
        settings.sweeps.situations_per_seed,
        settings.sweeps.first_situation_s,
        settings.sweeps.elites_of_sample_sweep
    )));
    b.push(Block::Table(
        [
            "sweep",
            "value",
            "mean cost, iteration 1",
            "last iteration",
            "best cost, last",
            "situations",
        ]
        .map(str::to_owned)
        .to_vec(),
        results
            .curves
            .iter()
            .map(|(s, c)| {
                vec![
                    s.parameter().to_owned(),
                    s.value().to_string(),
                    f4(c.mean_cost.first().copied()),
                    f4(c.mean_cost.last().copied()),
                    f4(c.best_cost.last().copied()),
                    c.situations.to_string(),
                ]
            })
            .collect(),
    ));
    b.extend(figure_block(
        figures,
        &svgs,
        "fig5_learning_curves",
        "Fig. 5: mean sample cost after each EM iteration for the sweeps of M_s, the elite number and phi.",
    ));
    // Generalisation.
    b.push(Block::Heading(
        2,
        "Generalisation (Section 4.3, Fig. 6)".to_owned(),
    ));
    b.push(Block::Text(format!(
        "The hybrid model identified at (8, 4.8) alone ({} seeds x {} s) controls other conditions: without compensation, with the paper's (Algorithm 2: N_e = {} PWM clusters, Gaussians of the residuals per cluster and condition regressed on (A, f), fitted on the grid data, the vibration estimate as the condition) and with ours (the online recursive least-squares correction of the observed one-step errors, applied while a closed-loop trial shows that it lowers the measured angle); the grid-trained model is the upper reference. The last rows run at {} on a plant whose friction changes during the run. CSV: `rows.csv`, `fig6_generalisation.csv`.",
        settings.paper_condition_collect.seeds.len(),
        settings.paper_condition_collect.duration_s,
        settings.compensation.clusters,
        settings
            .friction_change
            .map_or("no condition".to_owned(), |f| cond(f.condition))
    )));
    let generalisation: Vec<&RowSummary> = results
        .rows
        .iter()
        .filter(|r| r.spec.experiment == Experiment::Generalisation)
        .collect();
    b.push(row_table(&generalisation));
    b.extend(figure_block(
        figures,
        &svgs,
        "fig6_generalisation",
        "Fig. 6: platform angle at the first generalisation condition with the model of (8, 4.8) alone (no compensation, the paper's, ours) and the grid-trained model, with a zoom on one second.",
    ));
    if let Some(section) = &settings.faults {
        b.extend(fault_section(section, results));
    }
    b.push(Block::Heading(2, "Regenerate".to_owned()));
    b.push(Block::Code(
        "cargo run --release -p inertial-platform -- reproduce --out DIR            # add --quick for the short run\n\
         cargo run --release -p inertial-platform -- reproduce --shard I/N --out DIR_I   # one part of the job list\n\
         cargo run --release -p inertial-platform -- reproduce --merge DIR_1 ... DIR_N --out DIR"
            .to_owned(),
    ));
    b
}

fn fault_section(section: &FaultSection, results: &Results) -> Vec<Block> {
    let repeat = section
        .repeat_every_s
        .map_or("once".to_owned(), |s| format!("every {s} s"));
    vec![
        Block::Heading(2, "Sensor and controller faults".to_owned()),
        Block::Text(format!(
            "Every sensor fault (per gyro: NaN, +-inf, stuck, spikes, dropout, a bias step, a delay, intermittent ones) against the PID with tune-pid's gains at (8, 4.8) and the tuned EM-MPC on the grid's hybrid model, and the controller faults (the model returning NaN; rollouts of 10 ms of virtual time against a 5 ms budget) against the EM-MPC: {} control steps per run at (8, 4.8) with noise, seed {}, each fault from {} s {repeat}. Steps without a valid command and invalid commands must be 0; onset to report counts steps from the first step a fault acted on to the first reading the validation rejected (or command the controller held). Recovery is on the gyro-integrated angle, what the controller regulates; the true angle's is beside it, and the lost angle is the motion the gyro did not see during the fault (a rate gyro cannot recover it). The wall-clock column (late commands) is left out, shown as -, so the section is the same for any thread count (`inertial-platform faults` measures it; docs/reliability.md). CSV: `faults.csv`; rows: `faults.json`.",
            section.steps, section.seed, section.first_fault_s
        )),
        Block::Table(
            faults::TABLE_HEADER.map(str::to_owned).to_vec(),
            results.faults.iter().map(faults::table_cells).collect(),
        ),
    ]
}

fn csvs(results: &Results) -> Vec<(String, String)> {
    let mut files = Vec::new();
    let mut rows = String::from(
        "experiment,controller,formulation,preset,model,compensation,amplitude_deg,frequency_hz,plant_change,seed_values_deg,mean_abs_angle_deg,mean_abs_angle_gyro_deg,pwm_min,pwm_max,mpc_fraction\n",
    );
    let mut timing = String::from(
        "controller,amplitude_deg,frequency_hz,plant_change,optimisation_us,step_time_us_median,step_time_us_p99\n",
    );
    for r in &results.rows {
        let (model, label) = match r.spec.controller {
            ControllerChoice::Pid => (String::new(), "pid"),
            ControllerChoice::EmMpc { model, .. } => (model.name().to_owned(), "em-mpc"),
        };
        let _ = writeln!(
            rows,
            "{},{},{},{},\"{}\",{},{},{},{},{},{},{},{},{},{}",
            r.row.experiment,
            label,
            r.row.formulation.clone().unwrap_or_default(),
            r.row.preset.clone().unwrap_or_default(),
            model,
            r.row.compensation.clone().unwrap_or_default(),
            r.row.amplitude_deg,
            r.row.frequency_hz,
            r.row.plant_change.clone().unwrap_or_default(),
            r.per_seed
                .iter()
                .map(|v| csv_opt(*v))
                .collect::<Vec<_>>()
                .join(" "),
            csv_opt(r.row.mean_abs_angle_deg),
            r.row.mean_abs_angle_gyro_deg,
            r.row.pwm_min,
            r.row.pwm_max,
            csv_opt(r.mpc_fraction)
        );
        if matches!(r.spec.controller, ControllerChoice::EmMpc { .. }) {
            let _ = writeln!(
                timing,
                "\"{}\",{},{},{},{},{},{}",
                r.spec.controller.label(),
                r.row.amplitude_deg,
                r.row.frequency_hz,
                r.row.plant_change.clone().unwrap_or_default(),
                csv_opt(r.optimisation_us),
                csv_opt(r.row.step_time_us_median),
                csv_opt(r.row.step_time_us_p99)
            );
        }
    }
    files.push(("rows.csv".to_owned(), rows));
    files.push(("timing.csv".to_owned(), timing));
    let mut ident = String::from(
        "formulation,model,training_rows,one_step_rate_dps,one_step_angle_deg,horizon_rate_dps,horizon_angle_deg,horizon,persistence_one_step_rate_dps\n",
    );
    let mut trace = String::from("t_s,pwm,measured_dps,predicted_dps,error_dps\n");
    for (f, m, i) in &results.identified {
        let h = &i.held_out;
        let _ = writeln!(
            ident,
            "{},\"{}\",{},{},{},{},{},{},{}",
            f.name(),
            m.name(),
            i.training_rows,
            h.one_step_rate_dps,
            h.one_step_angle_deg,
            h.horizon_rate_dps,
            h.horizon_angle_deg,
            h.horizon,
            i.persistence.one_step_rate_dps
        );
        for p in &i.trace {
            let _ = writeln!(
                trace,
                "{},{},{},{},{}",
                p.t_s,
                p.pwm,
                p.measured_dps,
                p.predicted_dps,
                p.predicted_dps - p.measured_dps
            );
        }
    }
    files.push(("identification.csv".to_owned(), ident));
    files.push(("fig3_identification.csv".to_owned(), trace));
    let mut tuning = String::from(
        "amplitude_deg,frequency_hz,kp,ki,kd,accepted,best_deg,default_pid_deg,hold_deg\n",
    );
    for (c, t) in &results.tuned {
        let _ = writeln!(
            tuning,
            "{},{},{},{},{},{},{},{},{}",
            c.amplitude_deg,
            c.frequency_hz,
            t.gains.kp,
            t.gains.ki,
            t.gains.kd,
            t.accepted,
            csv_opt(t.best_deg),
            t.default_pid_deg,
            t.hold_deg
        );
    }
    files.push(("pid_tuning.csv".to_owned(), tuning));
    let mut curves = String::from("parameter,value,iteration,mean_cost,best_cost\n");
    for (s, c) in &results.curves {
        for (i, (m, b)) in c.mean_cost.iter().zip(&c.best_cost).enumerate() {
            let _ = writeln!(curves, "{},{},{},{m},{b}", s.parameter(), s.value(), i + 1);
        }
    }
    files.push(("fig5_learning_curves.csv".to_owned(), curves));
    for (name, experiment) in [
        ("fig4_control.csv", Experiment::Control),
        ("fig6_generalisation.csv", Experiment::Generalisation),
    ] {
        let mut text = String::from(
            "experiment,controller,amplitude_deg,frequency_hz,t_s,theta_deg,gyro_angle_deg,pwm\n",
        );
        for r in results
            .rows
            .iter()
            .filter(|r| r.spec.experiment == experiment)
        {
            let Some(t) = &r.trajectory else { continue };
            for p in &t.trajectory {
                let _ = writeln!(
                    text,
                    "{},\"{}\",{},{},{},{},{},{}",
                    experiment.name(),
                    r.spec.controller.label(),
                    r.row.amplitude_deg,
                    r.row.frequency_hz,
                    p.t_s,
                    csv_opt(p.theta_deg),
                    csv_opt(p.gyro_angle_deg),
                    p.pwm
                );
            }
        }
        files.push((name.to_owned(), text));
    }
    files
}

fn markdown(blocks: &[Block]) -> String {
    let mut s = String::new();
    for block in blocks {
        match block {
            Block::Heading(level, text) => {
                let _ = writeln!(s, "{} {text}\n", "#".repeat(usize::from(*level)));
            }
            Block::Text(text) => {
                let _ = writeln!(s, "{text}\n");
            }
            Block::Code(text) => {
                let _ = writeln!(s, "```sh\n{text}\n```\n");
            }
            Block::Table(header, rows) => {
                let cell = |c: &String| c.replace('|', "\\|");
                let _ = writeln!(
                    s,
                    "| {} |",
                    header.iter().map(cell).collect::<Vec<_>>().join(" | ")
                );
                let _ = writeln!(s, "|{}", "---|".repeat(header.len()));
                for row in rows {
                    let _ = writeln!(
                        s,
                        "| {} |",
                        row.iter().map(cell).collect::<Vec<_>>().join(" | ")
                    );
                }
                s.push('\n');
            }
            Block::Figure { stem, caption, .. } => {
                let _ = writeln!(
                    s,
                    "![{caption}]({stem}.svg)\n\n*{caption}* (PNG: [{stem}.png]({stem}.png), data: `{stem}.csv`)\n"
                );
            }
        }
    }
    s
}

fn escape(text: &str) -> String {
    text.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// Inline code spans (`x`) as `<code>`.
fn inline(text: &str) -> String {
    let escaped = escape(text);
    let mut out = String::new();
    for (i, part) in escaped.split('`').enumerate() {
        if i % 2 == 1 {
            let _ = write!(out, "<code>{part}</code>");
        } else {
            out.push_str(part);
        }
    }
    out
}

fn html(blocks: &[Block]) -> String {
    let mut s = String::from(
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<title>sampo: reproduction report</title>\n<style>\nbody { font-family: sans-serif; max-width: 1100px; margin: 2em auto; line-height: 1.4; }\ntable { border-collapse: collapse; margin: 1em 0; }\nth, td { border: 1px solid #999; padding: 0.3em 0.6em; vertical-align: top; }\nth { background: #eee; }\nfigure svg { max-width: 100%; height: auto; }\npre { background: #f4f4f4; padding: 0.8em; overflow-x: auto; }\n</style>\n</head>\n<body>\n",
    );
    for block in blocks {
        match block {
            Block::Heading(level, text) => {
                let _ = writeln!(s, "<h{level}>{}</h{level}>", inline(text));
            }
            Block::Text(text) => {
                let _ = writeln!(s, "<p>{}</p>", inline(text));
            }
            Block::Code(text) => {
                let _ = writeln!(s, "<pre>{}</pre>", escape(text));
            }
            Block::Table(header, rows) => {
                s.push_str("<table>\n<tr>");
                for h in header {
                    let _ = write!(s, "<th>{}</th>", inline(h));
                }
                s.push_str("</tr>\n");
                for row in rows {
                    s.push_str("<tr>");
                    for c in row {
                        let _ = write!(s, "<td>{}</td>", inline(c));
                    }
                    s.push_str("</tr>\n");
                }
                s.push_str("</table>\n");
            }
            Block::Figure { stem, caption, svg } => {
                // The SVG inline (without its XML declaration), so the page needs no other file.
                let body = match svg.find("<svg") {
                    Some(i) => &svg[i..],
                    None => svg.as_str(),
                };
                let _ = writeln!(
                    s,
                    "<figure>\n{body}\n<figcaption>{} (PNG: <a href=\"{stem}.png\">{stem}.png</a>, data: <code>{stem}.csv</code>)</figcaption>\n</figure>",
                    inline(caption)
                );
            }
        }
    }
    s.push_str("</body>\n</html>\n");
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn html_escapes_text_and_marks_code() {
        assert_eq!(inline("a < b `x & y`"), "a &lt; b <code>x &amp; y</code>");
    }

    #[test]
    fn ratio_text_says_which_way() {
        assert_eq!(ratio_text(2.0, 1.0), "ours is 2.00x the paper's");
        assert_eq!(
            ratio_text(0.5, 1.0),
            "ours is 2.00x smaller than the paper's"
        );
    }
}
