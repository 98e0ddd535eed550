//! Replays the committed fuzz corpus (`tests/data/fuzz/<target>/`: seeds and the inputs the
//! fuzzer found interesting, minimized) through the fuzz targets' own checks
//! (`fuzz/harness.rs`) on the stable toolchain: every file must give a value or a typed error,
//! never a panic; the seeds named `valid-*` (files `collect`, `identify` and the README's
//! config write) must read, those named `bad-*` (a byte-order mark, CR-only line ends, ...)
//! must be refused. `fuzz/README.md` says how to run the fuzzers and refresh the corpus.
#![forbid(unsafe_code)]

#[path = "../fuzz/harness.rs"]
mod harness;

use std::path::PathBuf;

fn replay(target: &str, check: fn(&[u8]) -> bool) {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/fuzz")
        .join(target);
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|entry| entry.unwrap().path())
        .collect();
    files.sort();
    assert!(
        files.len() >= 10,
        "{} holds only {} inputs",
        dir.display(),
        files.len()
    );
    for file in files {
        let bytes = std::fs::read(&file).unwrap();
        let accepted = std::panic::catch_unwind(|| check(&bytes))
            .unwrap_or_else(|_| panic!("{} panicked", file.display()));
        let name = file.file_name().unwrap().to_string_lossy();
        assert!(
            accepted || !name.starts_with("valid-"),
            "the seed {} no longer reads",
            file.display()
        );
        assert!(
            !accepted || !name.starts_with("bad-"),
            "the seed {} reads, but must be refused",
            file.display()
        );
    }
}

#[test]
fn the_dataset_corpus_reads_or_fails_typed() {
    replay("dataset", harness::dataset);
}

#[test]
fn the_model_dir_corpus_reads_or_fails_typed() {
    replay("model_dir", harness::model_dir);
}

#[test]
fn the_config_corpus_parses_or_fails_typed() {
    replay("config", harness::config);
}
