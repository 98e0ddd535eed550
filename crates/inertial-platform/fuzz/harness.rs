//! The checks the fuzz targets run on one input, shared with the stable regression test
//! (`tests/fuzz_corpus.rs` includes this file), so CI replays the committed corpus through
//! the checks the fuzzer ran.
//!
//! Inputs of the multi-file formats hold the files separated by NUL bytes (which neither JSON
//! nor the CSV may contain): `metadata.json NUL dataset.csv` and
//! `model.json NUL trees.txt NUL compensation.json`. Each check returns whether the input was
//! accepted (the regression test requires that of the seeds named `valid-*`).

use std::path::Path;

use inertial_platform::cli::config::ConfigFile;
use inertial_platform::cli::faults::faults_settings;
use inertial_platform::cli::generalisation::generalisation_settings;
use inertial_platform::cli::identify::identify_settings;
use inertial_platform::cli::{collect_settings, simulate_settings, tune_settings};
use inertial_platform::control::{CompensationKind, EmMpc, EmMpcSettings, PidGains};
use inertial_platform::estimate::GyroIntegratorSettings;
use inertial_platform::identify::data::check_datasets;
use inertial_platform::identify::{
    COMPENSATION_FILE, ModelExpectations, PlatformSeries, RecordedStep, parse_dataset, parse_model,
};
use sampo_core::compensation::ClusterResidual;
use sampo_core::learned::Regressor;

/// The two files of a two-file input.
pub fn split_files(data: &[u8]) -> (&[u8], &[u8]) {
    match data.iter().position(|b| *b == 0) {
        Some(i) => (&data[..i], &data[i + 1..]),
        None => (data, &[]),
    }
}

/// `metadata.json NUL dataset.csv`: a dataset or a typed error; a dataset that reads holds
/// finite values only, as many steps per run as its metadata lists, and its runs integrate;
/// `check_datasets` refuses it alone exactly when two of its runs repeat, and always twice.
pub fn dataset(data: &[u8]) -> bool {
    let (metadata, csv) = split_files(data);
    let Ok(loaded) = parse_dataset(Path::new("fuzz"), metadata, csv) else {
        return false;
    };
    assert_eq!(loaded.runs.len(), loaded.metadata.runs.len());
    for (run, meta) in loaded.runs.iter().zip(&loaded.metadata.runs) {
        assert_eq!(run.steps.len(), meta.rows);
        assert!(
            run.steps
                .iter()
                .all(|s| s.pwm.is_finite() && s.y_p.is_finite() && s.y_b.is_finite())
        );
        // Too short a run is an error, never a panic.
        let _ = PlatformSeries::from_steps(&run.steps, GyroIntegratorSettings::default());
    }
    // Alone, the dataset is refused exactly when two of its runs repeat each other (the same
    // condition, seed and steps); given twice, always (the same data file).
    let repeats = loaded.runs.iter().enumerate().any(|(i, a)| {
        loaded.runs[..i]
            .iter()
            .any(|b| a.condition == b.condition && a.seed == b.seed && a.steps == b.steps)
    });
    assert_eq!(
        check_datasets(std::slice::from_ref(&loaded)).is_err(),
        repeats
    );
    assert!(check_datasets(&[loaded.clone(), loaded]).is_err());
    true
}

/// A short recorded run for the model target: still, then a PWM step, with a slow base
/// oscillation.
fn probe_steps() -> Vec<RecordedStep> {
    (0..80)
        .map(|k| RecordedStep {
            pwm: if k < 60 { 50.0 } else { 53.0 },
            y_p: 0.1 * (k as f64 * 0.3).sin(),
            y_b: (k as f64 * 0.2).cos(),
        })
        .collect()
}

