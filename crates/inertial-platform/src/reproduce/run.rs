//! Running a shard of the job list: its artifacts first (datasets, then models and tuned gains,
//! then recorded situations), each computed once per process, then its jobs in parallel.

use rayon::prelude::*;
use sampo_core::learned::IntegratedState;
use sampo_core::{Dynamics, Forecast, IterationInfo};

use super::error::{ReproduceError, ReproduceResult};
use super::jobs::{
    ClosedLoopOutput, ControllerChoice, CurveOutput, Experiment, FaultCase, FaultController,
    IdentificationOutput, Job, JobOutput, ModelSource, TracePoint, TrajectoryPoint, TuneOutput,
};
use super::settings::{PAPER_CONDITION, ReproduceSettings, invalid};
use super::shard::Shard;
use crate::control::{
    ControlOutput, Controller, EmMpc, EmMpcPreset, EmMpcSettings, Measurement, MeasurementNeeds,
    Pid, PidGains, RunSettings, SafetyGuard,
};
use crate::experiments::FaultRow;
use crate::experiments::diagnostics::RunDiagnostics;
use crate::experiments::faults::{controller_row, sensor_row};
use crate::experiments::generalisation::{self, GeneralisationSettings};
use crate::experiments::simulate::metric_window_for;
use crate::experiments::{
    Condition, ControllerSpec, SimulateResult, SimulateSettings, TuneOutcome, TuneSettings,
    collect, simulate, simulate_with, tune_pid,
};
use crate::identify::{
    FittedCompensation, Formulation, Identified, IdentifySettings, LoadedDataset, PlatformModel,
    PlatformSeries, fit_compensation, identify,
};
use crate::plant::CONTROL_STEP_S;
use crate::vibration::VibrationEstimate;

/// A recorded situation of a closed-loop run: the measured model state and the forecast.
type Situation = (IntegratedState, Forecast);

/// What the jobs of a shard need besides the settings.
#[derive(Debug, Default)]
struct Needs {
    sources: Vec<ModelSource>,
    models: Vec<(Formulation, ModelSource)>,
    gains: Vec<Condition>,
    situations: bool,
    /// The paper's compensation of the hybrid model of the paper's condition.
    compensation: bool,
}

fn push_new<T: PartialEq>(items: &mut Vec<T>, item: T) {
    if !items.contains(&item) {
        items.push(item);
    }
}

impl Needs {
    fn of(jobs: &[(usize, Job)]) -> Self {
        let mut needs = Self::default();
        for (_, job) in jobs {
            match *job {
                Job::TunePid { condition } => push_new(&mut needs.gains, condition),
                Job::Identification { formulation, model } => {
                    push_new(&mut needs.models, (formulation, model));
                }
                Job::ClosedLoop { row, .. } => {
                    push_new(&mut needs.gains, row.condition);
                    if let ControllerChoice::EmMpc {
                        formulation,
                        model,
                        compensation,
                        ..
                    } = row.controller
                    {
                        push_new(&mut needs.models, (formulation, model));
                        if compensation.uses_paper() {
                            needs.compensation = true;
                            push_new(
                                &mut needs.models,
                                (Formulation::Hybrid, ModelSource::PaperCondition),
                            );
                            push_new(&mut needs.sources, ModelSource::Grid);
                        }
                    }
                }
                Job::LearningCurve { .. } => {
                    needs.situations = true;
                    push_new(&mut needs.models, (Formulation::Hybrid, ModelSource::Grid));
                    push_new(&mut needs.gains, PAPER_CONDITION);
                }
                Job::Fault { controller, .. } => {
                    push_new(&mut needs.gains, PAPER_CONDITION);
                    if controller == FaultController::EmMpc {
                        push_new(&mut needs.models, (Formulation::Hybrid, ModelSource::Grid));
                    }
                }
            }
        }
        for &(_, source) in &needs.models {
            push_new(&mut needs.sources, source);
        }
        needs
    }

    fn steps(&self, seeds: usize) -> usize {
        self.sources.len()
            + self.models.len()
            + self.gains.len()
            + if self.situations { seeds } else { 0 }
            + usize::from(self.compensation)
    }
}

