//! The `plan` hold (`EmMpcSettings::hold_command = HoldCommand::Plan`) in closed loop: while the
//! guard holds the MPC after a failed or late optimisation, the commands are those of the MPC's
//! last usable plan, in order, then its last entry beyond the horizon; then the PID takes over
//! bumplessly and the MPC returns after the fault.
//!
//! The plan is not visible from outside the controller, so a twin shows it: the same controller
//! on the same plant (same seeds, so the same readings and commands up to the fault), but with a
//! deadline on a virtual clock that the twin's rollouts advance only from the fault's onset, by
//! 0.6 of the budget per batch. From there each of its optimisations is cut before its first
//! iteration completes (the first batch fits the budget, a second would not) and keeps its warm
//! start (sampo-core's deadline rule): the last plan, shifted by one step per control step, its
//! last entry repeated at the end (`WarmStartTail::RepeatLast`). Its commands over those steps
//! are the plan's `u(k+1), u(k+2), ...` of its last full optimisation at step `k`, landed in
//! [40, 60] as any command.

use std::sync::{Arc, OnceLock};
use std::time::Duration;

use inertial_platform::control::{
    ControlOutput, Controller, EmMpc, EmMpcPreset, EmMpcSettings, Fault, HoldCommand,
    MeasurementPipeline, MeasurementSettings,
};
use inertial_platform::experiments::{CollectSettings, Condition, collect};
use inertial_platform::identify::{
    Formulation, IdentifySettings, LoadedDataset, PlatformModel, TreeSettings, identify,
};
use inertial_platform::plant::{NoiseSettings, Plant, PlantParams, Simulator, VibrationCondition};
use sampo_core::VirtualClock;
use sampo_core::faults::{FaultWindow, NanScope, NanSettings, SlowSettings};

use super::{TUNED, hybrid};

/// The fault's first step, its length, and the steps run after it.
const ONSET: usize = 350;
const LENGTH: usize = 25;
const AFTER: usize = 30;
/// The deadline of the late-result fault and of the twin, ms (on virtual clocks).
const BUDGET_MS: f64 = 5.0;

/// The tuned preset (horizon 3) with 100 samples in batches of 25, holding the plan.
fn settings(hold_time_s: f64, deadline_ms: Option<f64>) -> EmMpcSettings {
    EmMpcSettings {
        samples: 100,
        batch_size: 25,
        batches_per_check: 1,
        deadline_ms,
        pid: TUNED,
        seed: 4,
        hold_time_s,
        hold_command: HoldCommand::Plan,
        ..EmMpcSettings::preset(EmMpcPreset::Tuned)
    }
}

/// A hybrid model of 8 trees identified on the other plant (as `guard.rs`'s, which is private
/// to that module).
fn lighter_model() -> &'static PlatformModel {
    static MODEL: OnceLock<PlatformModel> = OnceLock::new();
    MODEL.get_or_init(|| {
        let data = collect(
            &CollectSettings {
                conditions: vec![Condition::new(8.0, 4.8)],
                seeds: vec![1, 2, 3],
                plant: crate::other_plant::other_plant(),
                ..CollectSettings::default()
            },
            &|| {},
        )
        .unwrap();
        let settings = IdentifySettings {
            formulation: Formulation::Hybrid,
            trees: TreeSettings {
                n_estimators: 8,
                num_leaves: 31,
                ..TreeSettings::paper()
            },
            ..IdentifySettings::default()
        };
        identify(&[LoadedDataset::from_dataset(&data)], &settings)
            .unwrap()
            .model
    })
}

/// One step of a run: the command and whether the MPC made it.
#[derive(Debug, Clone, Copy)]
struct Step {
    out: ControlOutput,
    mpc: bool,
}

/// Runs `c` for `steps` control steps at (8 deg, 4.8 Hz) with noise on `params`, plant seed
/// `seed`; `steps[k - 1]` is step `k`'s.
fn drive(c: &mut EmMpc, params: PlantParams, seed: u64, steps: usize) -> Vec<Step> {
    let condition = VibrationCondition::new(8.0, 4.8);
    let mut plant = Simulator::new(params, condition, NoiseSettings::ON, seed).unwrap();
    let mut pipeline = MeasurementPipeline::new(MeasurementSettings::default(), c.needs()).unwrap();
    let mut u = c.first_command().pwm;
    (1..=steps)
        .map(|k| {
            let readings = plant.step(u).unwrap();
            let out = c.control(pipeline.update(readings, k));
            u = out.pwm;
            Step {
                out,
                mpc: c.mpc_active(),
            }
        })
        .collect()
}