/// `FLAGS model.json NUL trees.txt NUL compensation.json`: a model or a typed error, never a
/// panic. With bit 0 of the first byte set, the target writes the real SHA-256 of the trees
/// part into `trees.sha256` first, with bit 1 that of the compensation part into
/// `compensation.sha256` (the fuzzer cannot forge a hash), so the checks behind them are
/// reached. A model that reads predicts (any value: a hostile linear part may overflow) and
/// rolls out; its paper compensation evaluates to finite cluster residuals (or a typed
/// error), assigns every PWM to a cluster, and builds an EM-MPC or gives a typed error.
pub fn model_dir(data: &[u8]) -> bool {
    let Some((&flags, rest)) = data.split_first() else {
        return false;
    };
    let (json, files) = split_files(rest);
    let (trees, compensation) = split_files(files);
    let mut patched = None;
    if flags & 3 != 0
        && let Ok(mut value) = serde_json::from_slice::<serde_json::Value>(json)
    {
        for (bit, key, part) in [(1, "trees", trees), (2, "compensation", compensation)] {
            if flags & bit != 0
                && let Some(entry) = value.get_mut(key).and_then(|t| t.as_object_mut())
            {
                entry.insert(
                    "sha256".to_owned(),
                    inertial_platform::identify::data::sha256_hex(part).into(),
                );
            }
        }
        patched = serde_json::to_vec(&value).ok();
    }
    let json = patched.as_deref().unwrap_or(json);
    let loaded = parse_model(
        Path::new("fuzz"),
        json,
        &mut |name| {
            Ok(if name == COMPENSATION_FILE {
                compensation.to_vec()
            } else {
                trees.to_vec()
            })
        },
        ModelExpectations::default(),
    );
    let Ok(loaded) = loaded else {
        return false;
    };
    let regressor = loaded.model.regressor();
    let n = regressor.num_features();
    for value in [0.0, 1.0, -3.0, 1e300, f64::NAN] {
        let _ = regressor.predict_row(&vec![value; n]);
    }
    if let Ok(series) =
        PlatformSeries::from_steps(&probe_steps(), GyroIntegratorSettings::default())
    {
        let _ = loaded
            .model
            .rollout_errors(&[series.recording(loaded.formulation)], 2);
    }
    if let Some(fitted) = &loaded.compensation {
        let paper = &fitted.paper;
        let mut out = vec![ClusterResidual::default(); paper.num_clusters()];
        for features in [[8.0, 4.8], [0.0, 0.0], [-1e300, 1e300]] {
            if paper.evaluate(&features, &mut out).is_ok() {
                assert!(
                    out.iter()
                        .all(|c| c.mean.is_finite() && c.std_dev.is_finite() && c.std_dev >= 0.0)
                );
            }
        }
        for pwm in [40.0, 50.0, 60.0, f64::NAN] {
            assert!(paper.clusters().assign(pwm) < paper.num_clusters());
        }
        let mut settings = EmMpcSettings::default();
        settings.compensation.kind = CompensationKind::Paper;
        let _ = EmMpc::with_compensation(loaded.model.clone(), Some(paper.clone()), settings);
    }
    true
}

/// TOML text: a config or a typed error; a config that parses gives every command's settings
/// (`simulate`, `collect`, `tune-pid`, `identify`, the EM-MPC's, `faults` with its
/// `[[faults]]` and `[validation]`, `generalisation`) or a typed error (the model directory it
/// may name is not read).
pub fn config(data: &[u8]) -> bool {
    let Ok(text) = std::str::from_utf8(data) else {
        return false;
    };
    let Ok(config) = ConfigFile::parse(text) else {
        return false;
    };
    let _ = simulate_settings(&Default::default(), &config);
    let _ = collect_settings(&Default::default(), &config);
    let _ = tune_settings(&Default::default(), &config);
    let _ = identify_settings(&Default::default(), &config.identify);
    let _ = config
        .em_mpc
        .settings(PidGains::default(), config.threads.unwrap_or(0) as u64);
    let _ = faults_settings(&Default::default(), &config);
    let _ = generalisation_settings(&Default::default(), &config);
    let _ = config.validation.validate();
    true
}
