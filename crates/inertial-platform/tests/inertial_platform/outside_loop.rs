//! An outside audit of the closed loop's promises (docs/reliability.md, issue 11 items 1, 2
//! and 6) on conditions no other test names.

use inertial_platform::control::{
    Controller, MeasurementPipeline, MeasurementSettings, Pid, ReadingFaultKind,
};
use inertial_platform::plant::{
    FaultKind, FaultSchedule, FaultyGyros, Gyro, GyroReadings, NoiseSettings, Plant, PlantParams,
    SensorFault, Simulator, VibrationCondition,
};

#[path = "../support/other_plant.rs"]
mod other_plant;
use other_plant::other_plant;

/// One step of a run: the verdict per gyro, whether a fault changed each gyro's reading, the
/// kind reported per gyro, the readings (platform, base), the gyro-integrated platform angle
/// (0 while calibrating) and the true one, deg.
#[derive(Debug, Clone, Copy)]
struct Step {
    reported: [bool; 2],
    affected: [bool; 2],
    kinds: [Option<ReadingFaultKind>; 2],
    readings: [f64; 2],
    angle: f64,
    theta: f64,
    /// The command applied over this step and who made it.
    u: f64,
    source: inertial_platform::control::CommandSource,
}

/// A closed-loop run: the plant, its condition and seed (noise on), the sensor faults, the
/// steps and the measurement settings.
#[derive(Debug, Clone)]
struct Scenario {
    plant: PlantParams,
    condition: VibrationCondition,
    seed: u64,
    faults: Vec<SensorFault>,
    steps: usize,
    settings: MeasurementSettings,
    noise: NoiseSettings,
}

impl Scenario {
    /// The default plant at `(a, f)`, seed 1, no faults, `steps` steps, default settings.
    fn at(a: f64, f: f64, steps: usize) -> Self {
        Self {
            plant: PlantParams::default(),
            condition: VibrationCondition::new(a, f),
            seed: 1,
            faults: Vec::new(),
            steps,
            settings: MeasurementSettings::default(),
            noise: NoiseSettings::ON,
        }
    }
}

/// Runs `scenario` with `controller`, every command asserted finite and in [40, 60], with
/// `tamper` applied to the readings of step `k` after the faults; a reading is "affected" when
/// it differs from the healthy one (a twin simulator fed the same commands: the platform's
/// bit for bit, the base's beyond rounding) or a fault other than spikes is on for its gyro.
fn run(
    scenario: &Scenario,
    controller: &mut dyn Controller,
    tamper: &dyn Fn(usize, GyroReadings) -> GyroReadings,
) -> Vec<Step> {
    let sim = Simulator::new(
        scenario.plant,
        scenario.condition,
        scenario.noise,
        scenario.seed,
    )
    .unwrap();
    let mut twin = sim.clone();
    let schedule = FaultSchedule {
        faults: scenario.faults.clone(),
    };
    let mut plant = FaultyGyros::new(sim, schedule).unwrap();
    // The checks widened to what the simulated gyros can read (as `run_closed_loop` does).
    let settings = scenario.settings.for_plant(&plant);
    let mut pipeline = MeasurementPipeline::new(settings, controller.needs()).unwrap();
    let steps = scenario.steps;
    controller.reset();
    let mut out = Vec::with_capacity(steps);
    let mut out_k = controller.first_command();
    for k in 0..steps {
        let u = out_k.pwm;
        assert!(u.is_finite() && (40.0..=60.0).contains(&u), "step {k}: {u}");
        pipeline.note_command(u);
        let healthy = twin.step(u).unwrap();
        let readings = tamper(k, plant.step(u).unwrap());
        // The base reading is `y_p + y_b`: a platform fault changes `y_b` with it, which may
        // round the sum in its last bit.
        // A fault that leaves a reading equal to the healthy one by chance (a frozen reading at
        // rest) still acts on it.
        let differs = |a: f64, b: f64| !(a == b || (a - b).abs() <= 1e-9 * b.abs().max(1.0));
        let on = |g: Gyro| {
            scenario
                .faults
                .iter()
                .any(|f| f.gyro == g && f.kind != FaultKind::Spike && f.is_on(k))
        };
        let affected = [
            readings.y_p.to_bits() != healthy.y_p.to_bits() || on(Gyro::Platform),
            differs(readings.base_rate(), healthy.base_rate()) || on(Gyro::Base),
        ];
        let m = pipeline.update_predicted(
            readings,
            plant.sample_freshness(),
            k + 1,
            controller.predicted_platform_rate(),
        );
        let kinds = [Gyro::Platform, Gyro::Base].map(|g| m.gyro_fault(g));
        let reported = kinds.map(|k| k.is_some());
        let angle = match m.platform {
            inertial_platform::estimate::GyroEstimate::Tracking { angle_deg, .. } => angle_deg,
            inertial_platform::estimate::GyroEstimate::Calibrating => 0.0,
        };
        let theta = plant.truth().unwrap().theta_deg;
        out.push(Step {
            reported,
            affected,
            kinds,
            readings: [readings.y_p, readings.base_rate()],
            angle,
            theta,
            u,
            source: out_k.source,
        });
        out_k = controller.control(m);
    }
    out
}