/// The jobs of `shard` (with their ids in the full list) and the number of progress steps a
/// run of them reports (artifacts plus jobs).
pub fn plan(settings: &ReproduceSettings, shard: Shard) -> (Vec<(usize, Job)>, usize) {
    let jobs: Vec<(usize, Job)> = super::jobs::job_list(settings)
        .into_iter()
        .enumerate()
        .filter(|(id, _)| shard.takes(*id))
        .collect();
    let steps = Needs::of(&jobs).steps(settings.seeds.len()) + jobs.len();
    (jobs, steps)
}

/// The artifacts of a shard.
struct Artifacts {
    datasets: Vec<(ModelSource, LoadedDataset)>,
    models: Vec<((Formulation, ModelSource), Identified)>,
    gains: Vec<(Condition, TuneOutcome)>,
    situations: Vec<(u64, Vec<Situation>)>,
    compensation: Option<FittedCompensation>,
}

impl Artifacts {
    fn dataset(&self, source: ModelSource) -> &LoadedDataset {
        &find(&self.datasets, &source).expect("planned").1
    }

    fn model(&self, formulation: Formulation, source: ModelSource) -> &Identified {
        &find(&self.models, &(formulation, source))
            .expect("planned")
            .1
    }

    fn tuned(&self, condition: Condition) -> &TuneOutcome {
        &find(&self.gains, &condition).expect("planned").1
    }

    fn gains(&self, condition: Condition) -> PidGains {
        gains_of(self.tuned(condition))
    }
}

fn find<'a, K: PartialEq, V>(items: &'a [(K, V)], key: &K) -> Option<&'a (K, V)> {
    items.iter().find(|(k, _)| k == key)
}

fn gains_of(outcome: &TuneOutcome) -> PidGains {
    outcome
        .best
        .as_ref()
        .and_then(|b| b.gains)
        .unwrap_or_default()
}

/// Runs the jobs of `shard`; `progress` is called after each artifact and each job with a short
/// description. Results do not depend on the number of threads.
///
/// # Errors
/// Invalid settings, or the first failing artifact or job.
pub fn run_shard(
    settings: &ReproduceSettings,
    shard: Shard,
    progress: &(dyn Fn(&str) + Sync),
) -> ReproduceResult<Vec<(usize, Job, JobOutput)>> {
    settings.validate()?;
    let (jobs, _) = plan(settings, shard);
    let needs = Needs::of(&jobs);
    let artifacts = artifacts(settings, &needs, progress)?;
    let run = |&(id, job): &(usize, Job)| {
        let output = run_job(settings, &artifacts, &job)?;
        progress(&format!("job {}", id + 1));
        Ok((id, job, output))
    };
    // With timing on, the closed loops run one at a time after the rest, so that no other
    // job of this process competes for the cores while their steps are timed.
    let timed = |job: &Job| settings.timing && matches!(job, Job::ClosedLoop { .. });
    let (sequential, parallel): (Vec<_>, Vec<_>) = jobs.iter().partition(|(_, job)| timed(job));
    let mut outputs = parallel
        .into_par_iter()
        .map(run)
        .collect::<ReproduceResult<Vec<_>>>()?;
    for job in sequential {
        outputs.push(run(job)?);
    }
    outputs.sort_by_key(|(id, _, _)| *id);
    Ok(outputs)
}

