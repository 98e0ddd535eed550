//! The EM-MPC's guard on the learned model: a real deadline over 10^4 control steps with slowed
//! rollouts (every command finite, in [40, 60], returned within its budget plus one batch; the
//! same commands for 1 and 4 threads on a virtual clock), the hold on a failed or late
//! optimisation, the bumpless handover to the PID, and the return with a reset warm start.

use std::sync::Arc;
use std::time::{Duration, Instant};

use inertial_platform::control::{
    ControlOutput, Controller, EmMpc, EmMpcPreset, EmMpcSettings, Fault, HoldCommand,
    MeasurementPipeline, MeasurementSettings, Pid,
};
use inertial_platform::identify::PlatformModel;
use inertial_platform::plant::{NoiseSettings, Plant, PlantParams, Simulator, VibrationCondition};
use sampo_core::VirtualClock;
use sampo_core::faults::{FaultWindow, NanScope, NanSettings, SlowSettings, Wait};

use super::{TUNED, hybrid, lighter_model};

/// The tuned preset with 100 samples in batches of 25 (4 per iteration) under `deadline_ms`.
fn settings(deadline_ms: Option<f64>, batches_per_check: usize) -> EmMpcSettings {
    EmMpcSettings {
        samples: 100,
        batch_size: 25,
        batches_per_check,
        deadline_ms,
        pid: TUNED,
        seed: 4,
        ..EmMpcSettings::preset(EmMpcPreset::Tuned)
    }
}

fn mpc(settings: EmMpcSettings) -> EmMpc {
    EmMpc::new(hybrid().model.clone(), settings).unwrap()
}

/// One control step's command, the controller's call time and the true platform angle after
/// the step.
struct Step {
    out: ControlOutput,
    took: Duration,
    theta_deg: f64,
}

/// Runs `controller` for `steps` control steps at (8, 4.8) with noise, calling `before(k, c)`
/// ahead of each step.
fn drive<C: Controller>(
    controller: &mut C,
    steps: usize,
    before: impl FnMut(usize, &mut C),
) -> Vec<Step> {
    drive_on(PlantParams::default(), 4, controller, steps, before)
}

/// [`drive`] on `params` with plant seed `seed`.
fn drive_on<C: Controller>(
    params: PlantParams,
    seed: u64,
    controller: &mut C,
    steps: usize,
    mut before: impl FnMut(usize, &mut C),
) -> Vec<Step> {
    let condition = VibrationCondition::new(8.0, 4.8);
    let mut plant = Simulator::new(params, condition, NoiseSettings::ON, seed).unwrap();
    let mut pipeline =
        MeasurementPipeline::new(MeasurementSettings::default(), controller.needs()).unwrap();
    let mut u = controller.first_command().pwm;
    (1..=steps)
        .map(|k| {
            let readings = plant.step(u).unwrap();
            let measurement = pipeline.update(readings, k);
            before(k, controller);
            let started = Instant::now();
            let out = controller.control(measurement);
            let took = started.elapsed();
            u = out.pwm;
            let theta_deg = plant.truth().map_or(f64::NAN, |t| t.theta_deg);
            Step {
                out,
                took,
                theta_deg,
            }
        })
        .collect()
}

fn assert_safe(steps: &[Step]) {
    for (k, s) in steps.iter().enumerate() {
        let pwm = s.out.pwm;
        assert!(
            pwm.is_finite() && (40.0..=60.0).contains(&pwm),
            "step {k}: {pwm}"
        );
    }
}