/// Per gyro, the healthy readings reported.
fn false_reports(steps: &[Step]) -> [usize; 2] {
    [0, 1].map(|g| {
        steps
            .iter()
            .filter(|s| s.reported[g] && !s.affected[g])
            .count()
    })
}

fn no_tamper(_: usize, r: GyroReadings) -> GyroReadings {
    r
}

/// A fault of `kind` on `gyro` from `start_s` for `steps` control steps.
fn fault(kind: FaultKind, gyro: Gyro, start_s: f64, steps: usize) -> SensorFault {
    SensorFault::new(kind, gyro, start_s, start_s + 0.02 * steps as f64)
}

fn bias(gyro: Gyro, start_s: f64, steps: usize, magnitude: f64) -> SensorFault {
    SensorFault {
        magnitude_dps: Some(magnitude),
        ..fault(FaultKind::BiasStep, gyro, start_s, steps)
    }
}

/// Mean |true angle - gyro-integrated angle| over the steps from `from`, deg.
fn angle_offset(steps: &[Step], from: usize) -> f64 {
    let tail = &steps[from..];
    tail.iter().map(|s| (s.theta - s.angle).abs()).sum::<f64>() / tail.len() as f64
}

/// docs/reliability.md, "The reading validation": the base's jump bound, 20000 deg/s^2, is
/// "above the harshest vibration run, about 16200"; the commands accept any vibration in
/// [0, 90] deg x [0, 50] Hz. At (3 deg, 15 Hz) and (10 deg, 8 Hz) the base rate changes by up
/// to 2 A w sin(w dt / 2) = 457 and 484 deg/s per step, above the bound's 400: healthy base
/// readings are reported as jumps, 172 and 549 of 1000, and the EM-MPC, whose lock they
/// break, never acts (faults --model: mean |theta| 1.139 deg, the PID's, against 0.528 deg
/// with `max_base_acceleration_dps2 = 1e6`). Fixed: the pipeline's settings cover what the
/// simulated plant states its base can do (`MeasurementSettings::for_plant`, 1.25 times the
/// condition's peak acceleration).
#[test]
fn healthy_readings_of_a_fast_base_vibration_are_not_reported() {
    let mut reported = Vec::new();
    // (8, 4.8) is the paper's condition, where none is reported.
    for seed in 1..=2 {
        for (a, f) in [(8.0, 4.8), (3.0, 15.0), (5.0, 12.0), (10.0, 8.0)] {
            let scenario = Scenario {
                seed,
                ..Scenario::at(a, f, 1000)
            };
            let steps = run(&scenario, &mut Pid::default(), &no_tamper);
            // A gyro at its range has clipped (at (10, 8) the base rate's amplitude, 503
            // deg/s, exceeds the 500 deg/s range when the seed's scale-factor error is
            // positive): its reading repeats while the rate goes on, and a report of it is no
            // false one. Never out of range: the gyro gave it.
            assert!(
                steps
                    .iter()
                    .all(|s| !s.kinds.contains(&Some(ReadingFaultKind::OutOfRange))),
                "{a} {f} {seed}"
            );
            let false_reports = [0, 1].map(|g| {
                steps
                    .iter()
                    .filter(|s| s.reported[g] && !s.affected[g] && s.readings[g].abs() < 500.0)
                    .count()
            });
            if false_reports != [0, 0] {
                reported.push(((a, f), seed, false_reports));
            }
        }
    }
    assert!(
        reported.is_empty(),
        "((A, f), seed, healthy [platform, base] readings reported): {reported:?}"
    );
}

