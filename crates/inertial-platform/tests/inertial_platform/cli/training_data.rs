//! Bad training data given to `identify` as a user would (a dataset `collect` wrote, then
//! edited): each is refused with exit 2 and one line naming the file and the line and column,
//! or the metadata key. The cases the data audit of 2026-12-25 found passing the reader.

use std::path::{Path, PathBuf};

use super::common::{run, s, scratch, small_dataset, success};

/// A copy of the dataset `data` as `dir/name`, its CSV bytes through `csv` and its metadata
/// through `metadata`.
fn edited(
    data: &Path,
    name: &str,
    csv: impl FnOnce(Vec<u8>) -> Vec<u8>,
    metadata: impl FnOnce(&mut serde_json::Value),
) -> PathBuf {
    let case = data.parent().unwrap().join(name);
    std::fs::create_dir_all(&case).unwrap();
    let bytes = std::fs::read(data.join("dataset.csv")).unwrap();
    std::fs::write(case.join("dataset.csv"), csv(bytes)).unwrap();
    let mut json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(data.join("metadata.json")).unwrap()).unwrap();
    metadata(&mut json);
    std::fs::write(
        case.join("metadata.json"),
        serde_json::to_string_pretty(&json).unwrap(),
    )
    .unwrap();
    case
}

/// The CSV with field `column` (0-based) of data row `row` (0-based) replaced by `value`.
fn field(bytes: Vec<u8>, row: usize, column: usize, value: &str) -> Vec<u8> {
    let text = String::from_utf8(bytes).unwrap();
    let mut lines: Vec<String> = text.lines().map(str::to_owned).collect();
    let mut fields: Vec<&str> = lines[row + 1].split(',').collect();
    fields[column] = value;
    lines[row + 1] = fields.join(",");
    (lines.join("\n") + "\n").into_bytes()
}

/// `identify` on `case` fails with exit 2 and one line holding every one of `parts`; nothing
/// is written.
fn refused(case: &Path, parts: &[&str]) {
    let out = case.with_extension("model");
    let output = run(&["identify", "--data", s(case), "--out", s(&out)]);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(
        output.status.code(),
        Some(2),
        "{}: {stderr}",
        case.display()
    );
    assert_eq!(stderr.trim_end().lines().count(), 1, "{stderr}");
    for part in parts {
        assert!(
            stderr.contains(part),
            "{}: `{part}` not in {stderr}",
            case.display()
        );
    }
    assert!(!out.exists());
}

fn keep(_: &mut serde_json::Value) {}