fn artifacts(
    settings: &ReproduceSettings,
    needs: &Needs,
    progress: &(dyn Fn(&str) + Sync),
) -> ReproduceResult<Artifacts> {
    let datasets = needs
        .sources
        .par_iter()
        .map(|&source| {
            let collect_settings = match source {
                ModelSource::Grid => &settings.collect,
                ModelSource::PaperCondition => &settings.paper_condition_collect,
            };
            let dataset = collect(collect_settings, &|| {})?;
            progress(&format!("collected {}", source.name()));
            Ok((source, LoadedDataset::from_dataset(&dataset)))
        })
        .collect::<ReproduceResult<Vec<_>>>()?;
    let (models, gains) = rayon::join(
        || {
            needs
                .models
                .par_iter()
                .map(|&(formulation, source)| {
                    let identify_settings = IdentifySettings {
                        formulation,
                        ..settings.identify.clone()
                    };
                    let dataset = &find(&datasets, &source).expect("planned").1;
                    let identified = identify(std::slice::from_ref(dataset), &identify_settings)?;
                    progress(&format!("identified {}", formulation.name()));
                    Ok(((formulation, source), identified))
                })
                .collect::<ReproduceResult<Vec<_>>>()
        },
        || {
            needs
                .gains
                .par_iter()
                .map(|&condition| {
                    let outcome = tune_pid(&TuneSettings {
                        condition,
                        ..settings.tune.clone()
                    })?;
                    progress("tuned a PID");
                    Ok((condition, outcome))
                })
                .collect::<ReproduceResult<Vec<_>>>()
        },
    );
    let mut artifacts = Artifacts {
        datasets,
        models: models?,
        gains: gains?,
        situations: Vec::new(),
        compensation: None,
    };
    if needs.compensation {
        let main = artifacts.model(Formulation::Hybrid, ModelSource::PaperCondition);
        artifacts.compensation = Some(fit_compensation(
            &main.model,
            std::slice::from_ref(artifacts.dataset(ModelSource::Grid)),
            settings.identify.gyro,
            &settings.compensation,
        )?);
        progress("fitted the paper's compensation");
    }
    if needs.situations {
        artifacts.situations = settings
            .seeds
            .par_iter()
            .map(|&seed| {
                let taken = situations(settings, &artifacts, seed)?;
                progress("recorded situations");
                Ok((seed, taken))
            })
            .collect::<ReproduceResult<Vec<_>>>()?;
    }
    Ok(artifacts)
}