/// docs/reliability.md, "A fault during the bias calibration": "a bad or missing reading uses
/// up its calibration slot without entering the bias". The very first reading has no
/// predecessor to jump from, so a platform reading of 600 deg/s, 1e4 deg/s or f64::MAX
/// (beyond the gyro's +-500 deg/s range, `GyroParams::range`) passes, enters the bias, and the
/// gyro-integrated angle runs away: 815 deg mean |gyro angle| and 14.5 deg mean |theta| with
/// the PID (`simulate --config d2_first_reading.toml`, 0.715 deg when the same reading is the
/// second one); the next two healthy readings are reported as jumps. Fixed: a reading beyond
/// `ReadingValidation::gyro_range_dps` is out of range, whatever came before it.
#[test]
fn a_first_reading_beyond_the_gyro_range_is_kept_out_of_the_calibration() {
    let mut wrong = Vec::new();
    for (a, f) in [(8.0, 4.8), (0.0, 0.0)] {
        let scenario = Scenario::at(a, f, 600);
        let clean = run(&scenario, &mut Pid::default(), &no_tamper);
        assert!(
            angle_offset(&clean, 300) < 1.0,
            "{}",
            angle_offset(&clean, 300)
        );
        for v in [600.0, -1e4, f64::MAX] {
            let tamper = move |k: usize, mut r: GyroReadings| {
                if k == 0 {
                    r.y_b += r.y_p - v;
                    r.y_p = v;
                }
                r
            };
            let steps = run(&scenario, &mut Pid::default(), &tamper);
            let false_reports = false_reports(&steps);
            let offset = angle_offset(&steps, 300);
            if !steps[0].reported[0] || false_reports != [0, 0] || offset > 2.0 {
                wrong.push(((a, f), v, steps[0].reported[0], false_reports, offset));
            }
        }
    }
    assert!(
        wrong.is_empty(),
        "((A, f), first platform reading, reported, healthy readings reported, mean |theta - gyro angle| deg): {wrong:?}"
    );
}

/// docs/reliability.md, "The reading validation": the platform reading is checked "for every
/// controller (the PID too), with a model-free one-step prediction", which reads "the last
/// two readings of either gyro". While the base reading is bad, that check is off: a
/// platform reading 100-450 deg/s off (below the 500 deg/s jump bound) on a step with a bad
/// base reading (a base NaN, or the same offset on both gyros: a common-mode glitch) is
/// accepted and integrated (lost angle 2-9 deg; `simulate --config
/// d3_spike_during_base_nan.toml`: mean |theta| 0.715 -> 3.634 deg with the PID, 0.149 ->
/// 2.587 with the EM-MPC). Alone, the same reading is reported at once.
#[test]
fn a_platform_spike_with_a_bad_base_reading_is_reported() {
    let mut missed = Vec::new();
    for plant in [PlantParams::default(), other_plant()] {
        for (a, f) in [(8.0, 4.8), (5.0, 3.2)] {
            let cases: [(&str, Vec<SensorFault>); 4] = [
                // Alone: reported (the control).
                (
                    "platform +300 alone",
                    vec![bias(Gyro::Platform, 8.0, 1, 300.0)],
                ),
                (
                    "both gyros +300",
                    vec![
                        bias(Gyro::Platform, 8.0, 1, 300.0),
                        bias(Gyro::Base, 8.0, 1, 300.0),
                    ],
                ),
                (
                    "both gyros -100",
                    vec![
                        bias(Gyro::Platform, 8.0, 1, -100.0),
                        bias(Gyro::Base, 8.0, 1, -100.0),
                    ],
                ),
                (
                    "platform +300 in a 0.2 s base NaN",
                    vec![
                        fault(FaultKind::Nan, Gyro::Base, 7.9, 10),
                        bias(Gyro::Platform, 8.0, 1, 300.0),
                    ],
                ),
            ];
            for (label, faults) in cases {
                let scenario = Scenario {
                    plant,
                    faults,
                    ..Scenario::at(a, f, 700)
                };
                let steps = run(&scenario, &mut Pid::default(), &no_tamper);
                let offset = angle_offset(&steps, 500);
                if !steps[399].reported[0] || offset > 1.0 {
                    missed.push(((a, f), label, steps[399].reported[0], offset));
                }
            }
        }
    }
    assert!(
        missed.is_empty(),
        "((A, f), fault, platform spike reported, mean |theta - gyro angle| deg): {missed:?}"
    );
}