#[test]
fn slowed_rollouts_on_the_real_clock_deliver_every_command_within_budget_plus_a_batch() {
    // Every batch spins 0.15 ms longer: a full optimisation (24 batches) needs about 4 ms, the
    // budget is 2 ms.
    let budget_ms = 2.0;
    let delay = Duration::from_micros(150);
    let mut c = mpc(settings(Some(budget_ms), 1));
    let slow = SlowSettings {
        delay_per_batch: delay,
        wait: Wait::Spin,
        ..SlowSettings::default()
    };
    c.set_slow_fault(Some(slow), None).unwrap();
    let steps = drive(&mut c, 10_000, |_, _| {});
    assert_safe(&steps);
    let stats = c.stats();
    let counts = c.fallback_counts();
    // The deadline cut most optimisations (on a quiet machine all of them).
    assert!(stats.deadline_stops > 0, "{stats:?}");
    // One batch is the delay plus its rollouts; 1 ms of margin for the loop and the machine.
    let budget = Duration::from_secs_f64(budget_ms / 1e3);
    let over_budget = steps.iter().filter(|s| s.took > budget).count();
    let over_batch = steps
        .iter()
        .filter(|s| s.took > budget + 2 * delay + Duration::from_millis(1))
        .count();
    // Every overrun the guard reports is one the loop saw; the calls the loop saw take longer
    // than the budget plus a batch are the guard's overruns (a busy machine preempting the
    // optimiser), give or take 1 % of the steps (preempted outside the optimiser).
    assert!(
        counts.overruns <= over_budget,
        "{counts:?} vs {over_budget}"
    );
    assert_eq!(counts.overruns, stats.overruns);
    assert!(
        over_batch <= counts.overruns + steps.len() / 100,
        "{over_batch} steps over budget + batch; {counts:?}"
    );
    eprintln!(
        "real clock: {} deadline stops, {} overruns reported, {over_budget} calls over budget, \
         {over_batch} over budget + batch + 1 ms, {:?}",
        stats.deadline_stops, counts.overruns, counts
    );
}

/// 10^4 steps on a virtual clock advanced 0.3 ms per batch, under a 2 ms budget, with groups
/// of 2 batches run in parallel in a pool of `threads`: the commands' bits.
fn virtual_run(threads: usize) -> (Vec<u64>, usize) {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        let mut c = mpc(settings(Some(2.0), 2));
        let slow = SlowSettings {
            delay_per_batch: Duration::from_micros(300),
            ..SlowSettings::default()
        };
        c.set_slow_fault(Some(slow), Some(Arc::new(VirtualClock::new())))
            .unwrap();
        let steps = drive(&mut c, 10_000, |_, _| {});
        assert_safe(&steps);
        let bits = steps.iter().map(|s| s.out.pwm.to_bits()).collect();
        (bits, c.stats().deadline_stops)
    })
}

#[test]
fn on_a_virtual_clock_the_cut_commands_are_identical_for_one_and_four_threads() {
    let (one, stops) = virtual_run(1);
    let (four, _) = virtual_run(4);
    assert!(stops > 5_000, "{stops}");
    let first_difference = one.iter().zip(&four).position(|(a, b)| a != b);
    assert_eq!(first_difference, None);
}

/// Runs until the MPC acts, then applies `fault` for steps `onset..onset + length`; returns
/// the steps and the controller.
fn with_fault(
    mut c: EmMpc,
    onset: usize,
    steps: usize,
    mut fault: impl FnMut(usize, &mut EmMpc),
) -> (Vec<Step>, EmMpc) {
    let mut active_before = false;
    let run = drive(&mut c, steps, |k, c| {
        if k == onset {
            active_before = c.mpc_active();
        }
        fault(k, c);
    });
    assert!(active_before, "the MPC was not acting at step {onset}");
    assert_safe(&run);
    (run, c)
}

/// The largest change of the command in one step of the PID alone (`TUNED`, from the start)
/// over steps `from..to` of [`drive`]'s run.
fn pid_largest_step(from: usize, to: usize) -> f64 {
    let mut pid = Pid::with_gains(TUNED).unwrap();
    let first = pid.first_command().pwm;
    let run = drive(&mut pid, to, |_, _| {});
    // commands[k]: the command of step k, commands[0] the first one.
    let commands: Vec<f64> = std::iter::once(first)
        .chain(run.iter().map(|s| s.out.pwm))
        .collect();
    commands[from..=to]
        .windows(2)
        .map(|w| (w[1] - w[0]).abs())
        .fold(0.0, f64::max)
}