#[test]
fn readings_beyond_the_gyros_range_name_their_line_and_column() {
    let dir = scratch("training-range");
    let data = small_dataset(&dir);
    // Before: accepted by the reader, then "error: nonlinear features[5] must be finite"
    // (exit 1) from the fit, naming neither file nor line.
    let case = edited(&data, "huge-yp", |b| field(b, 50, 3, "1e300"), keep);
    refused(
        &case,
        &[
            "dataset.csv` line 52",
            "`y_p_dps` is `1e300`",
            "+-500 deg/s",
            "plant.gyro.range",
        ],
    );
    // The relative reading may reach twice the range (the difference of two clipped
    // readings), no more.
    let case = edited(&data, "yb-beyond", |b| field(b, 60, 4, "-1000.5"), keep);
    refused(
        &case,
        &["dataset.csv` line 62", "`y_b_dps` is `-1000.5`", "+-1000"],
    );
    // The bound is the metadata's plant's: with a gyro range of 2000 deg/s in the metadata,
    // the same 1500 deg/s that 500 refuses is a reading (whatever the fit makes of it).
    let case = edited(&data, "yp-1500", |b| field(b, 60, 3, "1500"), keep);
    refused(&case, &["dataset.csv` line 62", "`y_p_dps` is `1500`"]);
    let case = edited(
        &data,
        "yp-1500-range-2000",
        |b| field(b, 60, 3, "1500"),
        |m| m["settings"]["plant"]["gyro"]["range"] = 2000.0.into(),
    );
    let out = dir.join("range-2000-model");
    let output = run(&["identify", "--data", s(&case), "--out", s(&out)]);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!stderr.contains("y_p_dps"), "{stderr}");
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn metadata_settings_collect_would_refuse_are_named() {
    let dir = scratch("training-settings");
    let data = small_dataset(&dir);
    // Before: each of these was identified (exit 0), the invalid plant recorded in the model.
    for (name, key, value, parts) in [
        (
            "inertia-negative",
            "inertia",
            -1.0,
            &["`settings.plant`", "inertia"][..],
        ),
        (
            "inertia-zero",
            "inertia",
            0.0,
            &["`settings.plant`", "inertia"][..],
        ),
        (
            "gyro-range-zero",
            "gyro.range",
            0.0,
            &["`settings.plant`", "gyro.range"][..],
        ),
    ] {
        let case = edited(
            &data,
            name,
            |b| b,
            |m| {
                let plant = &mut m["settings"]["plant"];
                match key.split_once('.') {
                    Some((a, b)) => plant[a][b] = value.into(),
                    None => plant[key] = value.into(),
                }
            },
        );
        let mut parts = parts.to_vec();
        parts.push("metadata.json");
        refused(&case, &parts);
    }
    let case = edited(
        &data,
        "duration-negative",
        |b| b,
        |m| m["settings"]["duration_s"] = (-3.0).into(),
    );
    refused(&case, &["metadata.json", "`settings`", "duration_s"]);
    let case = edited(
        &data,
        "amplitude-negative",
        |b| {
            String::from_utf8(b)
                .unwrap()
                .replace(",8,4.8,1,", ",-8,4.8,1,")
                .into_bytes()
        },
        |m| m["runs"][0]["condition"]["amplitude_deg"] = (-8.0).into(),
    );
    refused(
        &case,
        &["metadata.json", "`runs[0].condition`", "amplitude_deg"],
    );
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn a_byte_that_is_no_utf8_and_a_control_character_are_shown_where_they_are() {
    let dir = scratch("training-bytes");
    let data = small_dataset(&dir);
    // Before: "line 0: not UTF-8: invalid utf-8 sequence of 1 bytes from index ..."
    let case = edited(
        &data,
        "latin1",
        |b| {
            let mut b = field(b, 20, 3, "1.5X");
            let at = b.iter().position(|c| *c == b'X').unwrap();
            b[at] = 0xB5;
            b
        },
        keep,
    );
    refused(&case, &["dataset.csv` line 22", "0xB5", "not UTF-8"]);
    // Before: "`y_p_dps` is `1`, not a finite number", the NUL invisible.
    let case = edited(&data, "nul", |b| field(b, 10, 3, "1\0"), keep);
    refused(&case, &["dataset.csv` line 12", "`y_p_dps` is `1\\u{0}`"]);
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn runs_the_metadata_settings_would_not_make_are_named() {
    let dir = scratch("training-runs");
    let data = small_dataset(&dir);
    let header = |b: Vec<u8>| {
        let text = String::from_utf8(b).unwrap();
        format!("{}\n", text.lines().next().unwrap()).into_bytes()
    };
    // Before: "cannot identify: every run is held out: give more seeds per condition or lower
    // held_out_per_condition" for a dataset holding no run at all.
    let case = edited(&data, "no-run", header, |m| {
        m["runs"] = serde_json::Value::Array(Vec::new())
    });
    refused(&case, &["metadata.json", "`runs` is empty"]);
    // Before: identified (exit 0) from runs that `collect --from-metadata` would not make.
    let case = edited(
        &data,
        "seed-not-listed",
        |b| b,
        |m| m["settings"]["seeds"] = serde_json::json!([1, 7]),
    );
    refused(
        &case,
        &["metadata.json", "`runs[1].seed` 2", "`settings.seeds`"],
    );
    let case = edited(
        &data,
        "condition-not-listed",
        |b| b,
        |m| {
            m["settings"]["conditions"] =
                serde_json::json!([{"amplitude_deg": 6.0, "frequency_hz": 4.8}])
        },
    );
    refused(
        &case,
        &[
            "metadata.json",
            "`runs[0].condition` (8 deg, 4.8 Hz)",
            "`settings.conditions`",
        ],
    );
    std::fs::remove_dir_all(dir).unwrap();
}

/// A file truncated to nothing (or created and never written) is named as empty. Before:
/// "EOF while parsing a value at line 1 column 0" for `metadata.json`, "field ``: EOF while
/// parsing ..." for `model.json`, "header ``: the header line is empty" for `dataset.csv`.
#[test]
fn an_empty_file_is_named_as_empty() {
    let dir = scratch("training-empty");
    let data = small_dataset(&dir);
    let case = edited(&data, "empty-csv", |_| Vec::new(), keep);
    refused(
        &case,
        &["dataset.csv` line 1", "the file is empty (0 bytes)"],
    );
    for (name, bytes, says) in [
        ("empty-metadata", &b""[..], "the file is empty (0 bytes)"),
        (
            "blank-metadata",
            &b"\n \n"[..],
            "the file holds only white space (3 bytes)",
        ),
    ] {
        let case = edited(&data, name, |b| b, keep);
        std::fs::write(case.join("metadata.json"), bytes).unwrap();
        refused(&case, &["metadata.json", says]);
    }
    let model = dir.join("model");
    success(&run(&["identify", "--data", s(&data), "--out", s(&model)]));
    std::fs::write(model.join("model.json"), b"").unwrap();
    let output = run(&[
        "simulate",
        "--controller",
        "em-mpc",
        "--model",
        s(&model),
        "--duration",
        "1",
        "--json",
    ]);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("model.json`: the file is empty (0 bytes)"),
        "{stderr}"
    );
    std::fs::remove_dir_all(dir).unwrap();
}

/// A dataset.csv cut short inside its last row: before, a cut that left its last field a
/// shorter number (or empty: `theta_base_deg` may be) read as a whole dataset (exit 0).
#[test]
fn a_csv_cut_short_in_its_last_row_is_refused() {
    let dir = scratch("training-cut");
    let data = small_dataset(&dir);
    let rows = 300; // 2 runs of 3 s
    for (name, cut) in [("no-final-lf", 1), ("a-digit-short", 2), ("in-a-number", 6)] {
        let case = edited(
            &data,
            name,
            |mut b| {
                b.truncate(b.len() - cut);
                b
            },
            keep,
        );
        refused(
            &case,
            &[
                &format!("dataset.csv` line {}", rows + 1),
                "the file may be cut short",
            ],
        );
    }
    std::fs::remove_dir_all(dir).unwrap();
}