/// docs/reliability.md, "The reading validation": a jump is a reading that "differs from the
/// gyro's last good reading by more than max_*_acceleration_dps2 x 0.02 s x (1 + unusable
/// steps since it)". After a gap the bound grows without limit: after 20 NaN readings a
/// platform reading 3000 deg/s off (6 times the gyro's +-500 deg/s range) is accepted as good
/// and integrated (60 deg lost; `simulate --config d4_far_out_after_gap.toml`: mean |theta|
/// 1.341 -> 10.171 deg with the PID, 0.205 -> 9.439 with the EM-MPC); after a 50-step dropout
/// 1e4 deg/s, after 100 NaN readings 2e4 deg/s (the base too). Fixed as the first reading's
/// case: such a reading is out of range.
#[test]
fn a_reading_beyond_the_gyro_range_after_a_gap_is_reported() {
    let mut missed = Vec::new();
    for (a, f) in [(8.0, 4.8), (0.0, 0.0)] {
        let cases: [(&str, Gyro, Vec<SensorFault>); 5] = [
            // Without a gap: reported (the control).
            (
                "platform +3000 alone",
                Gyro::Platform,
                vec![bias(Gyro::Platform, 8.0, 1, 3000.0)],
            ),
            (
                "platform NaN 20 steps, then +3000",
                Gyro::Platform,
                vec![
                    fault(FaultKind::Nan, Gyro::Platform, 7.6, 20),
                    bias(Gyro::Platform, 8.0, 1, 3000.0),
                ],
            ),
            (
                "platform dropout 50 steps, then -1e4",
                Gyro::Platform,
                vec![
                    fault(FaultKind::Dropout, Gyro::Platform, 7.0, 50),
                    bias(Gyro::Platform, 8.0, 1, -1e4),
                ],
            ),
            (
                "platform NaN 100 steps, then +2e4",
                Gyro::Platform,
                vec![
                    fault(FaultKind::Nan, Gyro::Platform, 6.0, 100),
                    bias(Gyro::Platform, 8.0, 1, 2e4),
                ],
            ),
            (
                "base NaN 100 steps, then +2e4",
                Gyro::Base,
                vec![
                    fault(FaultKind::Nan, Gyro::Base, 6.0, 100),
                    bias(Gyro::Base, 8.0, 1, 2e4),
                ],
            ),
        ];
        for (label, gyro, faults) in cases {
            let scenario = Scenario {
                faults,
                ..Scenario::at(a, f, 600)
            };
            let steps = run(&scenario, &mut Pid::default(), &no_tamper);
            if !steps[399].reported[gyro as usize] {
                missed.push(((a, f), label));
            }
        }
    }
    assert!(missed.is_empty(), "not reported: {missed:?}");
}

/// The coarse gyro's plant of `tests/faults.rs`: 4 times the quantum, twice the noise.
fn coarse_gyro_plant() -> PlantParams {
    let default = PlantParams::default();
    PlantParams {
        gyro: inertial_platform::plant::GyroParams {
            quantum: default.gyro.quantum * 4.0,
            noise_density: default.gyro.noise_density * 2.0,
            ..default.gyro
        },
        ..default
    }
}