/// The controller fault under which the plan is held.
#[derive(Debug, Clone, Copy, PartialEq)]
enum ControllerFault {
    /// The model returns NaN on every evaluation of the window's control steps.
    ModelNan,
    /// Every batch of rollouts takes 10 ms on the virtual clock under a 5 ms budget: each of
    /// the window's optimisations overruns with its first batch.
    SlowRollouts,
}

/// The window of `steps` steps from the onset.
fn window(steps: usize) -> FaultWindow {
    FaultWindow {
        start_step: ONSET as u64,
        end_step: Some((ONSET + steps) as u64),
    }
}

/// The controller under `fault` for [`LENGTH`] steps from [`ONSET`].
fn faulted(model: &PlatformModel, hold_time_s: f64, fault: ControllerFault) -> EmMpc {
    match fault {
        ControllerFault::ModelNan => {
            let mut c = EmMpc::new(model.clone(), settings(hold_time_s, None)).unwrap();
            c.set_nan_fault(Some(NanSettings {
                window: window(LENGTH),
                scope: NanScope::ControlStep,
                ..NanSettings::default()
            }))
            .unwrap();
            c
        }
        ControllerFault::SlowRollouts => {
            let mut c = EmMpc::new(model.clone(), settings(hold_time_s, Some(BUDGET_MS))).unwrap();
            let slow = SlowSettings {
                window: window(LENGTH),
                delay_per_batch: Duration::from_secs_f64(2.0 * BUDGET_MS / 1e3),
                ..SlowSettings::default()
            };
            c.set_slow_fault(Some(slow), Some(Arc::new(VirtualClock::new())))
                .unwrap();
            c
        }
    }
}

/// The twin (module docs): from the onset, for `held` steps, each optimisation's first batch
/// takes 0.6 of the budget on its virtual clock, so the optimiser stops before a second one
/// with its warm start, on time.
fn twin(model: &PlatformModel, hold_time_s: f64, held: usize) -> EmMpc {
    let mut c = EmMpc::new(model.clone(), settings(hold_time_s, Some(BUDGET_MS))).unwrap();
    let slow = SlowSettings {
        window: window(held),
        delay_per_batch: Duration::from_secs_f64(0.6 * BUDGET_MS / 1e3),
        ..SlowSettings::default()
    };
    c.set_slow_fault(Some(slow), Some(Arc::new(VirtualClock::new())))
        .unwrap();
    c
}

fn pwm(run: &[Step], k: usize) -> f64 {
    run[k - 1].out.pwm
}

