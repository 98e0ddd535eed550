//! An outside audit of the closed loop's promises (docs/reliability.md, issue 11 items 1, 2
//! and 6) on conditions no other test names.

use inertial_platform::control::{Controller, MeasurementPipeline, MeasurementSettings, Pid};
use inertial_platform::plant::{
    FaultKind, FaultSchedule, FaultyGyros, Gyro, GyroReadings, NoiseSettings, Plant, PlantParams,
    SensorFault, Simulator, VibrationCondition,
};

#[path = "../support/other_plant.rs"]
mod other_plant;
use other_plant::other_plant;

/// One step of a run: the verdict per gyro, whether a fault changed each gyro's reading, the
/// gyro-integrated platform angle (0 while calibrating) and the true one, deg.
#[derive(Debug, Clone, Copy)]
struct Step {
    reported: [bool; 2],
    affected: [bool; 2],
    angle: f64,
    theta: f64,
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
        }
    }
}

/// Runs `scenario` with `controller`, every command asserted finite and in [40, 60], with
/// `tamper` applied to the readings of step `k` after the faults; a reading is "affected" when
/// it differs from the healthy one bit for bit (a twin simulator fed the same commands).
fn run(
    scenario: &Scenario,
    controller: &mut dyn Controller,
    tamper: &dyn Fn(usize, GyroReadings) -> GyroReadings,
) -> Vec<Step> {
    let sim = Simulator::new(
        scenario.plant,
        scenario.condition,
        NoiseSettings::ON,
        scenario.seed,
    )
    .unwrap();
    let mut twin = sim.clone();
    let schedule = FaultSchedule {
        faults: scenario.faults.clone(),
    };
    let mut plant = FaultyGyros::new(sim, schedule).unwrap();
    let mut pipeline = MeasurementPipeline::new(scenario.settings, controller.needs()).unwrap();
    let steps = scenario.steps;
    controller.reset();
    let mut out = Vec::with_capacity(steps);
    let mut u = controller.first_command().pwm;
    for k in 0..steps {
        assert!(u.is_finite() && (40.0..=60.0).contains(&u), "step {k}: {u}");
        pipeline.note_command(u);
        let healthy = twin.step(u).unwrap();
        let readings = tamper(k, plant.step(u).unwrap());
        let affected = [
            readings.y_p.to_bits() != healthy.y_p.to_bits(),
            readings.base_rate().to_bits() != healthy.base_rate().to_bits(),
        ];
        let m = pipeline.update_predicted(
            readings,
            plant.sample_freshness(),
            k + 1,
            controller.predicted_platform_rate(),
        );
        let reported = [Gyro::Platform, Gyro::Base].map(|g| m.gyro_fault(g).is_some());
        let angle = match m.platform {
            inertial_platform::estimate::GyroEstimate::Tracking { angle_deg, .. } => angle_deg,
            inertial_platform::estimate::GyroEstimate::Calibrating => 0.0,
        };
        let theta = plant.truth().unwrap().theta_deg;
        out.push(Step {
            reported,
            affected,
            angle,
            theta,
        });
        u = controller.control(m).pwm;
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
/// with `max_base_acceleration_dps2 = 1e6`).
#[test]
#[ignore = "defect: healthy base readings of a fast vibration (3 deg at 15 Hz, 10 deg at 8 Hz) are reported as jumps"]
fn healthy_readings_of_a_fast_base_vibration_are_not_reported() {
    let mut reported = Vec::new();
    // (8, 4.8) is the paper's condition, where none is reported.
    for seed in 1..=2 {
        for (a, f) in [(8.0, 4.8), (3.0, 15.0), (10.0, 8.0)] {
            let scenario = Scenario {
                seed,
                ..Scenario::at(a, f, 1000)
            };
            let steps = run(&scenario, &mut Pid::default(), &no_tamper);
            let false_reports = false_reports(&steps);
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
/// second one); the next two healthy readings are reported as jumps.
#[test]
#[ignore = "defect: a first reading beyond the gyro's range is accepted into the bias calibration"]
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
#[ignore = "defect: a platform spike below the jump bound on a step with a bad base reading is accepted"]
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
/// 1e4 deg/s, after 100 NaN readings 2e4 deg/s (the base too).
#[test]
#[ignore = "defect: after a gap a reading far beyond the gyro's range is accepted"]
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