/// What the range rule (main 5e38c45) left of D2: a first reading within the gyro's range,
/// 100-499 deg/s, while the platform rests in the quiet start and every later calibration
/// reading is near 0, entered the bias: the gyro-integrated angle ended 7.6-38 deg off the
/// true one (main e74fc42). The doc's rule is that the bias is "the mean of the good
/// readings": this one is not good, as the other 93 readings show. Its step changes spoilt the
/// calibration's noise figures too: a platform gyro stuck under vibration was reported after
/// 6 steps instead of 1. Fixed: the calibration leaves out readings beyond
/// `calibration_outlier_scales` robust spreads of its median, and their changes.
#[test]
fn a_first_reading_far_from_the_other_calibration_readings_is_kept_out_of_the_bias() {
    let mut wrong = Vec::new();
    for (a, f) in [(8.0, 4.8), (0.0, 0.0)] {
        // A stuck platform gyro at 10 s: reported as soon as with a clean calibration.
        let stuck = fault(FaultKind::Stuck, Gyro::Platform, 10.0, 50);
        let (first, after) = stuck.step_span();
        let scenario = Scenario {
            faults: vec![stuck],
            ..Scenario::at(a, f, 600)
        };
        let onset = |steps: &[Step]| (first..after).find(|&k| steps[k].reported[0]);
        let clean_onset = onset(&run(&scenario, &mut Pid::default(), &no_tamper));
        for v in [100.0, 450.0, -499.0] {
            let tamper = move |k: usize, mut r: GyroReadings| {
                if k == 0 {
                    r.y_b += r.y_p - v;
                    r.y_p = v;
                }
                r
            };
            let steps = run(&scenario, &mut Pid::default(), &tamper);
            let offset = angle_offset(&steps[..first], 300);
            let false_reports = false_reports(&steps);
            let onset = onset(&steps);
            if offset > 1.0 || false_reports != [0, 0] || onset != clean_onset {
                wrong.push(((a, f), v, offset, false_reports, onset, clean_onset));
            }
        }
    }
    assert!(
        wrong.is_empty(),
        "((A, f), first platform reading, mean |theta - gyro angle| deg, healthy readings \
         reported, stuck reported at, with a clean calibration): {wrong:?}"
    );
}

/// docs/reliability.md, the model-free prediction: a report starts "at a given reading with
/// chance at most 1e-7, the stuck rule's budget, if the spreads are honest", and
/// `tests/faults.rs` finds no clean reading reported on its 3 plants x 4 conditions. On
/// conditions it does not name, noise on, healthy platform readings are reported as
/// inconsistent (residuals of 8.0-11.2 spreads): the lighter plant at (0.5 deg, 1 Hz) under
/// the default plant's tune-pid gains (4.362, 0.0021, 0.18), 8 in 5 x 60 s (seeds 1, 3, 4;
/// `faults --config other_plant_clean.toml --amplitude 0.5 --frequency 1 --seed 1 --kp 4.362
/// --ki 0.0021 --kd 0.18`: 4 healthy readings reported, mean |theta| 0.2863 deg against 0.2546
/// with `innovation_sigmas = inf`), and the coarse gyro's plant at (2 deg, 0.3 Hz) under the
/// default PID, 6 in 3 x 30 s. A rate of about 5e-4 per step against the budget of 1e-7.
/// The cause: stick-slip (the platform breaks away from the base's stiction at a step the
/// regression cannot foresee; docs/reliability.md, D5). Fixed by the threshold that follows
/// the residuals' tail and the onset rule (`ReadingValidation::innovation_sigmas`): none
/// reported on either plant.
#[test]
fn no_healthy_platform_reading_is_reported_at_slow_vibrations() {
    let tuned = inertial_platform::control::PidGains {
        kp: 4.362,
        ki: 0.0021,
        kd: 0.18,
    };
    let mut reported = Vec::new();
    let cases = [
        (
            "lighter plant, tuned gains",
            other_plant(),
            (0.5, 1.0),
            tuned,
            1..=5,
            3000,
        ),
        (
            "coarse gyro, default PID",
            coarse_gyro_plant(),
            (2.0, 0.3),
            inertial_platform::control::PidGains::default(),
            1..=3,
            1500,
        ),
    ];
    for (label, plant, (a, f), gains, seeds, steps) in cases {
        for seed in seeds {
            let scenario = Scenario {
                plant,
                seed,
                ..Scenario::at(a, f, steps)
            };
            let mut pid = Pid::with_gains(gains).unwrap();
            let run = run(&scenario, &mut pid, &no_tamper);
            let false_reports = false_reports(&run);
            if false_reports != [0, 0] {
                reported.push((label, seed, false_reports));
            }
        }
    }
    assert!(
        reported.is_empty(),
        "(case, seed, healthy [platform, base] readings reported): {reported:?}"
    );
}

