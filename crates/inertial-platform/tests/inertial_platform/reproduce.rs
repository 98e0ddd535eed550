//! `reproduce` on a tiny job list: a single run, a merge of shards and runs on 1 and 2 threads
//! write byte-identical reports; bad merges, shards and existing directories are typed errors
//! that write nothing.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use inertial_platform::experiments::simulate::metric_window_for;
use inertial_platform::experiments::{CollectSettings, Condition, TuneSettings};
use inertial_platform::identify::{
    CompensationFitSettings, Formulation, IdentifySettings, TreeSettings,
};
use inertial_platform::reproduce::{
    FaultSection, FrictionChange, JOBS_FILE, PAPER_CONDITION, ReproduceError, ReproduceSettings,
    Shard, SweepSettings, merge_shards, reproduce, reproduce_shard,
};

const DURATION_S: f64 = 7.0;

/// A job list that runs in seconds but has every kind of job and row.
fn tiny() -> ReproduceSettings {
    let small_trees = TreeSettings {
        n_estimators: 4,
        num_leaves: 8,
        max_depth: None,
        learning_rate: 0.1,
        min_data_in_leaf: 20,
    };
    let collect = CollectSettings {
        conditions: vec![PAPER_CONDITION, Condition::new(5.0, 3.2)],
        seeds: vec![1, 2],
        duration_s: DURATION_S,
        ..CollectSettings::default()
    };
    ReproduceSettings {
        seeds: vec![1, 2],
        duration_s: DURATION_S,
        paper_condition_collect: CollectSettings {
            conditions: vec![PAPER_CONDITION],
            ..collect.clone()
        },
        collect,
        identify: IdentifySettings {
            trees: small_trees,
            residual: small_trees,
            ..IdentifySettings::default()
        },
        compensation: CompensationFitSettings {
            clusters: 4,
            ..CompensationFitSettings::default()
        },
        formulations: vec![Formulation::Paper],
        tune: TuneSettings {
            seeds: vec![1],
            duration_s: DURATION_S,
            metric_window: metric_window_for(DURATION_S),
            kp_grid: vec![4.0],
            ki_grid: vec![0.0625],
            kd_grid: vec![0.18],
            refine_budget: 2,
            ..TuneSettings::default()
        },
        conditions: vec![PAPER_CONDITION],
        generalisation: vec![Condition::new(5.0, 3.2)],
        friction_change: Some(FrictionChange {
            condition: PAPER_CONDITION,
            at_s: 0.5 * DURATION_S,
            scale: 1.5,
        }),
        sweeps: SweepSettings {
            iterations: 3,
            samples: vec![25],
            elites_of_sample_sweep: 20,
            elites: vec![10],
            phis: vec![0.02],
            situations_per_seed: 2,
            first_situation_s: 5.0,
        },
        timing: false,
        // 9 s runs, each fault once from 6 s (after the lock at about 4.2 s and the 2 s
        // pre-fault window).
        faults: Some(FaultSection {
            steps: 450,
            first_fault_s: 6.0,
            repeat_every_s: None,
            seed: 1,
        }),
    }
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!(
        "inertial-platform-reproduce-test-{}-{name}",
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch dir");
    dir
}

/// Every file of `dir` by name.
fn files(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    std::fs::read_dir(dir)
        .expect("report dir")
        .map(|e| {
            let e = e.expect("entry");
            (
                e.file_name().to_string_lossy().into_owned(),
                std::fs::read(e.path()).expect("file"),
            )
        })
        .collect()
}

/// Runs `f` on a pool of `threads` threads (as `RAYON_NUM_THREADS` would), its error as text.
fn with_threads<T: Send>(
    threads: usize,
    f: impl FnOnce() -> Result<T, ReproduceError> + Send,
) -> Result<T, String> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("pool")
        .install(|| f().map_err(|e| e.to_string()))
}

