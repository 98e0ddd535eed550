//! Hostile dataset files that `tests/bad_data.rs` does not name, the way a user's editor or
//! spreadsheet produces them: a byte-order mark, CRLF or CR-only line ends, quoted fields, blank
//! lines, an extra column, a header only, out-of-range numbers, true-angle columns that are
//! not numbers, a PWM the platform cannot apply, and the same data given twice in another
//! byte form. Each is a typed error naming the line and column (kept short), or the documented
//! treatment (CRLF line ends read as LF; `docs/reliability.md`, "Bad training data").

use inertial_platform::identify::{
    IdentifyError, IdentifySettings, ModelExpectations, identify, read_model, write_model,
};

use super::{csv_error, dataset, parse};

/// The metadata and CSV text of `dataset`.
fn files() -> (String, String) {
    super::files(dataset())
}

/// `csv` with field `column` of data row `row` (0-based) replaced by `value`, with the final LF
/// `collect` writes.
fn with_field(csv: &str, row: usize, column: usize, value: &str) -> String {
    super::with_field(csv, row, column, value) + "\n"
}

#[test]
fn crlf_line_ends_read_as_the_same_dataset() {
    let (metadata, csv) = files();
    let lf = parse(&metadata, &csv).unwrap();
    let crlf = parse(&metadata.replace('\n', "\r\n"), &csv.replace('\n', "\r\n")).unwrap();
    assert_eq!(crlf.runs, lf.runs);
}

#[test]
fn a_byte_order_mark_is_named_in_either_file() {
    let (metadata, csv) = files();
    let (line, message) = csv_error(parse(&metadata, &format!("\u{feff}{csv}")));
    assert_eq!(line, 1);
    assert!(message.contains("byte-order mark"), "{message}");
    match parse(&format!("\u{feff}{metadata}"), &csv) {
        Err(IdentifyError::Metadata(e)) => {
            assert!(e.to_string().contains("byte-order mark"), "{e}");
        }
        Err(other) => panic!("expected a metadata error, got {other:?}"),
        Ok(_) => panic!("expected a metadata error, the dataset was read"),
    }
}

#[test]
fn cr_only_line_ends_are_named_and_the_message_stays_short() {
    let (metadata, csv) = files();
    let (line, message) = csv_error(parse(&metadata, &csv.replace('\n', "\r")));
    assert_eq!(line, 1);
    assert!(message.contains("CR"), "{message}");
    assert!(message.len() < 400, "{} bytes: {message}", message.len());
    // One huge field is quoted shortened too.
    let long = "7".repeat(100_000);
    let (line, message) = csv_error(parse(&metadata, &with_field(&csv, 3, 3, &long)));
    assert_eq!(line, 5);
    assert!(message.contains("y_p_dps"), "{message}");
    assert!(message.len() < 400, "{} bytes", message.len());
}

#[test]
fn blank_lines_are_named_as_blank() {
    let (metadata, csv) = files();
    for (text, line) in [
        (format!("{csv}\n"), 402),
        (format!("{csv}  \r\n"), 402),
        (csv.replacen("\n0.04,", "\n\n0.04,", 1), 3),
    ] {
        let (found, message) = csv_error(parse(&metadata, &text));
        assert_eq!(found, line, "{message}");
        assert!(message.contains("empty line"), "{message}");
    }
}