/// docs/reliability.md, the sensor faults' promise: "a stuck gyro once it has repeated for
/// longer than noise allows"; a moving gyro "can pass a value once, at a turning point". A
/// platform gyro that hands every other reading out again (a stuck fault on for 1 step, off
/// for 1 step, over 4 s under vibration: 100 readings each equal to the one before) repeats
/// far more often than a moving rate can, yet each run is a single repeat: the stuck rule
/// needs two, the replay rule starts at a lag of 2. Fixed by the CUSUM of isolated repeats
/// (`ReadingValidation`, the stuck rule): reported by its third repeat (onset at most 4
/// steps) and at least half the frozen readings, with the PID, on both plants. Not by the
/// second: on the default plant at (5, 3.2) the first two repeats' chances under the
/// model-free prediction are 1.5e-3 and 5.1e-4 (the readings are near a turning point), a
/// joint chance of 7.8e-7 that a healthy gyro reaches more often than the 1e-7 budget; the
/// third's, 3.6e-8, completes the evidence (4 steps after the onset; the other three cases
/// after 0 to 2).
#[test]
fn a_platform_gyro_repeating_every_other_reading_is_reported() {
    use inertial_platform::plant::Intermittent;
    let mut missed = Vec::new();
    for plant in [PlantParams::default(), other_plant()] {
        for (a, f) in [(8.0, 4.8), (5.0, 3.2)] {
            let half_rate = SensorFault {
                intermittent: Some(Intermittent {
                    on_s: 0.02,
                    off_s: 0.02,
                }),
                ..fault(FaultKind::Stuck, Gyro::Platform, 8.0, 200)
            };
            let (first, after) = half_rate.step_span();
            let scenario = Scenario {
                plant,
                faults: vec![half_rate],
                ..Scenario::at(a, f, 800)
            };
            let steps = run(&scenario, &mut Pid::default(), &no_tamper);
            let frozen = (first..after).filter(|&k| steps[k].affected[0]).count();
            let reported = (first..after)
                .filter(|&k| steps[k].affected[0] && steps[k].reported[0])
                .count();
            let onset = (first..after)
                .find(|&k| steps[k].reported[0])
                .map(|k| k - first);
            // Reported by its third repeat, and most repeats.
            if onset.is_none_or(|o| o > 4) || 2 * reported < frozen {
                missed.push(((a, f), onset, reported, frozen));
            }
        }
    }
    assert!(
        missed.is_empty(),
        "((A, f), onset to report, frozen readings reported, frozen readings): {missed:?}"
    );
}

/// A small model of `plant`: `collect` of 2 PID runs of 20 s at (8, 4.8), the hybrid
/// formulation with 8 trees.
fn identified(plant: PlantParams) -> inertial_platform::identify::PlatformModel {
    use inertial_platform::experiments::{CollectSettings, Condition, collect};
    use inertial_platform::identify::{
        Formulation, IdentifySettings, LoadedDataset, TreeSettings, identify,
    };
    let settings = CollectSettings {
        conditions: vec![Condition::new(8.0, 4.8)],
        seeds: vec![1, 2],
        duration_s: 20.0,
        plant,
        ..CollectSettings::default()
    };
    let data = collect(&settings, &|| {}).unwrap();
    let settings = IdentifySettings {
        formulation: Formulation::Hybrid,
        trees: TreeSettings {
            n_estimators: 8,
            ..TreeSettings::paper()
        },
        ..IdentifySettings::default()
    };
    identify(&[LoadedDataset::from_dataset(&data)], &settings)
        .unwrap()
        .model
}

/// [`identified`] for the default plant, once.
fn small_model() -> &'static inertial_platform::identify::PlatformModel {
    static MODEL: std::sync::OnceLock<inertial_platform::identify::PlatformModel> =
        std::sync::OnceLock::new();
    MODEL.get_or_init(|| identified(PlantParams::default()))
}