fn run_job(
    settings: &ReproduceSettings,
    artifacts: &Artifacts,
    job: &Job,
) -> ReproduceResult<JobOutput> {
    Ok(match *job {
        Job::TunePid { condition } => {
            let outcome = artifacts.tuned(condition);
            JobOutput::TunePid(TuneOutput {
                gains: gains_of(outcome),
                accepted: outcome.best.is_some(),
                best_deg: outcome.best.as_ref().map(|b| b.mean_abs_angle_deg),
                default_pid_deg: outcome.default_pid.mean_abs_angle_deg,
                hold_deg: outcome.baseline_hold.mean_abs_angle_deg,
            })
        }
        Job::Identification { formulation, model } => {
            let identified = artifacts.model(formulation, model);
            let trace = if (formulation, model) == (Formulation::Hybrid, ModelSource::Grid) {
                trace(settings, artifacts.dataset(model), &identified.model)?
            } else {
                Vec::new()
            };
            JobOutput::Identification(IdentificationOutput {
                training_rows: identified.record.training_rows,
                held_out: identified.record.held_out,
                persistence: identified.record.persistence,
                trace,
            })
        }
        Job::ClosedLoop { row, seed, record } => {
            let gains = artifacts.gains(row.condition);
            let run = run_settings(settings, row.condition, seed, gains, record);
            let output = match row.controller {
                ControllerChoice::Pid => closed_loop_output(settings, &simulate(&run)?, None),
                ControllerChoice::EmMpc {
                    formulation,
                    preset,
                    model,
                    compensation,
                } if row.experiment == Experiment::Generalisation => {
                    // The generalisation experiment's own runner, with this run's settings.
                    let experiment = GeneralisationSettings {
                        seeds: vec![seed],
                        duration_s: settings.duration_s,
                        em_mpc: mpc_settings(preset, gains, seed),
                        noise: run.noise,
                        plant: run.plant,
                        ..GeneralisationSettings::default()
                    };
                    // Every run is recorded for its diagnostics; the trajectory is kept only
                    // where the job asks for it.
                    let (result, mpc) = generalisation::run_seed(
                        &experiment,
                        &artifacts.model(formulation, model).model,
                        artifacts.compensation.as_ref().map(|c| &c.paper),
                        &row.plant.test(row.condition),
                        compensation,
                        seed,
                        true,
                    )?;
                    let mut output = closed_loop_output(settings, &result, Some(&mpc));
                    output.diagnostics = RunDiagnostics::new(
                        &result.run.trajectory,
                        metric_window_for(settings.duration_s),
                        row.condition.frequency_hz,
                    );
                    output.compensation = mpc.stats().compensation;
                    if !record {
                        output.trajectory.clear();
                    }
                    output
                }
                ControllerChoice::EmMpc {
                    formulation,
                    preset,
                    model,
                    compensation,
                } => {
                    let mut mpc_settings = mpc_settings(preset, gains, seed);
                    mpc_settings.compensation.kind = compensation;
                    let paper = if compensation.uses_paper() {
                        artifacts.compensation.as_ref().map(|c| c.paper.clone())
                    } else {
                        None
                    };
                    let mut mpc = SafetyGuard::new(EmMpc::with_compensation(
                        artifacts.model(formulation, model).model.clone(),
                        paper,
                        mpc_settings,
                    )?);
                    let result = simulate_with(&run, &mut mpc)?;
                    closed_loop_output(settings, &result, Some(mpc.inner()))
                }
            };
            JobOutput::ClosedLoop(output)
        }
        Job::LearningCurve { sweep } => {
            let (samples, elites, phi) = sweep.parameters(settings.sweeps.elites_of_sample_sweep);
            let model = &artifacts
                .model(Formulation::Hybrid, ModelSource::Grid)
                .model;
            let n = settings.sweeps.iterations;
            let (mut mean_cost, mut best_cost) = (vec![0.0; n], vec![0.0; n]);
            let mut count = 0usize;
            for (seed, taken) in &artifacts.situations {
                let mpc_settings = EmMpcSettings {
                    iterations: n,
                    samples,
                    // elite_count = ceil(alpha M_s): half an elite below keeps the rounding
                    // exact for every M_s.
                    alpha: (elites as f64 - 0.5) / samples as f64,
                    phi,
                    seed: *seed,
                    ..EmMpcSettings::preset(EmMpcPreset::Paper)
                };
                let mut mpc = EmMpc::new(model.clone(), mpc_settings)?;
                for (situation, (state, forecast)) in taken.iter().enumerate() {
                    // A plan rejected before its first iteration (e.g. a forecast too short
                    // for the horizon) is never observed: an error, not a curve of zeros.
                    let mut observed = 0usize;
                    let mut observe = |info: &IterationInfo<'_>| {
                        observed += 1;
                        if let (Some(m), Some(b)) = (
                            mean_cost.get_mut(info.iteration),
                            best_cost.get_mut(info.iteration),
                        ) {
                            *m += info.mean_cost;
                            *b += info.best_cost;
                        }
                    };
                    let planned = mpc.plan_cold(state, forecast, &mut observe);
                    if planned.is_none() || observed == 0 {
                        return Err(ReproduceError::PlanFailed {
                            sweep: format!("{sweep:?}"),
                            seed: *seed,
                            situation,
                        });
                    }
                    count += 1;
                }
            }
            let scale = 1.0 / count.max(1) as f64;
            mean_cost.iter_mut().for_each(|c| *c *= scale);
            best_cost.iter_mut().for_each(|c| *c *= scale);
            JobOutput::LearningCurve(CurveOutput {
                mean_cost,
                best_cost,
                situations: count,
            })
        }
        Job::Fault { fault, controller } => {
            JobOutput::Fault(fault_row(settings, artifacts, fault, controller)?)
        }
    })
}

/// One row of the fault section.
fn fault_row(
    settings: &ReproduceSettings,
    artifacts: &Artifacts,
    fault: FaultCase,
    controller: FaultController,
) -> ReproduceResult<FaultRow> {
    let Some(section) = &settings.faults else {
        return invalid(
            "reproduce.faults",
            "none",
            "a fault job needs the fault section",
        );
    };
    let experiment = section.experiment();
    let gains = artifacts.gains(PAPER_CONDITION);
    let model = &artifacts
        .model(Formulation::Hybrid, ModelSource::Grid)
        .model;
    let em_mpc = |deadline_ms: Option<f64>| -> crate::Result<EmMpc> {
        let mpc_settings = EmMpcSettings {
            deadline_ms,
            ..mpc_settings(EmMpcPreset::Tuned, gains, section.seed)
        };
        EmMpc::new(model.clone(), mpc_settings).map_err(|e| {
            crate::Error::InvalidSetting(sampo_core::InvalidSetting::new(
                "em_mpc",
                e.to_string(),
                "the EM-MPC could not be built",
            ))
        })
    };
    let name = controller.name();
    Ok(match (fault, controller) {
        (FaultCase::Sensor(sensor), FaultController::Pid) => {
            let mut pid = SafetyGuard::new(Pid::with_gains(gains)?);
            sensor_row(&experiment, &sensor, name, &mut pid)?
        }
        (FaultCase::Sensor(sensor), FaultController::EmMpc) => {
            let mut mpc = SafetyGuard::new(em_mpc(None)?);
            sensor_row(&experiment, &sensor, name, &mut mpc)?
        }
        (FaultCase::Controller(c), FaultController::EmMpc) => {
            controller_row(&experiment, &c, name, &em_mpc)?
        }
        (FaultCase::Controller(_), FaultController::Pid) => {
            return invalid(
                "reproduce.faults",
                controller.name(),
                "a controller fault needs the EM-MPC",
            );
        }
    })
}

