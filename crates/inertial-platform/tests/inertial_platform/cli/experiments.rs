//! The library side of the commands: excitation, gain jitter, settings round trips, verdicts.

use inertial_platform::control::{Controller, Pid, PidGains};
use inertial_platform::experiments::collect::jittered_gains;
use inertial_platform::experiments::{
    CollectSettings, Condition, ExcitationSettings, ExcitationSignal, Excited, TuneSettings,
    Verdict, evaluate_pid, tune_pid,
};
use inertial_platform::plant::GyroReadings;
use proptest::prelude::*;

const SEED: u64 = 20_241_212;

fn reading() -> impl Strategy<Value = f64> {
    prop_oneof![
        8 => -500.0..500.0f64,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    /// Whatever the readings and excitation, the excited PID's command is finite and in
    /// [40, 60].
    #[test]
    fn excited_pid_output_is_always_safe(
        seed in any::<u64>(),
        steps in 0.0..=10.0f64,
        noise in 0.0..=10.0f64,
        hold_min in 1usize..5,
        extra in 0usize..10,
        cutoff in 0.1..24.0f64,
        readings in proptest::collection::vec((reading(), reading()), 1..300),
    ) {
        let settings = ExcitationSettings {
            step_amplitude_pwm: steps,
            step_hold_min: hold_min,
            step_hold_max: hold_min + extra,
            noise_amplitude_pwm: noise,
            noise_cutoff_hz: cutoff,
            start_s: 0.0,
        };
        let mut controller = Excited::new(Pid::default(), settings, seed).unwrap();
        controller.reset();
        let mut feed = crate::inertial_platform::common::Feed::for_controller(&controller);
        let first = controller.first_command().pwm;
        prop_assert!(first.is_finite() && (40.0..=60.0).contains(&first));
        for (y_p, y_b) in readings {
            let pwm = controller.control(feed.next(GyroReadings { y_p, y_b })).pwm;
            prop_assert!(pwm.is_finite() && (40.0..=60.0).contains(&pwm), "{pwm}");
        }
    }

    /// Jittered gains stay within the relative band and are reproducible.
    #[test]
    fn jitter_stays_in_its_band(seed in any::<u64>(), jitter in 0.0..0.99f64) {
        let base = PidGains::default();
        let g = jittered_gains(base, jitter, seed);
        prop_assert_eq!(g, jittered_gains(base, jitter, seed));
        for (x, b) in [(g.kp, base.kp), (g.ki, base.ki), (g.kd, base.kd)] {
            prop_assert!((x / b - 1.0).abs() <= jitter + 1e-12);
        }
    }
}

#[test]
fn excitation_signal_has_the_requested_size_and_is_seeded() {
    let steps_only = ExcitationSettings {
        noise_amplitude_pwm: 0.0,
        ..ExcitationSettings::default()
    };
    let mut signal = ExcitationSignal::new(steps_only, SEED).unwrap();
    let levels: Vec<f64> = (0..5000).map(|k| signal.next(k)).collect();
    assert!(levels[..100].iter().all(|&x| x == 0.0));
    assert!(levels.iter().all(|x| x.abs() <= 2.0));
    // Levels are held between 2 and 10 steps.
    let mut run = 1;
    for w in levels[100..].windows(2) {
        if w[0] == w[1] {
            run += 1;
        } else {
            assert!(run <= 10, "level held {run} steps");
            run = 1;
        }
    }

    let noise_only = ExcitationSettings {
        step_amplitude_pwm: 0.0,
        noise_amplitude_pwm: 1.5,
        ..ExcitationSettings::default()
    };
    let mut signal = ExcitationSignal::new(noise_only, SEED).unwrap();
    let noise: Vec<f64> = (100..20_100).map(|k| signal.next(k)).collect();
    let sd = (noise.iter().map(|x| x * x).sum::<f64>() / noise.len() as f64).sqrt();
    assert!((sd / 1.5 - 1.0).abs() < 0.1, "sd {sd}");
    // Band-limited: neighbouring samples are strongly correlated (5 Hz at 50 Hz sampling).
    let lag1 = noise.windows(2).map(|w| w[0] * w[1]).sum::<f64>() / (noise.len() as f64 * sd * sd);
    assert!(lag1 > 0.4, "lag-1 correlation {lag1}");

    let mut other = ExcitationSignal::new(noise_only, SEED + 1).unwrap();
    assert_ne!(other.next(100), noise[0]);
}

#[test]
fn invalid_excitation_names_the_field() {
    let bad = ExcitationSettings {
        noise_cutoff_hz: 30.0,
        ..ExcitationSettings::default()
    };
    let err = ExcitationSignal::new(bad, 1).unwrap_err();
    assert!(
        err.to_string().contains("excitation.noise_cutoff_hz"),
        "{err}"
    );
}

#[test]
fn collect_settings_round_trip_through_json() {
    let settings = CollectSettings {
        conditions: vec![Condition::new(6.0, 4.8)],
        seeds: vec![9, 3],
        gain_jitter: 0.1,
        ..CollectSettings::default()
    };
    let json = serde_json::to_string(&settings).unwrap();
    let back: CollectSettings = serde_json::from_str(&json).unwrap();
    assert_eq!(back, settings);
    assert_eq!(CollectSettings::default().conditions.len(), 16);
    assert_eq!(CollectSettings::default().run_count(), 64);
}

#[test]
fn zero_gains_are_not_better_than_the_baseline() {
    let settings = TuneSettings {
        seeds: vec![1],
        duration_s: 6.0,
        kp_grid: vec![0.0],
        ki_grid: vec![0.0],
        kd_grid: vec![0.0],
        refine_budget: 0,
        ..TuneSettings::default()
    };
    let outcome = tune_pid(&settings).unwrap();
    assert!(outcome.best.is_none());
    assert_eq!(outcome.accepted, 0);
    assert_eq!(outcome.grid_evaluations, 1);
    // The default PID is accepted and beats the baseline.
    assert_eq!(outcome.default_pid.verdict, Verdict::Accepted);
    assert!(outcome.default_pid.mean_abs_angle_deg < outcome.baseline_hold.mean_abs_angle_deg);
}

#[test]
fn failed_atomic_write_leaves_no_file() {
    use inertial_platform::report::OutputDir;
    let path = std::env::temp_dir().join(format!(
        "inertial-platform-cli-test-{}-atomic",
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&path);
    let dir = OutputDir::prepare(&path).unwrap();
    let err = dir
        .write_atomic("data.csv", |w| {
            w.write_all(b"partial")?;
            Err(std::io::Error::other("disk full"))
        })
        .unwrap_err();
    assert!(err.to_string().contains("data.csv"), "{err}");
    assert_eq!(
        std::fs::read_dir(&path).unwrap().count(),
        0,
        "nothing left behind"
    );
    let written = dir
        .write_atomic("data.csv", |w| w.write_all(b"ok"))
        .unwrap();
    assert_eq!(std::fs::read(written).unwrap(), b"ok");
    std::fs::remove_dir_all(path).unwrap();
}

#[test]
fn integral_only_control_is_judged_unstable() {
    // Almost pure integral action oscillates with growing swings until the angle passes the
    // 20 deg divergence limit (about 65 deg here), though it also saturates: Unstable wins.
    let settings = TuneSettings {
        seeds: vec![1],
        duration_s: 8.0,
        ..TuneSettings::default()
    };
    let gains = PidGains {
        kp: 0.01,
        ki: 50.0,
        kd: 0.0,
    };
    let e = evaluate_pid(&settings, gains).unwrap();
    assert_eq!(e.verdict, Verdict::Unstable, "{e:?}");
    assert!(e.max_abs_angle_deg > settings.divergence_angle_deg);
    // The same run with a looser divergence limit is only saturating.
    let loose = TuneSettings {
        divergence_angle_deg: 1000.0,
        growth_ratio: 1000.0,
        ..settings.clone()
    };
    assert_eq!(
        evaluate_pid(&loose, gains).unwrap().verdict,
        Verdict::Saturating
    );
    // And the search never picks it.
    let search = TuneSettings {
        kp_grid: vec![0.01],
        ki_grid: vec![50.0],
        kd_grid: vec![0.0],
        refine_budget: 0,
        ..settings
    };
    assert!(tune_pid(&search).unwrap().best.is_none());
}

#[test]
fn collect_runs_any_controller() {
    use inertial_platform::control::Hold;
    use inertial_platform::experiments::collect_with;
    let settings = CollectSettings {
        conditions: vec![Condition::new(6.0, 4.8), Condition::new(4.0, 3.2)],
        seeds: vec![1, 2],
        duration_s: 1.0,
        excitation: ExcitationSettings::off(),
        ..CollectSettings::default()
    };
    let seen = std::sync::Mutex::new(Vec::new());
    let dataset = collect_with(
        &settings,
        &|run| {
            seen.lock().unwrap().push((run.condition_index, run.seed));
            // A different command per run shows the factory is called per run.
            let pwm = 50.0 + run.condition_index as f64 + 0.5 * run.seed as f64;
            Ok(Box::new(Hold::new(pwm)?))
        },
        &|| {},
    )
    .unwrap();
    assert_eq!(dataset.controller, "hold");
    let mut seen = seen.into_inner().unwrap();
    seen.sort();
    assert_eq!(seen, vec![(0, 1), (0, 2), (1, 1), (1, 2)]);
    for (i, run) in dataset.runs.iter().enumerate() {
        let expected = 50.0 + (i / 2) as f64 + 0.5 * run.seed as f64;
        assert!(run.trajectory.iter().all(|r| r.u == expected), "run {i}");
        assert_eq!(run.gains, None);
    }
    // A factory error is the run's error.
    let err = collect_with(&settings, &|_| Ok(Box::new(Hold::new(70.0)?)), &|| {}).unwrap_err();
    assert!(err.to_string().contains("pwm"), "{err}");
}

#[test]
fn runs_with_one_seed_are_decorrelated_across_conditions() {
    let conditions = vec![Condition::new(6.0, 4.8), Condition::new(8.0, 4.8)];
    let settings = CollectSettings {
        conditions: conditions.clone(),
        seeds: vec![3],
        duration_s: 1.0,
        ..CollectSettings::default()
    };
    let decorrelated = inertial_platform::experiments::collect(&settings, &|| {}).unwrap();
    let (a, b) = (&decorrelated.runs[0], &decorrelated.runs[1]);
    assert_ne!(a.run_seed, b.run_seed);
    assert_ne!(a.phase_rad, b.phase_rad);
    assert_ne!(a.gains, b.gains);
    // The run seed depends on the condition's value, not its place in the list.
    assert_eq!(settings.run_seed(conditions[1], 3), b.run_seed);
    let shared = CollectSettings {
        decorrelate_conditions: false,
        ..settings
    };
    let correlated = inertial_platform::experiments::collect(&shared, &|| {}).unwrap();
    let (a, b) = (&correlated.runs[0], &correlated.runs[1]);
    assert_eq!((a.run_seed, b.run_seed), (3, 3));
    assert_eq!(a.phase_rad, b.phase_rad);
    assert_eq!(a.gains, b.gains);
}

#[test]
fn failed_pair_write_leaves_neither_file() {
    use inertial_platform::report::OutputDir;
    use std::io::Write;
    let path = std::env::temp_dir().join(format!(
        "inertial-platform-cli-test-{}-atomic-pair",
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&path);
    let dir = OutputDir::prepare(&path).unwrap();
    let err = dir
        .write_all_atomic([
            ("dataset.csv", &mut |w: &mut dyn Write| w.write_all(b"rows")),
            ("metadata.json", &mut |w: &mut dyn Write| {
                w.write_all(b"{")?;
                Err(std::io::Error::other("disk full"))
            }),
        ])
        .unwrap_err();
    assert!(err.to_string().contains("metadata.json"), "{err}");
    assert_eq!(
        std::fs::read_dir(&path).unwrap().count(),
        0,
        "no orphan dataset"
    );
    let [data, meta] = dir
        .write_all_atomic([
            ("dataset.csv", &mut |w: &mut dyn Write| w.write_all(b"rows")),
            ("metadata.json", &mut |w: &mut dyn Write| w.write_all(b"{}")),
        ])
        .unwrap();
    assert_eq!(std::fs::read(data).unwrap(), b"rows");
    assert_eq!(std::fs::read(meta).unwrap(), b"{}");
    std::fs::remove_dir_all(path).unwrap();
}

#[test]
fn a_failed_rename_takes_back_the_files_already_renamed() {
    use inertial_platform::report::{OutputDir, Staged};
    let path = std::env::temp_dir().join(format!(
        "inertial-platform-cli-test-{}-commit-all",
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&path);
    let dir = OutputDir::prepare(&path).unwrap();
    // A non-empty directory where the second file should go: its rename fails.
    std::fs::create_dir_all(path.join("b.txt").join("inside")).unwrap();
    let mut staged = Staged::default();
    for name in ["a.txt", "b.txt", "c.txt"] {
        let temp = dir.write_temp(name, |w| w.write_all(b"x")).unwrap();
        staged.push(temp, name);
    }
    let err = dir.commit_all(staged).unwrap_err();
    assert!(err.to_string().contains("b.txt"), "{err}");
    let mut left: Vec<String> = std::fs::read_dir(&path)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    left.sort();
    assert_eq!(left, vec!["b.txt".to_owned()], "only the blocker stays");
    std::fs::remove_dir_all(path).unwrap();
}

#[test]
fn tune_pid_does_not_depend_on_the_thread_count() {
    let settings = TuneSettings {
        seeds: vec![1, 2],
        duration_s: 6.0,
        kp_grid: vec![0.5, 2.0],
        ki_grid: vec![0.25],
        kd_grid: vec![0.09, 0.18],
        refine_budget: 8,
        ..TuneSettings::default()
    };
    let with_threads = |n: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .unwrap()
            .install(|| tune_pid(&settings).unwrap())
    };
    let one = with_threads(1);
    assert!(one.best.is_some() && one.refine_evaluations > 0);
    assert_eq!(one, with_threads(3));
}