/// docs/reliability.md, "Deadline, guard and fallback" and `simulate --config` ("overlapping
/// faults ..., the EM-MPC's trajectory the same for 1 and 3 threads"): here every kind of
/// trouble at once, on conditions no test names. Sensor faults overlapping on both gyros, back
/// to back, in the calibration (from the first reading), 1-step ones of every visible kind, odd
/// intermittent periods, a delay, a base bias step to the end of the run; the model returning
/// NaN on 30 % of the control steps over 8 s; then rollouts slowed to 3 ms per batch against a
/// 2 ms deadline on a virtual clock for 6 s (every optimisation late). The commands (and every measurement) are bit-identical in rayon
/// pools of 1, 2, 3 and 7 threads; every command is finite and in [40, 60]; no hold lasts
/// longer than `hold_time_s` (3 steps); every handover to the PID starts at the held command
/// exactly; the MPC returns after the model's failures end; every reading changed by a
/// visible fault (non-finite, dropout, spikes above the jump bound) is reported.
#[test]
fn every_trouble_at_once_gives_the_same_commands_for_1_2_3_and_7_threads() {
    use inertial_platform::control::{CommandSource, EmMpc, EmMpcPreset, EmMpcSettings};
    use inertial_platform::plant::Intermittent;
    use sampo_core::VirtualClock;
    use sampo_core::faults::{FaultWindow, NanScope, NanSettings, SlowSettings};
    use std::sync::Arc;
    let intermittent = |f: SensorFault, on_s, off_s| SensorFault {
        intermittent: Some(Intermittent { on_s, off_s }),
        ..f
    };
    let faults = vec![
        fault(FaultKind::Nan, Gyro::Base, 0.02, 20),
        fault(FaultKind::Dropout, Gyro::Platform, 0.3, 5),
        fault(FaultKind::Nan, Gyro::Platform, 6.0, 15),
        fault(FaultKind::Stuck, Gyro::Base, 6.2, 30),
        fault(FaultKind::Dropout, Gyro::Platform, 9.0, 10),
        fault(FaultKind::Inf, Gyro::Base, 9.2, 3),
        fault(FaultKind::Inf, Gyro::Platform, 10.0, 1),
        fault(FaultKind::NegInf, Gyro::Base, 10.5, 1),
        fault(FaultKind::Dropout, Gyro::Base, 11.5, 1),
        SensorFault {
            magnitude_dps: Some(700.0),
            probability: Some(0.3),
            seed: 9,
            ..fault(FaultKind::Spike, Gyro::Platform, 12.0, 25)
        },
        intermittent(
            fault(FaultKind::Dropout, Gyro::Platform, 14.0, 100),
            0.06,
            0.14,
        ),
        intermittent(fault(FaultKind::Nan, Gyro::Base, 17.0, 50), 0.02, 0.1),
        SensorFault {
            delay_steps: Some(3),
            ..fault(FaultKind::Delay, Gyro::Platform, 20.0, 25)
        },
        bias(Gyro::Base, 22.0, 1000, 2.0),
    ];
    let scenario = Scenario {
        faults,
        seed: 2,
        ..Scenario::at(8.0, 4.8, 1300)
    };
    let settings = EmMpcSettings {
        seed: 3,
        deadline_ms: Some(2.0),
        batch_size: 32,
        ..EmMpcSettings::preset(EmMpcPreset::Tuned)
    };
    let hold_steps = (settings.hold_time_s / 0.02).round() as usize;
    let run_in = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let mut c = EmMpc::new(small_model().clone(), settings).unwrap();
            let nan = NanSettings {
                window: FaultWindow {
                    start_step: 300,
                    end_step: Some(700),
                },
                probability: 0.3,
                scope: NanScope::ControlStep,
                seed: 5,
            };
            c.set_nan_fault(Some(nan)).unwrap();
            let slow = SlowSettings {
                window: FaultWindow {
                    start_step: 750,
                    end_step: Some(1050),
                },
                delay_per_batch: std::time::Duration::from_millis(3),
                ..SlowSettings::default()
            };
            c.set_slow_fault(Some(slow), Some(Arc::new(VirtualClock::new())))
                .unwrap();
            let steps = run(&scenario, &mut c, &no_tamper);
            (steps, c.fallback_counts(), c.stats())
        })
    };
    let (steps, counts, stats) = run_in(1);
    let trace = format!("{steps:?}");
    for threads in [2, 3, 7] {
        assert!(
            format!("{:?}", run_in(threads).0) == trace,
            "{threads} threads"
        );
    }
    // The troubles happened and the guard saw them.
    assert!(counts.held_steps > 10 && counts.held_late > 0, "{counts:?}");
    assert!(
        counts.handovers >= 2 && counts.returns_to_primary >= 2,
        "{counts:?}"
    );
    assert!(
        stats.overruns > 100 && counts.overruns == stats.overruns,
        "{stats:?}"
    );
    // The gyro calibration (the first 94 readings): every controller holds its first command.
    let calibration = MeasurementSettings::default().gyro.calibration_samples;
    assert!(steps[..calibration].iter().all(|s| s.u == steps[0].u));
    let (mut hold, mut longest_hold) = (0, 0);
    for (k, pair) in steps.windows(2).enumerate().skip(calibration) {
        let (before, step) = (pair[0], pair[1]);
        hold = if step.source == CommandSource::Hold {
            hold + 1
        } else {
            0
        };
        longest_hold = longest_hold.max(hold);
        if before.source == CommandSource::Hold && step.source == CommandSource::Fallback {
            assert!(
                (step.u - before.u).abs() <= 1e-9,
                "step {}: {} after {}",
                k + 1,
                step.u,
                before.u
            );
        }
    }
    assert!(longest_hold <= hold_steps, "{longest_hold}");
    // Acting again after the model's failures and the slow rollouts, before the base bias.
    assert!(
        steps[1050..1100]
            .iter()
            .any(|s| s.source == CommandSource::Primary)
    );
    // The faults visible in the reading itself: every reading they changed reported.
    for f in &scenario.faults {
        let visible = matches!(
            f.kind,
            FaultKind::Nan
                | FaultKind::Inf
                | FaultKind::NegInf
                | FaultKind::Dropout
                | FaultKind::Spike
        );
        if !visible {
            continue;
        }
        let (first, after) = f.step_span();
        for (k, step) in steps.iter().enumerate().take(after).skip(first) {
            let g = f.gyro as usize;
            assert!(
                !step.affected[g] || step.reported[g],
                "{f:?}: step {k} not reported"
            );
        }
    }
}