#[test]
fn single_run_merged_shards_and_thread_counts_write_the_same_report() {
    let root = scratch("same");
    let settings = tiny();
    let single = root.join("single");
    let report = with_threads(2, || reproduce(&settings, &single, &|_| {})).expect("single run");
    assert_eq!(report.dir, single);
    assert!(report.headline.contains("| PID, mean abs theta"));
    let one_thread = root.join("one-thread");
    with_threads(1, || reproduce(&settings, &one_thread, &|_| {})).expect("one thread");
    let shards: Vec<PathBuf> = (1..=3)
        .map(|i| {
            let dir = root.join(format!("shard-{i}"));
            let shard = Shard { index: i, count: 3 };
            with_threads(2, || reproduce_shard(&settings, shard, &dir, &|_| {})).expect("shard");
            dir
        })
        .collect();
    let merged = root.join("merged");
    // Shards in any order.
    let order = [shards[2].clone(), shards[0].clone(), shards[1].clone()];
    merge_shards(&order, &merged).expect("merge");

    let expected = files(&single);
    for name in [
        "report.md",
        "report.html",
        "results.json",
        JOBS_FILE,
        "rows.csv",
        "fig3_identification.svg",
        "fig3_identification.png",
        "fig4_control.svg",
        "fig4_control.csv",
        "fig5_learning_curves.svg",
        "fig5_learning_curves.csv",
        "fig6_generalisation.svg",
        "fig6_generalisation.png",
        "faults.csv",
        "faults.json",
    ] {
        assert!(expected.contains_key(name), "{name} missing");
    }
    assert!(
        !expected.keys().any(|n| n.starts_with('.')),
        "temporary files left"
    );
    assert!(files(&one_thread) == expected, "1 thread differs from 2");
    assert!(
        files(&merged) == expected,
        "merged shards differ from the single run"
    );

    // results.json: one object per row with exactly the fields.
    let rows: Vec<serde_json::Map<String, serde_json::Value>> =
        serde_json::from_slice(&expected["results.json"]).expect("results.json");
    let fields = [
        "experiment",
        "formulation",
        "preset",
        "controller",
        "compensation",
        "amplitude_deg",
        "frequency_hz",
        "plant_change",
        "seeds",
        "mean_abs_angle_deg",
        "mean_abs_angle_gyro_deg",
        "pwm_min",
        "pwm_max",
        "step_time_us_median",
        "step_time_us_p99",
    ];
    // control: PID, tuned, paper; formulations: paper; generalisation: the main model with
    // no, the paper's and our compensation, the grid-trained model, at (5, 3.2) and at the
    // paper's condition with the friction x1.5 from half the run.
    assert_eq!(rows.len(), 12);
    let compensations: Vec<&str> = rows[4..]
        .iter()
        .map(|r| r["compensation"].as_str().unwrap_or("-"))
        .collect();
    assert_eq!(
        compensations,
        ["none", "paper", "adaptive", "none"].repeat(2)
    );
    let changes: Vec<Option<&str>> = rows.iter().map(|r| r["plant_change"].as_str()).collect();
    assert_eq!(changes[..8], [None; 8]);
    assert_eq!(changes[8..], [Some("friction x1.5 from 3.5 s"); 4]);
    for row in &rows {
        let mut keys: Vec<&str> = row.keys().map(String::as_str).collect();
        keys.sort_unstable();
        let mut want = fields.to_vec();
        // The generalisation rows add, per seed, the run's diagnostics and the adaptive
        // compensation's state (as the `generalisation` command's rows).
        let generalisation = row["experiment"] == "generalisation";
        if generalisation {
            want.extend(["per_seed_diagnostics", "per_seed_compensation"]);
        }
        want.sort_unstable();
        assert_eq!(keys, want);
        if generalisation {
            let diagnostics = row["per_seed_diagnostics"].as_array().unwrap();
            assert_eq!(diagnostics.len(), 2, "{row:?}");
            for d in diagnostics {
                assert_eq!(d["frequency_hz"], row["frequency_hz"], "{row:?}");
                assert!(d["pwm_change_rms"].as_f64().unwrap().is_finite(), "{row:?}");
            }
            let states = row["per_seed_compensation"].as_array().unwrap();
            let adaptive = row["compensation"] == "adaptive";
            assert!(states.iter().all(|c| c.is_object() == adaptive), "{row:?}");
        }
        let angle = row["mean_abs_angle_deg"].as_f64().expect("an angle");
        assert!(angle > 0.0 && angle < 3.0, "{row:?}");
        assert!(row["step_time_us_median"].is_null(), "timing was off");
    }
    // The PID row sits beside the tuned EM-MPC's at the paper's condition, and the MPC wins.
    let angle = |i: usize| rows[i]["mean_abs_angle_deg"].as_f64().unwrap_or(f64::NAN);
    assert_eq!(rows[0]["controller"], "pid");
    assert_eq!(rows[1]["preset"], "tuned");
    assert!(
        angle(1) < angle(0),
        "EM-MPC {} vs PID {}",
        angle(1),
        angle(0)
    );

    // The fault section: every sensor fault against both controllers, the controller faults
    // against the EM-MPC, a valid command on every step, no wall-clock column.
    let faults: Vec<serde_json::Map<String, serde_json::Value>> =
        serde_json::from_slice(&expected["faults.json"]).expect("faults.json");
    let sensor = inertial_platform::experiments::FaultSettings::default_scenarios().len();
    assert_eq!(faults.len(), 2 * sensor + 2);
    for row in &faults {
        assert_eq!(row["steps"], 450, "{row:?}");
        assert_eq!(row["steps_without_valid_command"], 0, "{row:?}");
        assert_eq!(row["invalid_commands"], 0, "{row:?}");
        assert!(row["late_commands"].is_null(), "timing was off");
    }
    assert_eq!(faults[2 * sensor]["fault"], "model nan");
    assert_eq!(faults[2 * sensor]["onset_to_report_steps"], 0);
    let md = String::from_utf8(expected["report.md"].clone()).expect("utf-8");
    assert!(md.contains("## Sensor and controller faults"));
    assert_eq!(
        String::from_utf8_lossy(&expected["faults.csv"])
            .lines()
            .count(),
        faults.len() + 1
    );

    // Fig. 5: every learning curve is a real optimisation's costs (the cost is a sum of
    // squares with Q > 0 and P > 0: positive), from every recorded situation. The curves were
    // all zero when the tuned runs' 3-step forecasts were handed to the paper preset's 6-step
    // horizon: every cold plan was rejected unobserved, and still counted.
    let curves = String::from_utf8_lossy(&expected["fig5_learning_curves.csv"]).into_owned();
    let mut lines = curves.lines();
    assert_eq!(
        lines.next(),
        Some("parameter,value,iteration,mean_cost,best_cost")
    );
    let mut points = 0;
    for line in lines {
        let fields: Vec<&str> = line.split(',').collect();
        let cost = |i: usize| fields[i].parse::<f64>().unwrap_or(f64::NAN);
        assert!(cost(3).is_finite() && cost(3) > 0.0, "{line}");
        assert!(cost(4).is_finite() && cost(4) > 0.0, "{line}");
        assert!(cost(4) <= cost(3), "best above mean: {line}");
        points += 1;
    }
    // Three sweeps of one value each, three iterations.
    assert_eq!(points, 3 * 3, "{curves}");
    // Two situations per seed, two seeds: all four planned.
    let row = md
        .lines()
        .find(|l| l.starts_with("| samples | 25 |"))
        .expect("the learning-curve table");
    assert!(row.ends_with("| 4 |"), "{row}");

    // The HTML page stands alone: figures inline, nothing fetched.
    let html = String::from_utf8(expected["report.html"].clone()).expect("utf-8");
    assert_eq!(html.matches("<svg").count(), 4);
    for fetch in ["<script", "<link", "src=", "<img"] {
        assert!(!html.contains(fetch), "report.html contains {fetch}");
    }
    let _ = std::fs::remove_dir_all(&root);
}

