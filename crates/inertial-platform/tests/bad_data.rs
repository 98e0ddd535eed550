//! Bad training data: each way a dataset can be wrong gives a typed error naming the line and
//! column (or the run, the dataset, the plant parameter), or a documented treatment recorded in
//! the model (`TrainingRecord::constant_features`). The files are built in memory and read by
//! `parse_dataset`, the reader `read_dataset` and the fuzz target use.
#![forbid(unsafe_code)]

use std::path::Path;
use std::sync::OnceLock;

use inertial_platform::experiments::{
    CollectSettings, Condition, ControllerKind, ControllerSpec, Dataset, ExcitationSettings,
    collect,
};
use inertial_platform::identify::{
    IdentifyError, IdentifySettings, LoadedDataset, identify, parse_dataset,
};
use inertial_platform::plant::{NoiseSettings, PlantParams};
use inertial_platform::report::csv::write_dataset;
use inertial_platform::report::metadata::DatasetMetadata;

fn settings(seeds: Vec<u64>, duration_s: f64) -> CollectSettings {
    CollectSettings {
        conditions: vec![Condition::new(6.0, 4.8)],
        seeds,
        duration_s,
        ..CollectSettings::default()
    }
}

/// Two 4 s PID runs (one trained on, one held out).
fn dataset() -> &'static Dataset {
    static DATA: OnceLock<Dataset> = OnceLock::new();
    DATA.get_or_init(|| collect(&settings(vec![1, 2], 4.0), &|| {}).unwrap())
}

/// The two files of `dataset`.
fn files(dataset: &Dataset) -> (String, String) {
    let mut csv = Vec::new();
    write_dataset(&mut csv, dataset).unwrap();
    let metadata = DatasetMetadata::new(dataset, "dataset.csv").to_json();
    (metadata, String::from_utf8(csv).unwrap())
}

fn parse(metadata: &str, csv: &str) -> Result<LoadedDataset, IdentifyError> {
    parse_dataset(Path::new("bad"), metadata.as_bytes(), csv.as_bytes())
}

/// The CSV error's line and message.
fn csv_error(result: Result<LoadedDataset, IdentifyError>) -> (usize, String) {
    match result {
        Err(IdentifyError::Csv { line, message, .. }) => (line, message),
        other => panic!("expected a CSV error, got {other:?}"),
    }
}

/// The CSV with field `column` of data row `row` (0-based) replaced by `value`.
fn with_field(csv: &str, row: usize, column: usize, value: &str) -> String {
    let mut lines: Vec<String> = csv.lines().map(str::to_owned).collect();
    let mut fields: Vec<&str> = lines[row + 1].split(',').collect();
    fields[column] = value;
    lines[row + 1] = fields.join(",");
    lines.join("\n")
}

#[test]
fn the_written_files_read_back() {
    let (metadata, csv) = files(dataset());
    let loaded = parse(&metadata, &csv).unwrap();
    assert_eq!(loaded.runs, LoadedDataset::from_dataset(dataset()).runs);
}

#[test]
fn nan_inf_and_empty_values_name_their_line_and_column() {
    let (metadata, csv) = files(dataset());
    for (column, name) in [(2, "u_pwm"), (3, "y_p_dps"), (4, "y_b_dps"), (0, "t_end_s")] {
        for value in ["NaN", "inf", "-inf", "", "1e999", "x"] {
            let (line, message) = csv_error(parse(&metadata, &with_field(&csv, 40, column, value)));
            assert_eq!(line, 42, "{message}");
            assert!(message.contains(name), "{message}");
        }
    }
}

#[test]
fn duplicate_missing_unknown_or_moved_headers_are_named() {
    let (metadata, csv) = files(dataset());
    let header = csv.lines().next().unwrap();
    let body = &csv[header.len()..];
    for (bad, expected) in [
        (
            header.replace("y_b_dps", "y_p_dps"),
            "`y_p_dps` appears twice",
        ),
        (header.replace(",seed", ""), "`seed` is missing"),
        (header.replace("k,", "step,"), "unknown column `step`"),
        (
            header.replace("y_p_dps,y_b_dps", "y_b_dps,y_p_dps"),
            "another order",
        ),
        (String::new(), "header line is empty"),
    ] {
        let (line, message) = csv_error(parse(&metadata, &format!("{bad}{body}")));
        assert_eq!(line, 1);
        assert!(message.contains(expected), "{message}");
    }
}

#[test]
fn rows_that_disagree_with_the_metadata_name_their_line() {
    let (metadata, csv) = files(dataset());
    let rows: Vec<&str> = csv.lines().collect();
    // Too few rows, too many, a short row, a step index out of order.
    let (line, message) = csv_error(parse(&metadata, &rows[..150].join("\n")));
    assert!(
        message.contains("149 data rows, the metadata lists 400"),
        "{message}"
    );
    assert_eq!(line, 151);
    let extra = format!("{csv}{}\n", rows[5]);
    let (line, message) = csv_error(parse(&metadata, &extra));
    assert_eq!(
        (line, message.contains("more than the 400")),
        (402, true),
        "{message}"
    );
    let (line, message) = csv_error(parse(&metadata, &csv.replacen(",0,", ",0,0,", 1)));
    assert_eq!(line, 2, "{message}");
    let (line, message) = csv_error(parse(&metadata, &with_field(&csv, 7, 1, "8")));
    assert_eq!(line, 9);
    assert!(message.contains("k = 8, expected 7"), "{message}");
    // A row of the second run labelled with the first run's seed.
    let (line, message) = csv_error(parse(&metadata, &with_field(&csv, 250, 7, "1")));
    assert_eq!(line, 252);
    assert!(message.contains("`seed`"), "{message}");
    let (line, message) = csv_error(parse(&metadata, &with_field(&csv, 3, 5, "7")));
    assert_eq!(line, 5);
    assert!(message.contains("amplitude_deg"), "{message}");
}

