//! Predict with a LightGBM model file: one prediction per CSV row, on stdout.
//!
//! ```text
//! cargo run --release -p sampo-trees --example predict -- --model MODEL.txt --csv FEATURES.csv
//! ```
//!
//! - The CSV's first row is a header of column names; columns are matched by name to the
//!   model's `feature_names` (order free, extra columns such as an id are ignored, every feature
//!   must be present once). With `--no-header` there is no header row and the columns are the
//!   features in model order (exactly one column per feature).
//! - Fields are separated by `,` (no quoting); an empty field is a missing value (NaN). Blank
//!   lines are skipped.
//! - Each prediction is printed like C's `%.17g`, which reads back to the same f64, so the output
//!   can be compared bit for bit with LightGBM's (e.g. `scripts/lightgbm_fixtures.py
//!   check-written MODEL CSV OUT --expect OURS`).
//! - A bad model file or CSV prints one line `error: FILE: line N: ...` on stderr and exits
//!   with status 1, before printing anything (status 2 for bad arguments).
//!
//! The CSV rules are those of [`sampo_trees::lightgbm::read_feature_csv`].

use std::io::{BufWriter, Write};
use std::path::PathBuf;
use std::process::ExitCode;

use sampo_trees::Error;
use sampo_trees::lightgbm::{G17, read_feature_csv, read_model_file};

const USAGE: &str = "usage: predict --model MODEL.txt --csv FEATURES.csv [--no-header]";

struct Args {
    model: PathBuf,
    csv: PathBuf,
    header: bool,
}

fn parse_args() -> Result<Args, String> {
    let mut model = None;
    let mut csv = None;
    let mut header = true;
    let mut args = std::env::args_os().skip(1);
    while let Some(arg) = args.next() {
        match arg.to_str() {
            Some("--model") => model = Some(args.next().ok_or("--model needs a path")?),
            Some("--csv") => csv = Some(args.next().ok_or("--csv needs a path")?),
            Some("--no-header") => header = false,
            Some("-h" | "--help") => return Err(String::new()),
            _ => return Err(format!("unknown argument `{}`", arg.to_string_lossy())),
        }
    }
    Ok(Args {
        model: model.ok_or("--model is required")?.into(),
        csv: csv.ok_or("--csv is required")?.into(),
        header,
    })
}

fn run(args: &Args) -> Result<(), String> {
    let model = read_model_file(&args.model).map_err(|e| match e {
        Error::Io { .. } => e.to_string(),
        _ => format!("{}: {e}", args.model.display()),
    })?;
    let csv = args.csv.display();
    let bytes = std::fs::read(&args.csv).map_err(|e| format!("{csv}: {e}"))?;
    let text = String::from_utf8(bytes).map_err(|e| {
        let valid = &e.as_bytes()[..e.utf8_error().valid_up_to()];
        let line = 1 + valid.iter().filter(|&&b| b == b'\n').count();
        format!("{csv}: line {line}: invalid UTF-8")
    })?;
    let rows = read_feature_csv(&text, &model.feature_names, args.header)
        .map_err(|e| format!("{csv}: {e}"))?;

    let mut out = BufWriter::new(std::io::stdout().lock());
    // The reader guarantees at least one feature; `max(1)` keeps `chunks_exact` total anyway.
    for row in rows.chunks_exact(model.num_features().max(1)) {
        let prediction = model.predict(row).map_err(|e| e.to_string())?;
        writeln!(out, "{}", G17(prediction)).map_err(|e| format!("stdout: {e}"))?;
    }
    out.flush().map_err(|e| format!("stdout: {e}"))
}

fn main() -> ExitCode {
    let args = match parse_args() {
        Ok(args) => args,
        Err(message) => {
            if message.is_empty() {
                println!("{USAGE}");
                return ExitCode::SUCCESS;
            }
            eprintln!("error: {message}\n{USAGE}");
            return ExitCode::from(2);
        }
    };
    match run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(message) => {
            eprintln!("error: {message}");
            ExitCode::FAILURE
        }
    }
}