/// A cheap shard: with 100 parts, shard 1 holds job 0 alone (a PID search).
fn cheap_shard(settings: &ReproduceSettings, index: usize, dir: &Path) {
    let shard = Shard { index, count: 100 };
    reproduce_shard(settings, shard, dir, &|_| {}).expect("shard");
}

#[test]
fn bad_merges_are_typed_errors_and_write_nothing() {
    let root = scratch("bad");
    let settings = tiny();
    let a = root.join("a");
    cheap_shard(&settings, 1, &a);
    // A missing shard: 99 of 100 missing.
    let out = root.join("out");
    match merge_shards(std::slice::from_ref(&a), &out) {
        Err(ReproduceError::MissingShards { count, missing }) => {
            assert_eq!(count, 100);
            assert_eq!(missing.len(), 99);
            assert_eq!(missing[0], 2);
        }
        other => panic!("{other:?}"),
    }
    assert!(!out.exists());
    // The same shard twice.
    let a_again = root.join("a-again");
    std::fs::create_dir_all(&a_again).expect("dir");
    std::fs::copy(a.join(JOBS_FILE), a_again.join(JOBS_FILE)).expect("copy");
    assert!(matches!(
        merge_shards(&[a.clone(), a_again], &out),
        Err(ReproduceError::DuplicateShard {
            index: 1,
            count: 100,
            ..
        })
    ));
    // A shard of other settings.
    let other = root.join("other");
    cheap_shard(
        &ReproduceSettings {
            seeds: vec![1, 2, 3],
            ..tiny()
        },
        2,
        &other,
    );
    match merge_shards(&[a.clone(), other.clone()], &out) {
        Err(ReproduceError::ShardMismatch { field, path, .. }) => {
            assert_eq!(field, "settings");
            assert_eq!(path, other);
        }
        other => panic!("{other:?}"),
    }
    // A shard of another version.
    let text = std::fs::read_to_string(a.join(JOBS_FILE)).expect("jobs.json");
    let version = format!("\"crate_version\": \"{}\"", env!("CARGO_PKG_VERSION"));
    assert!(text.contains(&version));
    let old = root.join("old");
    std::fs::create_dir_all(&old).expect("dir");
    std::fs::write(
        old.join(JOBS_FILE),
        text.replace(&version, "\"crate_version\": \"0.0.1\""),
    )
    .expect("write");
    match merge_shards(&[a.clone(), old], &out) {
        Err(ReproduceError::ShardMismatch { field, detail, .. }) => {
            assert_eq!(field, "crate version");
            assert!(detail.ends_with("this one 0.0.1"), "{detail}");
        }
        other => panic!("{other:?}"),
    }
    // Not a shard at all.
    let empty = root.join("empty");
    std::fs::create_dir_all(&empty).expect("dir");
    assert!(matches!(
        merge_shards(&[empty], &out),
        Err(ReproduceError::NotAShard { .. })
    ));
    assert!(!out.exists(), "a failed merge wrote the report");
    let leftovers: Vec<_> = std::fs::read_dir(&root)
        .expect("root")
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().starts_with('.'))
        .collect();
    assert!(
        leftovers.is_empty(),
        "temporary directories left: {leftovers:?}"
    );
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn an_existing_directory_is_refused_before_any_work_and_left_untouched() {
    let root = scratch("exists");
    let out = root.join("report");
    std::fs::create_dir_all(&out).expect("dir");
    std::fs::write(out.join("mine.txt"), b"keep").expect("write");
    let started = std::time::Instant::now();
    for result in [
        reproduce(&tiny(), &out, &|_| {}).map(|r| r.dir),
        reproduce_shard(&tiny(), Shard::WHOLE, &out, &|_| {}),
        merge_shards(std::slice::from_ref(&root), &out).map(|r| r.dir),
    ] {
        match result {
            Err(ReproduceError::OutputExists { path }) => assert_eq!(path, out),
            other => panic!("{other:?}"),
        }
    }
    // Refused at once, not after running the jobs (a generous bound: the job list takes
    // tens of seconds).
    assert!(started.elapsed().as_secs_f64() < 5.0);
    assert_eq!(files(&out).len(), 1);
    assert_eq!(std::fs::read(out.join("mine.txt")).expect("kept"), b"keep");
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn shards_parse_as_i_of_n() {
    assert_eq!(
        "2/4".parse::<Shard>().ok(),
        Some(Shard { index: 2, count: 4 })
    );
    for bad in ["0/4", "5/4", "2", "a/b", "1/0", ""] {
        assert!(
            matches!(
                bad.parse::<Shard>(),
                Err(ReproduceError::InvalidShard { .. })
            ),
            "{bad}"
        );
    }
    // Every job belongs to exactly one shard.
    let shards: Vec<Shard> = (1..=3).map(|index| Shard { index, count: 3 }).collect();
    for id in 0..20 {
        assert_eq!(shards.iter().filter(|s| s.takes(id)).count(), 1);
    }
}

#[test]
fn settings_are_checked_before_any_work() {
    let mut settings = tiny();
    settings.conditions = vec![Condition::new(5.0, 3.2)];
    let out = scratch("settings").join("report");
    match reproduce(&settings, &out, &|_| {}) {
        Err(ReproduceError::InvalidSetting(e)) => {
            assert_eq!(e.field(), "reproduce.conditions");
            assert!(e.to_string().contains("Some(Condition"), "{e}");
        }
        other => panic!("{other:?}"),
    }
    assert!(!out.exists());
    ReproduceSettings::full().validate().expect("full preset");
    ReproduceSettings::quick().validate().expect("quick preset");
}