#[test]
fn a_dataset_sampled_at_another_period_is_rejected() {
    let (metadata, csv) = files(dataset());
    let mut lines: Vec<String> = csv.lines().map(str::to_owned).collect();
    for line in &mut lines[1..] {
        let mut fields: Vec<String> = line.split(',').map(str::to_owned).collect();
        let k: f64 = fields[1].parse().unwrap();
        fields[0] = ((k + 1.0) * 0.01).to_string();
        *line = fields.join(",");
    }
    let (line, message) = csv_error(parse(&metadata, &lines.join("\n")));
    assert_eq!(line, 2);
    assert!(message.contains("another period"), "{message}");
}

#[test]
fn a_metadata_file_pointing_elsewhere_or_with_overlapping_runs_is_rejected() {
    let (metadata, csv) = files(dataset());
    for (from, to, expected) in [
        (
            "\"data_file\": \"dataset.csv\"",
            "\"data_file\": \"../../etc/passwd\"",
            "data_file",
        ),
        (
            "\"data_file\": \"dataset.csv\"",
            "\"data_file\": \"/etc/passwd\"",
            "data_file",
        ),
        ("\"first_row\": 200", "\"first_row\": 100", "first_row"),
        ("\"rows\": 200", "\"rows\": 18446744073709551615", "rows"),
    ] {
        assert!(metadata.contains(from), "{from}");
        match parse(&metadata.replacen(from, to, 1), &csv) {
            Err(IdentifyError::Metadata(e)) => assert!(e.to_string().contains(expected), "{e}"),
            other => panic!("{other:?}"),
        }
    }
}

fn linear_only() -> IdentifySettings {
    let mut s = IdentifySettings::default();
    s.residual.n_estimators = 0;
    s
}

fn data_error(result: Result<impl std::fmt::Debug, IdentifyError>) -> String {
    match result {
        Err(IdentifyError::Data(message)) => message,
        other => panic!("expected a data error, got {other:?}"),
    }
}

#[test]
fn datasets_of_another_plant_or_given_twice_are_rejected() {
    let (metadata, csv) = files(dataset());
    let a = parse(&metadata, &csv).unwrap();
    let message = data_error(identify(&[a.clone(), a.clone()], &linear_only()));
    assert!(message.contains("same data"), "{message}");
    let other = Dataset {
        settings: CollectSettings {
            plant: PlantParams {
                inertia: 3e-3,
                ..PlantParams::default()
            },
            ..dataset().settings.clone()
        },
        ..dataset().clone()
    };
    let b = LoadedDataset::from_dataset(&other);
    let message = data_error(identify(&[a, b], &linear_only()));
    assert!(message.contains("`plant.inertia` is 0.003"), "{message}");
}

#[test]
fn a_run_too_short_names_the_dataset_and_run() {
    let short = collect(&settings(vec![1, 2], 0.3), &|| {}).unwrap();
    let message = data_error(identify(
        &[LoadedDataset::from_dataset(&short)],
        &linear_only(),
    ));
    assert!(
        message.contains("seed 1") && message.contains("calibration"),
        "{message}"
    );
    // Shown as "cannot identify: {message}": the prefix once.
    assert!(!message.contains("cannot identify"), "{message}");
}

#[test]
fn a_constant_pwm_is_an_error_and_other_constant_features_are_recorded() {
    let hold = CollectSettings {
        controller: ControllerSpec {
            kind: ControllerKind::Hold,
            ..ControllerSpec::default()
        },
        excitation: ExcitationSettings::off(),
        ..settings(vec![1, 2], 4.0)
    };
    let data = collect(&hold, &|| {}).unwrap();
    let message = data_error(identify(
        &[LoadedDataset::from_dataset(&data)],
        &linear_only(),
    ));
    assert!(
        message.contains("`u(k)` (the PWM) is constant"),
        "{message}"
    );
    // No vibration and no noise: the base gyro reads 0, its features are constant; the fit
    // goes on and the model records them.
    let still = CollectSettings {
        conditions: vec![Condition::new(0.0, 0.0)],
        noise: NoiseSettings::OFF,
        ..settings(vec![1, 2], 4.0)
    };
    let data = collect(&still, &|| {}).unwrap();
    let fitted = identify(&[LoadedDataset::from_dataset(&data)], &linear_only()).unwrap();
    let constant = &fitted.record.constant_features;
    assert!(constant.iter().any(|n| n == "b(k)"), "{constant:?}");
    assert!(
        constant.iter().all(|n| !n.starts_with("u(")),
        "{constant:?}"
    );
    let normal = identify(&[LoadedDataset::from_dataset(dataset())], &linear_only()).unwrap();
    assert!(
        normal.record.constant_features.is_empty(),
        "{:?}",
        normal.record.constant_features
    );
}

#[path = "bad_data/hostile_csv.rs"]
mod hostile_csv;
