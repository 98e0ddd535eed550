//! Files written by sampo-trees, and what LightGBM 4.7 predicted after loading them.
//!
//! The committed `written_*.txt` files are regenerated here from their seeds and must match byte
//! for byte; LightGBM's predictions on them (`scripts/lightgbm_fixtures.py check-written`) are
//! committed as `written_*.pred.csv`. To regenerate after a deliberate format change:
//! `SAMPO_BLESS=1 cargo test -p sampo-trees --release --test sampo_trees written`, then run the
//! check script on each file (see the script's doc).

use sampo_trees::lightgbm::{G17, read_model, write_model};

use super::common::{data_file, read_features, read_predictions};
use super::random_model::{random_ensemble, random_rows};

/// (file stem, seed, objective, average_output)
const WRITTEN: [(&str, u64, &str, bool); 2] = [
    ("written_regression", 11, "regression", false),
    ("written_binary_average", 12, "binary sigmoid:0.5", true),
];

/// Rewrite the committed model and input files (only with `SAMPO_BLESS` set).
fn bless() {
    for (stem, seed, objective, average_output) in WRITTEN {
        let model = random_ensemble(seed, 40, objective, average_output);
        std::fs::write(
            data_file(&format!("{stem}.txt")),
            write_model(&model).unwrap(),
        )
        .unwrap();
        let mut csv = model.feature_names.join(",") + "\n";
        for row in random_rows(seed + 100, &model, 3000) {
            let fields: Vec<String> = row
                .iter()
                .map(|&x| {
                    if x.is_nan() {
                        String::new()
                    } else {
                        G17(x).to_string()
                    }
                })
                .collect();
            csv += &(fields.join(",") + "\n");
        }
        std::fs::write(data_file(&format!("{stem}.input.csv")), csv).unwrap();
    }
}

#[test]
fn lightgbm_predicts_files_we_wrote_bit_identically() {
    if std::env::var_os("SAMPO_BLESS").is_some() {
        bless();
    }
    for (stem, seed, objective, average_output) in WRITTEN {
        let model = random_ensemble(seed, 40, objective, average_output);
        let text = write_model(&model).unwrap();
        let committed = std::fs::read_to_string(data_file(&format!("{stem}.txt"))).unwrap();
        assert!(
            text == committed,
            "{stem}.txt is not what the writer produces now"
        );
        let read_back = read_model(committed.as_bytes()).unwrap();
        assert_eq!(read_back, model, "{stem}");

        let (_, rows) = read_features(&format!("{stem}.input.csv"));
        let lightgbm = read_predictions(&format!("{stem}.pred.csv"));
        assert_eq!(rows.len(), lightgbm.len());
        for (i, (row, &(raw, pred))) in rows.iter().zip(&lightgbm).enumerate() {
            let sum = model.trees.iter().fold(0.0, |s, t| s + t.predict_row(row));
            assert_eq!(
                sum.to_bits(),
                raw.to_bits(),
                "{stem} row {i}: raw {sum} vs {raw}"
            );
            let ours = model.predict_row(row);
            assert_eq!(
                ours.to_bits(),
                pred.to_bits(),
                "{stem} row {i}: {ours} vs {pred}"
            );
        }
    }
}