/// docs/reliability.md, "Model bridge of the platform angle": through a bad platform reading
/// "the PID acts on the bridged angle otherwise", for up to `platform_bridge_s` (1 s). After a
/// platform NaN (6.0-6.3 s) that overlaps a frozen base gyro (6.2-6.8 s), a 0.2 s platform
/// dropout at 7.0 s was bridged with predictions that left the true angle 8-27 deg off the
/// gyro-integrated one for good (any two of the three faults within 1 deg). The cause: the
/// base gyro froze during the NaN at its reading from before it, and its first reading after
/// the NaN, that stale value, repeated none before it and passed, a step of up to 9 deg in the
/// base angle; the relative angle the model reads was that much off for good, its predicted
/// platform rate some 30 deg/s off, and the dropout's bridge integrated it. Fixed: a base run
/// found frozen whose first reading followed a gap takes that reading back too, replaced by
/// the vibration estimate's prediction. Checked on this test's small models, the default
/// plant and the lighter one, seeds 1 and 2, with the two controls (printed with
/// `--nocapture`).
#[test]
fn a_platform_dropout_after_a_nan_overlapping_a_frozen_base_is_bridged() {
    use inertial_platform::control::{EmMpc, EmMpcPreset, EmMpcSettings};
    let settings = EmMpcSettings {
        seed: 3,
        ..EmMpcSettings::preset(EmMpcPreset::Tuned)
    };
    let nan = fault(FaultKind::Nan, Gyro::Platform, 6.0, 15);
    let stuck = fault(FaultKind::Stuck, Gyro::Base, 6.2, 30);
    let dropout = fault(FaultKind::Dropout, Gyro::Platform, 7.0, 10);
    let lighter = identified(other_plant());
    let mut wrong = Vec::new();
    for (plant, model) in [
        (PlantParams::default(), small_model()),
        (other_plant(), &lighter),
    ] {
        for seed in 1..=2 {
            for (label, faults) in [
                ("all three", vec![nan, stuck, dropout]),
                ("without the NaN", vec![stuck, dropout]),
                ("without the frozen base", vec![nan, dropout]),
            ] {
                let scenario = Scenario {
                    plant,
                    faults,
                    seed,
                    ..Scenario::at(8.0, 4.8, 600)
                };
                let mut c = EmMpc::new(model.clone(), settings).unwrap();
                let steps = run(&scenario, &mut c, &no_tamper);
                let offset = angle_offset(&steps, 400);
                println!(
                    "inertia {}, {label}, seed {seed}: {offset:.3} deg",
                    plant.inertia
                );
                if offset > 1.0 {
                    wrong.push((plant.inertia, label, seed, offset));
                }
            }
        }
    }
    assert!(
        wrong.is_empty(),
        "(plant inertia, faults, seed, mean |theta - gyro angle| deg after 8 s): {wrong:?}"
    );
}