/// The command of step `k` (1-based).
fn pwm(run: &[Step], k: usize) -> f64 {
    run[k - 1].out.pwm
}

#[test]
fn a_failing_model_is_held_then_handed_to_the_pid_bumplessly_and_the_mpc_returns_reset() {
    // The plain handover (the PID starts at the held command) and the blended one (it
    // starts at the last vibration period's mean command plus a decaying offset to the held
    // one): both bumpless.
    for blend_s in [0.0, EmMpcSettings::default().handover_blend_s] {
        a_failing_model_is_handed_over(blend_s);
    }
}

fn a_failing_model_is_handed_over(blend_s: f64) {
    let (onset, length) = (350, 25);
    let nan = NanSettings {
        window: FaultWindow {
            start_step: onset as u64,
            end_step: Some((onset + length) as u64),
        },
        scope: NanScope::ControlStep,
        ..NanSettings::default()
    };
    let mut c = mpc(EmMpcSettings {
        handover_blend_s: blend_s,
        hold_command: HoldCommand::Last,
        ..settings(None, 1)
    });
    c.set_nan_fault(Some(nan)).unwrap();
    let mut optimizer_steps_after_return = None;
    // Steps of the second before the fault that the MPC did not decide.
    let mut not_mpc_before = 0;
    let (run, c) = with_fault(c, onset, onset + length + 10, |k, c| {
        if (onset - 49..onset).contains(&k) && !c.mpc_active() {
            not_mpc_before += 1;
        }
        if k == onset + length + 1 {
            optimizer_steps_after_return = Some(c.optimizer_steps());
        }
    });
    assert_eq!(not_mpc_before, 0);
    let before = pwm(&run, onset - 1);
    // 0.06 s: three steps hold the last command.
    for k in onset..onset + 3 {
        assert_eq!(
            run[k - 1].out,
            ControlOutput::faulted(before, Fault::NonFiniteOutput),
            "step {k}"
        );
    }
    // Then the PID, starting exactly where the hold was (its integrator set for it, or for
    // the mean with the offset added), and without the blend taking its next step from there
    // no larger than its largest step on its own over the same steps (the handover adds no
    // kick; what follows is the PID's own response to the platform's motion, up to 10.8 PWM
    // in a step on this run, which no rate limit bounds since the tuned preset has none).
    assert!((pwm(&run, onset + 3) - before).abs() < 1e-9);
    let own = pid_largest_step(onset, onset + length + 10);
    let next = (pwm(&run, onset + 4) - pwm(&run, onset + 3)).abs();
    assert!(
        blend_s > 0.0 || next <= own,
        "next step {next}, the PID's own {own}"
    );
    // The readings stayed good: the MPC returns on the first step after the fault, from a
    // reset warm start (its optimiser restarted: one optimisation since).
    let counts = c.fallback_counts();
    assert_eq!(counts.held_steps, 3, "{counts:?}");
    assert_eq!(counts.handovers, 1, "{counts:?}");
    assert_eq!(counts.returns_to_primary, 1, "{counts:?}");
    assert_eq!(counts.primary_faults, length, "{counts:?}");
    assert_eq!(c.stats().numerical_errors, length);
    assert!(c.mpc_active());
    assert_eq!(optimizer_steps_after_return, Some(1));
    assert_eq!(run[onset + length - 1].out.fault, None);
}