fn mpc_settings(preset: EmMpcPreset, pid: PidGains, seed: u64) -> EmMpcSettings {
    EmMpcSettings {
        pid,
        seed,
        ..EmMpcSettings::preset(preset)
    }
}

fn run_settings(
    settings: &ReproduceSettings,
    condition: Condition,
    seed: u64,
    gains: PidGains,
    record: bool,
) -> SimulateSettings {
    SimulateSettings {
        condition: condition.vibration(),
        seed,
        controller: ControllerSpec::pid(gains),
        run: RunSettings {
            duration_s: settings.duration_s,
            metric_window: metric_window_for(settings.duration_s),
            record_trajectory: record,
            ..RunSettings::default()
        },
        ..SimulateSettings::default()
    }
}

fn closed_loop_output(
    settings: &ReproduceSettings,
    result: &SimulateResult,
    mpc: Option<&EmMpc>,
) -> ClosedLoopOutput {
    let m = &result.run.metrics;
    let timed = |x: Option<f64>| x.filter(|_| settings.timing);
    let stats = mpc.map(EmMpc::stats);
    ClosedLoopOutput {
        mean_abs_angle_deg: m.mean_abs_angle_deg,
        mean_abs_angle_gyro_deg: m.mean_abs_angle_gyro_deg,
        pwm_min: m.pwm_min,
        pwm_max: m.pwm_max,
        step_time_us_median: timed(m.step_time_us_median),
        step_time_us_p99: timed(m.step_time_us_p99),
        optimisation_time_us_mean: timed(
            stats
                .filter(|s| s.optimisations > 0)
                .map(|s| 1e6 * s.mean_mpc_time_s()),
        ),
        mpc_fraction: stats.map(|s| s.mpc_fraction()),
        numerical_errors: stats.map(|s| s.numerical_errors),
        diagnostics: None,
        compensation: None,
        trajectory: result
            .run
            .trajectory
            .iter()
            .map(|r| TrajectoryPoint {
                t_s: r.t_s,
                theta_deg: r.theta_deg,
                gyro_angle_deg: r.gyro_angle_deg,
                pwm: r.u,
            })
            .collect(),
    }
}

/// One-step predictions of `model` on the held-out run (the last seed) at the paper's
/// condition of `dataset`, with the recorded exogenous signals as the forecast.
fn trace(
    settings: &ReproduceSettings,
    dataset: &LoadedDataset,
    model: &PlatformModel,
) -> ReproduceResult<Vec<TracePoint>> {
    let Some(run) = dataset
        .runs
        .iter()
        .filter(|r| r.condition == PAPER_CONDITION)
        .max_by_key(|r| r.seed)
    else {
        return Ok(Vec::new());
    };
    let series = PlatformSeries::from_steps(&run.steps, settings.identify.gyro)?;
    let recording = series.recording(Formulation::Hybrid);
    let n_e = model.spec().narx.num_exogenous();
    let rows = model.forecast_rows_needed(1);
    let start = model.spec().narx.history_len();
    let offset = run.steps.len() - series.len();
    let mut points = Vec::new();
    for t in start..series.len().saturating_sub(rows.max(2)) {
        let forecast = if n_e == 0 {
            Forecast::none()
        } else {
            let values = series.exogenous[t * n_e..(t + rows) * n_e].to_vec();
            Forecast::from_rows(rows, n_e, values)
                .map_err(|e| crate::identify::IdentifyError::Data(e.to_string()))?
        };
        let mut state = model
            .state_from_recording(&recording, t)
            .map_err(crate::identify::IdentifyError::from)?;
        model.step(&mut state, &[series.pwm[t]], 0, &forecast);
        points.push(TracePoint {
            t_s: (t + offset) as f64 * CONTROL_STEP_S,
            pwm: series.pwm[t],
            measured_dps: series.rate[t + 1],
            predicted_dps: state.output(),
        });
    }
    Ok(points)
}