/// One episode; asserts everything the doc says of the `plan` hold and what follows it, and
/// returns the held commands and the last command before the fault.
fn episode(
    name: &str,
    model: &PlatformModel,
    params: PlantParams,
    seed: u64,
    hold_time_s: f64,
    fault: ControllerFault,
) -> (Vec<f64>, f64) {
    let what = format!("{name} plant, seed {seed}, hold {hold_time_s} s, {fault:?}");
    let held = (hold_time_s / 0.02 + 1e-9).floor() as usize;
    let steps = ONSET + LENGTH + AFTER;
    let mut c = faulted(model, hold_time_s, fault);
    let run = drive(&mut c, params, seed, steps);
    let mut t = twin(model, hold_time_s, held);
    let reference = drive(&mut t, params, seed, ONSET + held - 1);

    // Every command finite and in [40, 60], the twin's too.
    for (k, s) in run.iter().chain(&reference).enumerate() {
        let u = s.out.pwm;
        assert!(
            u.is_finite() && (40.0..=60.0).contains(&u),
            "{what}: {k}: {u}"
        );
    }
    // Up to the fault the two are the same controller on the same plant (a deadline on a
    // clock that does not move cuts nothing), and the MPC acted through the second before.
    for k in 1..ONSET {
        assert_eq!(
            pwm(&run, k).to_bits(),
            pwm(&reference, k).to_bits(),
            "{what}: step {k}"
        );
    }
    assert!(
        run[ONSET - 51..ONSET - 1].iter().all(|s| s.mpc),
        "{what}: the MPC was not acting before the fault"
    );
    // The twin's optimisations over the held steps were cut (and used: no hold of its own).
    assert_eq!(t.stats().deadline_stops, held, "{what}: {:?}", t.stats());
    assert_eq!(t.fallback_counts().held_steps, 0, "{what}");

    // The hold: the plan's commands for these steps, in order, reported with the fault.
    let expected_fault = match fault {
        ControllerFault::ModelNan => Fault::NonFiniteOutput,
        ControllerFault::SlowRollouts => Fault::LateResult,
    };
    let last = pwm(&run, ONSET - 1);
    let plan: Vec<f64> = (ONSET..ONSET + held).map(|k| pwm(&reference, k)).collect();
    for (j, k) in (ONSET..ONSET + held).enumerate() {
        assert_eq!(
            run[k - 1].out,
            ControlOutput::faulted(plan[j], expected_fault),
            "{what}: step {k}, plan {plan:?}, last {last}"
        );
    }
    // Beyond the horizon (3 steps: the plan made at the onset's previous step holds u(k+1)
    // and u(k+2) for the hold) its last entry, repeated.
    let horizon = settings(hold_time_s, None).horizon;
    for j in horizon - 1..held {
        assert_eq!(
            plan[j].to_bits(),
            plan[horizon - 2].to_bits(),
            "{what}: {plan:?}"
        );
    }
    // A hold of the last command would not pass: the plan moves away from it.
    assert!(
        plan.iter().any(|u| (u - last).abs() > 1e-3),
        "{what}: the plan {plan:?} is the last command {last}"
    );

    // Then the handover: the PID's first command is the last held one (bumpless, the blend's
    // offset to the recent mean decaying from there); the PID commands until the fault is
    // over, and the MPC returns on its first step after the fault, from a reset warm start.
    let handover = ONSET + held;
    assert!(
        (pwm(&run, handover) - pwm(&run, handover - 1)).abs() < 1e-9,
        "{what}: {} after {}",
        pwm(&run, handover),
        pwm(&run, handover - 1)
    );
    for k in handover..ONSET + LENGTH {
        assert!(
            !run[k - 1].mpc && run[k - 1].out.fault.is_none(),
            "{what}: step {k}"
        );
    }
    assert!(
        run[ONSET + LENGTH - 1].mpc,
        "{what}: the MPC did not return"
    );
    let counts = c.fallback_counts();
    assert_eq!(counts.held_steps, held, "{what}: {counts:?}");
    assert_eq!(
        (counts.handovers, counts.returns_to_primary),
        (1, 1),
        "{what}: {counts:?}"
    );
    // Every faulty optimisation counted: a failed one as the primary's fault, a late one as
    // an overrun (its held steps as held late).
    let (faults, late, overruns) = match fault {
        ControllerFault::ModelNan => (LENGTH, 0, 0),
        ControllerFault::SlowRollouts => (0, held, LENGTH),
    };
    assert_eq!(
        (counts.primary_faults, counts.held_late, counts.overruns),
        (faults, late, overruns),
        "{what}: {counts:?}"
    );
    eprintln!(
        "{what}: last {last:.4}, held {plan:.4?}, PID from {:.4}",
        pwm(&run, handover)
    );
    (plan, last)
}

#[test]
fn the_plan_hold_follows_the_mpcs_last_plan_then_hands_over_on_two_plants() {
    for (name, model, params) in [
        ("default", &hybrid().model, PlantParams::default()),
        (
            "lighter",
            lighter_model(),
            crate::other_plant::other_plant(),
        ),
    ] {
        for fault in [ControllerFault::ModelNan, ControllerFault::SlowRollouts] {
            episode(name, model, params, 4, 0.06, fault);
        }
        // A longer hold: 5 steps, the last 4 beyond the plan's horizon.
        episode(name, model, params, 5, 0.1, ControllerFault::ModelNan);
    }
}