#[test]
fn late_optimisations_are_held_counted_and_handed_over() {
    let (onset, length) = (350, 10);
    // 10 ms per batch on the virtual clock, 5 ms budget: every optimisation in the window
    // overruns with its first batch.
    let slow = SlowSettings {
        window: FaultWindow {
            start_step: onset as u64,
            end_step: Some((onset + length) as u64),
        },
        delay_per_batch: Duration::from_millis(10),
        ..SlowSettings::default()
    };
    let mut c = mpc(EmMpcSettings {
        hold_command: HoldCommand::Last,
        ..settings(Some(5.0), 1)
    });
    c.set_slow_fault(Some(slow), Some(Arc::new(VirtualClock::new())))
        .unwrap();
    let (run, c) = with_fault(c, onset, onset + length + 10, |_, _| {});
    let before = pwm(&run, onset - 1);
    for k in onset..onset + 3 {
        assert_eq!(
            run[k - 1].out,
            ControlOutput::faulted(before, Fault::LateResult),
            "step {k}"
        );
    }
    assert!((pwm(&run, onset + 3) - before).abs() < 1e-9);
    let counts = c.fallback_counts();
    assert_eq!(
        (counts.held_steps, counts.held_late, counts.overruns),
        (3, 3, length),
        "{counts:?}"
    );
    assert_eq!((counts.handovers, counts.returns_to_primary), (1, 1));
    assert_eq!(c.stats().overruns, length);
    assert!(c.mpc_active());
    // Every optimisation counts in the mean time, the late ones too: on the virtual clock
    // only the window's took time, one batch of 10 ms each.
    let stats = c.stats();
    assert_eq!(
        stats.optimisations,
        stats.mpc_steps + stats.overruns,
        "{stats:?}"
    );
    assert!(
        (stats.mpc_time_s - 0.010 * length as f64).abs() < 1e-9,
        "{stats:?}"
    );
    let mean = 0.010 * length as f64 / stats.optimisations as f64;
    assert!((stats.mean_mpc_time_s() - mean).abs() < 1e-12, "{stats:?}");
}

#[test]
fn a_bad_reading_is_held_and_the_mpc_waits_for_good_readings_and_the_lock() {
    let onset = 350;
    // Without the model's bridge of the platform angle, so that nothing can read the step.
    let mut c = mpc(EmMpcSettings {
        platform_bridge_s: 0.0,
        hold_command: HoldCommand::Last,
        ..settings(None, 1)
    });
    // The glitch: a NaN platform reading at `onset` (it spoils the base reading too, which
    // stays in the vibration window for 1.5 s, so the lock is lost meanwhile).
    let condition = VibrationCondition::new(8.0, 4.8);
    let mut plant =
        Simulator::new(PlantParams::default(), condition, NoiseSettings::ON, 4).unwrap();
    let mut pipeline = MeasurementPipeline::new(MeasurementSettings::default(), c.needs()).unwrap();
    let mut u = c.first_command().pwm;
    let mut outputs = Vec::new();
    for k in 1..=onset + 200 {
        let mut readings = plant.step(u).unwrap();
        if k == onset {
            readings.y_p = f64::NAN;
        }
        let out = c.control(pipeline.update(readings, k));
        assert!(out.pwm.is_finite() && (40.0..=60.0).contains(&out.pwm));
        u = out.pwm;
        outputs.push(out);
    }
    let before = outputs[onset - 2].pwm;
    assert_eq!(
        outputs[onset - 1],
        ControlOutput::faulted(before, Fault::NonFiniteReading)
    );
    // The model's history is broken and the lock lost: the PID takes over at once, bumpless.
    assert!((outputs[onset].pwm - before).abs() < 1e-9);
    let counts = c.fallback_counts();
    assert_eq!((counts.held_steps, counts.handovers), (1, 1), "{counts:?}");
    assert_eq!(counts.primary_faults, 0);
}

/// The other plant of `tests/any_plant.rs` and `configs/other-plant.toml`.
fn lighter_plant() -> PlantParams {
    crate::other_plant::other_plant()
}

