//! Feature CSV parsing (the `predict` example's input).

use sampo_trees::lightgbm::{read_feature_csv, read_model_file};
use sampo_trees::{Defect, Error};

use super::common::{FIXTURES, data_file, read_features};

fn names(list: &[&str]) -> Vec<String> {
    list.iter().map(|s| s.to_string()).collect()
}

#[test]
fn fixture_inputs_parse_to_the_same_rows() {
    for name in FIXTURES {
        let model = read_model_file(data_file(&format!("{name}.txt"))).unwrap();
        let text = std::fs::read_to_string(data_file(&format!("{name}.input.csv"))).unwrap();
        let flat = read_feature_csv(&text, &model.feature_names, true).unwrap();
        let (_, rows) = read_features(&format!("{name}.input.csv"));
        let expected: Vec<u64> = rows.iter().flatten().map(|x| x.to_bits()).collect();
        let got: Vec<u64> = flat.iter().map(|x| x.to_bits()).collect();
        assert!(got == expected, "{name}");
    }
}

#[test]
fn columns_are_matched_by_name_or_taken_in_order() {
    let features = names(&["a", "b"]);
    let rows = read_feature_csv("b, id ,a\r\n1,x1,2\r\n\r\n,x2,-0\r\n", &features, false);
    assert!(rows.is_err(), "without header the first line is data");
    let rows = read_feature_csv("b,id,a\r\n1,9,2\r\n\r\n,9,-0\r\n", &features, true).unwrap();
    assert_eq!(rows[..3], [2.0, 1.0, -0.0]);
    assert!(rows[3].is_nan());
    assert_eq!(rows.len(), 4);
    let rows = read_feature_csv("1,2\n3,\n", &features, false).unwrap();
    assert_eq!(rows[..3], [1.0, 2.0, 3.0]);
    assert!(rows[3].is_nan());
}

#[test]
fn bad_csv_names_the_line_and_column() {
    let features = names(&["a", "b"]);
    let check = |text: &str, header: bool, line: usize, field: &str, kind: fn(&Defect) -> bool| {
        match read_feature_csv(text, &features, header) {
            Err(Error::FeatureCsv {
                line: l,
                field: f,
                defect,
            }) => {
                assert_eq!((l, f.as_str()), (line, field), "{text:?}");
                assert!(kind(&defect), "{text:?}: {defect:?}");
            }
            other => panic!("{text:?}: {other:?}"),
        }
    };
    check("", true, 1, "header", |d| matches!(d, Defect::Empty));
    check("a,c\n1,2\n", true, 1, "b", |d| {
        matches!(d, Defect::MissingKey)
    });
    check("a,b,a\n", true, 1, "a", |d| {
        matches!(d, Defect::DuplicateKey)
    });
    check("a,b\n1,2\n1,zz\n", true, 3, "b", |d| {
        matches!(d, Defect::BadNumber(..))
    });
    check("a,b\n1,2\n1,2,3\n", true, 3, "row", |d| {
        matches!(
            d,
            Defect::Count {
                expected: 2,
                found: 3
            }
        )
    });
    check("1\n", false, 1, "row", |d| {
        matches!(d, Defect::Count { .. })
    });
    check("1,2\n3,?\n", false, 2, "column 1", |d| {
        matches!(d, Defect::BadNumber(..))
    });
}

/// A UTF-8 byte-order mark (spreadsheets write one before "UTF-8 CSV" files) is not part of the
/// first column's name.
#[test]
fn a_byte_order_mark_is_skipped() {
    let features = names(&["a", "b"]);
    let rows = read_feature_csv("\u{feff}a,b\n1,2\n", &features, true).unwrap();
    assert_eq!(rows, [1.0, 2.0]);
    let rows = read_feature_csv("\u{feff}1,2\n", &features, false).unwrap();
    assert_eq!(rows, [1.0, 2.0]);
}

/// The audit fixtures' inputs (odd feature names such as `tab\there`, 600 columns) parse to
/// the rows the tests read.
#[test]
fn audit_inputs_parse_by_name() {
    for name in ["odd_feature_names", "many_features_600", "categorical_100"] {
        let model = read_model_file(data_file(&format!("audit/{name}.txt"))).unwrap();
        let text = std::fs::read_to_string(data_file(&format!("audit/{name}.input.csv"))).unwrap();
        let flat = read_feature_csv(&text, &model.feature_names, true).unwrap();
        let (_, rows) = read_features(&format!("audit/{name}.input.csv"));
        let expected: Vec<u64> = rows.iter().flatten().map(|x| x.to_bits()).collect();
        let got: Vec<u64> = flat.iter().map(|x| x.to_bits()).collect();
        assert!(got == expected, "{name}");
    }
}