/// Records the measured state and forecast of a tuned EM-MPC run at the paper's condition at
/// evenly spaced steps after `first_situation_s`, where the MPC decided the step.
fn situations(
    settings: &ReproduceSettings,
    artifacts: &Artifacts,
    seed: u64,
) -> ReproduceResult<Vec<Situation>> {
    let gains = artifacts.gains(PAPER_CONDITION);
    let model = artifacts.model(Formulation::Hybrid, ModelSource::Grid);
    let sweeps = &settings.sweeps;
    let steps = (settings.duration_s / CONTROL_STEP_S).round() as usize;
    let first = (sweeps.first_situation_s / CONTROL_STEP_S).round() as usize;
    let n = sweeps.situations_per_seed;
    let at = (0..n)
        .map(|j| first + j * (steps.saturating_sub(first + 1)) / n)
        .collect();
    // The learning curves plan with the paper preset's horizon, longer than the tuned one's:
    // their forecasts must reach that far.
    let rows = model
        .model
        .forecast_rows_needed(EmMpcSettings::preset(EmMpcPreset::Paper).horizon);
    let mut recorder = Recorder {
        inner: SafetyGuard::new(EmMpc::new(
            model.model.clone(),
            mpc_settings(EmMpcPreset::Tuned, gains, seed),
        )?),
        at,
        rows,
        taken: Vec::new(),
    };
    let run = run_settings(settings, PAPER_CONDITION, seed, gains, false);
    simulate_with(&run, &mut recorder)?;
    Ok(recorder.taken)
}

/// Passes every call to a guarded EM-MPC and keeps its situation at the listed steps, the
/// forecast continued to `rows` rows.
struct Recorder {
    inner: SafetyGuard<EmMpc>,
    at: Vec<usize>,
    rows: usize,
    taken: Vec<Situation>,
}

/// `recorded` (an EM-MPC's forecast, `[b, a]` rows for its own horizon) continued to `rows`
/// rows as the EM-MPC fills its forecast from the locked vibration estimate: row `j` the
/// estimate's expected bias-free base-gyro reading `j` steps after the readings, and its
/// running integral. A forecast that is long enough, or has no `[b, a]` columns, is kept.
fn continued_forecast(recorded: &Forecast, estimate: &VibrationEstimate, rows: usize) -> Forecast {
    let have = recorded.horizon();
    if have >= rows || have == 0 || recorded.n_exo() != 2 {
        return recorded.clone();
    }
    let mut forecast = Forecast::zeros(rows, 2);
    for j in 0..have {
        forecast.row_mut(j).copy_from_slice(recorded.row(j));
    }
    let mut a = recorded.row(have - 1)[1];
    for j in have..rows {
        let b = estimate.measured_rate_at(j as f64 * CONTROL_STEP_S) - estimate.offset_dps;
        a += CONTROL_STEP_S * b;
        forecast.row_mut(j).copy_from_slice(&[b, a]);
    }
    forecast
}

impl Controller for Recorder {
    fn name(&self) -> &str {
        self.inner.name()
    }

    fn reset(&mut self) {
        self.inner.reset();
        self.taken.clear();
    }

    fn first_command(&mut self) -> ControlOutput {
        self.inner.first_command()
    }

    fn control(&mut self, measurement: &Measurement) -> ControlOutput {
        let before = self.inner.inner().stats().mpc_steps;
        let out = self.inner.control(measurement);
        let mpc = self.inner.inner();
        if self.at.contains(&measurement.k) && mpc.stats().mpc_steps > before {
            // The MPC decided this step, so the estimate it planned with was locked.
            if let Some(estimate) = measurement.locked_vibration() {
                let (state, forecast) = mpc.situation();
                let forecast = continued_forecast(forecast, estimate, self.rows);
                self.taken.push((state.clone(), forecast));
            }
        }
        out
    }

    fn needs(&self) -> MeasurementNeeds {
        self.inner.needs()
    }

    fn fault_count(&self) -> usize {
        self.inner.fault_count()
    }
}
