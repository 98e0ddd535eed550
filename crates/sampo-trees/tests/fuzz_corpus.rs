//! Replays the committed fuzz corpus (`tests/data/fuzz/<target>/`: the inputs `cargo fuzz cmin`
//! kept of a run, see `fuzz/README.md`) and the fuzzers' seeds (`fuzz/seeds/read_model/`)
//! through the fuzz targets' own checks (`fuzz/harness.rs`) on the stable toolchain: every
//! file must give a model or a typed error, never a panic, a model that reads must predict
//! finite values, write back byte-stably, and compile (or fail typed) to an evaluator that
//! predicts bit for bit what the reference evaluator does. The seeds must read, but for those
//! of a feature the reader refuses (`unsupported_*`) or of a model it must refuse
//! (`refused_*`: predictions that overflow).
#![forbid(unsafe_code)]

#[path = "../fuzz/harness.rs"]
mod harness;

use std::path::{Path, PathBuf};

/// The files of `dir` (relative to the crate), sorted; at least `min` of them.
fn files(dir: &str, min: usize) -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join(dir);
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|entry| entry.unwrap().path())
        .collect();
    files.sort();
    assert!(
        files.len() >= min,
        "{} holds only {} inputs",
        dir.display(),
        files.len()
    );
    files
}

/// Runs `check` on every file of `corpus` and of the seeds; returns how many read as a model.
fn replay(corpus: &str, check: fn(&[u8]) -> bool) -> usize {
    let mut read = 0;
    for file in files(corpus, 10) {
        let bytes = std::fs::read(&file).unwrap();
        let accepted = std::panic::catch_unwind(|| check(&bytes))
            .unwrap_or_else(|_| panic!("{} panicked", file.display()));
        read += usize::from(accepted);
    }
    for file in files("fuzz/seeds/read_model", 8) {
        let bytes = std::fs::read(&file).unwrap();
        let accepted = std::panic::catch_unwind(|| check(&bytes))
            .unwrap_or_else(|_| panic!("{} panicked", file.display()));
        let name = file.file_name().unwrap().to_string_lossy();
        assert_eq!(
            accepted,
            !(name.starts_with("unsupported_") || name.starts_with("refused_")),
            "the seed {}",
            file.display()
        );
        read += usize::from(accepted);
    }
    read
}

#[test]
fn the_read_model_corpus_reads_or_fails_typed() {
    let read = replay("tests/data/fuzz/read_model", harness::read_model);
    eprintln!("read_model: {read} inputs read as models");
    // The corpus reaches past the reader's first errors: models that read, not only refusals.
    assert!(read >= 20, "{read} inputs read");
}

#[test]
fn the_compile_predict_corpus_compiles_and_predicts_as_the_reference() {
    let read = replay("tests/data/fuzz/compile_predict", harness::compile_predict);
    eprintln!("compile_predict: {read} inputs read as models");
    assert!(read >= 20, "{read} inputs read");
}