/// What one model-NaN episode did: the largest step-to-step change of the command over the
/// second before the fault (the MPC's own activity: its cancelling of the vibration), the
/// largest over the held steps, the change on the step the MPC returned, the largest change
/// from the fault's onset to 1 s after the return, and the largest and mean |true angle|
/// over that span. (Not all fields are asserted; all are printed.)
#[derive(Debug, Clone, Copy)]
#[allow(dead_code)]
struct Episode {
    before_step: f64,
    hold_step: f64,
    return_step: f64,
    largest_step: f64,
    max_theta: f64,
    mean_theta: f64,
}

/// The model returns NaN for 0.5 s from step 350 of a run on `params` (plant seed `seed`).
fn nan_episode(
    model: &PlatformModel,
    params: PlantParams,
    seed: u64,
    hold_command: HoldCommand,
) -> Episode {
    let (onset, length, after) = (350, 25, 50);
    let mut c = EmMpc::new(
        model.clone(),
        EmMpcSettings {
            hold_command,
            ..settings(None, 1)
        },
    )
    .unwrap();
    c.set_nan_fault(Some(NanSettings {
        window: FaultWindow {
            start_step: onset as u64,
            end_step: Some((onset + length) as u64),
        },
        scope: NanScope::ControlStep,
        ..NanSettings::default()
    }))
    .unwrap();
    let (mut active_before, mut returned) = (false, None);
    let run = drive_on(params, seed, &mut c, onset + length + after, |k, c| {
        if k == onset {
            active_before = c.mpc_active();
        }
        if k > onset && returned.is_none() && c.mpc_active() {
            // The previous step was the MPC's first after the fault.
            returned = Some(k - 1);
        }
    });
    assert!(active_before, "the MPC was not acting at the onset");
    assert_safe(&run);
    let returned = returned.expect("the MPC returned");
    assert_eq!(returned, onset + length, "the MPC returned late");
    let step = |k: usize| (pwm(&run, k) - pwm(&run, k - 1)).abs();
    let span = onset..returned + after;
    let theta: Vec<f64> = span.clone().map(|k| run[k - 1].theta_deg.abs()).collect();
    Episode {
        before_step: (onset - 50..onset).map(step).fold(0.0, f64::max),
        hold_step: (onset..onset + 3).map(step).fold(0.0, f64::max),
        return_step: step(returned),
        largest_step: span.map(step).fold(0.0, f64::max),
        max_theta: theta.iter().copied().fold(0.0, f64::max),
        mean_theta: theta.iter().sum::<f64>() / theta.len() as f64,
    }
}

#[test]
fn holding_the_command_of_a_period_before_keeps_the_angle_and_the_return_calm_on_two_plants() {
    // The MPC cancels a 4.8 Hz vibration: its last command is a momentary point of a swing
    // of about +-7 PWM, so holding it for the hold time is a torque step that the PID then
    // has to catch (the platform swung by up to 11 deg in these runs, and the MPC returned
    // into that swing). Holding the command of one vibration period before continues the
    // cancelling through the hold; the PID then takes over from a platform near its
    // setpoint, and the MPC returns to a calm one.
    for (name, model, params) in [
        ("default", &hybrid().model, PlantParams::default()),
        ("lighter", lighter_model(), lighter_plant()),
    ] {
        for seed in [4, 5, 6] {
            let last = nan_episode(model, params, seed, HoldCommand::Last);
            let period = nan_episode(model, params, seed, HoldCommand::Period);
            eprintln!("{name} plant, seed {seed}: last {last:?}\n  period {period:?}");
            let what = format!("{name} plant, seed {seed}: last {last:?}, period {period:?}");
            assert!(period.mean_theta < last.mean_theta, "{what}");
            assert!(period.max_theta < last.max_theta, "{what}");
            // Through the hold the commands change from step to step as the MPC's own did
            // before the fault (the replayed period's changes; the first from the last
            // command to the replay, interpolated: up to twice such a change).
            assert!(period.hold_step <= 2.0 * period.before_step, "{what}");
        }
    }
}
