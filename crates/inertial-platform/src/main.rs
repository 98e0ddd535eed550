//! The `inertial-platform` command; see `inertial-platform --help`.
#![forbid(unsafe_code)]

use std::io::Write;
use std::process::ExitCode;

use clap::Parser;
use inertial_platform::cli::{Cli, TextOutput, run};

fn main() -> ExitCode {
    let cli = Cli::parse();
    // A reader that stops early (`| head -1`) ends the text, not the run.
    let mut out = TextOutput::new(std::io::stdout().lock());
    let result = run(cli, &mut out).and_then(|()| {
        out.flush().map_err(|source| {
            inertial_platform::cli::CliError::Report(inertial_platform::report::ReportError::Io {
                action: "cannot write to",
                path: "stdout".into(),
                source,
            })
        })
    });
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // Not `eprintln!`, which panics on a closed stderr: the exit code must stay the
            // error's.
            let _ = writeln!(std::io::stderr(), "error: {e}");
            e.exit_code()
        }
    }
}