#[test]
fn quotes_extra_columns_separators_and_a_header_only_name_line_and_column() {
    let (metadata, csv) = files();
    let header = csv.lines().next().unwrap();
    for (text, line, expected) in [
        (with_field(&csv, 3, 2, "\"50\""), 5, "`u_pwm` is `\"50\"`"),
        (
            csv.replacen("t_end_s", "\"t_end_s\"", 1),
            1,
            "unknown column `\"t_end_s\"`",
        ),
        (
            csv.lines().map(|l| format!("{l},x\n")).collect::<String>(),
            1,
            "unknown column `x` (column 11)",
        ),
        (csv.replace(',', ";"), 1, "unknown column"),
        (
            format!("{header}\n"),
            2,
            "0 data rows, the metadata lists 400",
        ),
        (with_field(&csv, 0, 3, "1e400"), 2, "`y_p_dps` is `1e400`"),
        (with_field(&csv, 0, 1, "-0"), 2, "`k` is `-0`"),
        (with_field(&csv, 9, 4, " 0.5"), 11, "`y_b_dps` is ` 0.5`"),
    ] {
        let (found, message) = csv_error(parse(&metadata, &text));
        assert_eq!(found, line, "{message}");
        assert!(message.contains(expected), "{message}");
    }
}

#[test]
fn true_angle_columns_are_empty_or_finite_numbers() {
    let (metadata, csv) = files();
    for (column, name) in [(8, "theta_deg"), (9, "theta_base_deg")] {
        for value in ["NaN", "inf", "1e400", "abc"] {
            let (line, message) = csv_error(parse(&metadata, &with_field(&csv, 20, column, value)));
            assert_eq!(line, 22, "{message}");
            assert!(message.contains(name), "{message}");
        }
        // Empty: the true angle was not recorded (what `collect` writes when it is unknown).
        parse(&metadata, &with_field(&csv, 20, column, "")).unwrap();
    }
}

#[test]
fn a_pwm_the_platform_cannot_apply_names_line_and_column() {
    let (metadata, csv) = files();
    for value in ["1000", "-0", "39.999", "60.001"] {
        let (line, message) = csv_error(parse(&metadata, &with_field(&csv, 30, 2, value)));
        assert_eq!(line, 32, "{message}");
        assert!(
            message.contains("`u_pwm`") && message.contains("[40, 60]"),
            "{message}"
        );
    }
    for value in ["40", "60", "50.5"] {
        parse(&metadata, &with_field(&csv, 30, 2, value)).unwrap();
    }
}

#[test]
fn the_same_runs_in_another_byte_form_are_rejected_as_given_twice() {
    let (metadata, csv) = files();
    let lf = parse(&metadata, &csv).unwrap();
    let crlf = parse(&metadata.replace('\n', "\r\n"), &csv.replace('\n', "\r\n")).unwrap();
    let mut settings = IdentifySettings::default();
    settings.residual.n_estimators = 0;
    match identify(&[lf, crlf], &settings) {
        Err(IdentifyError::Data(message)) => {
            assert!(
                message.contains("twice") && message.contains("seed 1"),
                "{message}"
            );
        }
        Err(other) => panic!("expected a data error, got {other:?}"),
        Ok(_) => panic!("expected a data error, a model was fitted"),
    }
}

#[test]
fn a_byte_order_mark_in_model_json_is_named_and_crlf_reads() {
    let (metadata, csv) = files();
    let mut settings = IdentifySettings::default();
    settings.residual.n_estimators = 0;
    let fitted = identify(&[parse(&metadata, &csv).unwrap()], &settings).unwrap();
    let dir = std::env::temp_dir().join(format!("hostile-model-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    write_model(&dir, &fitted).unwrap();
    let expect = ModelExpectations {
        formulation: None,
        plant: None,
    };
    let path = dir.join("model.json");
    let json = std::fs::read_to_string(&path).unwrap();
    std::fs::write(&path, json.replace('\n', "\r\n")).unwrap();
    read_model(&dir, expect).unwrap();
    std::fs::write(&path, format!("\u{feff}{json}")).unwrap();
    match read_model(&dir, expect) {
        Err(e @ IdentifyError::Model { .. }) => {
            assert!(e.to_string().contains("byte-order mark"), "{e}");
        }
        Err(other) => panic!("expected a model error, got {other:?}"),
        Ok(_) => panic!("expected a model error, the model was read"),
    }
    let _ = std::fs::remove_dir_all(&dir);
}
