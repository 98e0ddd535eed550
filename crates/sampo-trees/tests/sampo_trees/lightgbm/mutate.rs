//! Mutated valid files (truncated, bytes flipped, tokens swapped or replaced, lines dropped or
//! repeated) never make the reader panic; whatever it accepts predicts finite values and writes
//! back stably.

use proptest::prelude::*;
use proptest::test_runner::RngSeed;
use sampo_trees::lightgbm::{read_model, write_model};

use super::common::data_file;

const BASES: [&str; 3] = [
    "hostile/valid_crlf.txt",
    "zero_missing.txt",
    "written_regression.txt",
];

const SPECIAL_TOKENS: [&str; 14] = [
    "-1",
    "0",
    "nan",
    "inf",
    "-inf",
    "2147483647",
    "-2147483648",
    "99999999999999",
    "1e308",
    "",
    "Tree=0",
    "=",
    "end of trees",
    "\n\n",
];

#[derive(Debug, Clone)]
enum Mutation {
    Truncate(usize),
    FlipByte(usize, u8),
    SwapTokens(usize, usize),
    ReplaceToken(usize, usize),
    DropLine(usize),
    RepeatLine(usize),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        any::<usize>().prop_map(Mutation::Truncate),
        (any::<usize>(), 1u8..=255).prop_map(|(p, m)| Mutation::FlipByte(p, m)),
        (any::<usize>(), any::<usize>()).prop_map(|(a, b)| Mutation::SwapTokens(a, b)),
        (any::<usize>(), 0..SPECIAL_TOKENS.len()).prop_map(|(a, t)| Mutation::ReplaceToken(a, t)),
        any::<usize>().prop_map(Mutation::DropLine),
        any::<usize>().prop_map(Mutation::RepeatLine),
    ]
}

/// Byte ranges of the white-space separated tokens.
fn token_spans(bytes: &[u8]) -> Vec<(usize, usize)> {
    let mut spans = Vec::new();
    let mut start = None;
    for (i, b) in bytes.iter().enumerate() {
        match (b.is_ascii_whitespace(), start) {
            (false, None) => start = Some(i),
            (true, Some(s)) => {
                spans.push((s, i));
                start = None;
            }
            _ => {}
        }
    }
    if let Some(s) = start {
        spans.push((s, bytes.len()));
    }
    spans
}

fn apply(bytes: &mut Vec<u8>, m: &Mutation) {
    if bytes.is_empty() {
        return;
    }
    match *m {
        Mutation::Truncate(p) => bytes.truncate(p % bytes.len()),
        Mutation::FlipByte(p, mask) => {
            let n = bytes.len();
            bytes[p % n] ^= mask;
        }
        Mutation::SwapTokens(a, b) => {
            let spans = token_spans(bytes);
            if spans.len() < 2 {
                return;
            }
            let (mut x, mut y) = (spans[a % spans.len()], spans[b % spans.len()]);
            if x.0 > y.0 {
                std::mem::swap(&mut x, &mut y);
            }
            if x == y {
                return;
            }
            let mut out = bytes[..x.0].to_vec();
            out.extend_from_slice(&bytes[y.0..y.1]);
            out.extend_from_slice(&bytes[x.1..y.0]);
            out.extend_from_slice(&bytes[x.0..x.1]);
            out.extend_from_slice(&bytes[y.1..]);
            *bytes = out;
        }
        Mutation::ReplaceToken(a, t) => {
            let spans = token_spans(bytes);
            if spans.is_empty() {
                return;
            }
            let (s, e) = spans[a % spans.len()];
            bytes.splice(s..e, SPECIAL_TOKENS[t].bytes());
        }
        Mutation::DropLine(l) | Mutation::RepeatLine(l) => {
            let mut lines: Vec<Vec<u8>> =
                bytes.split(|&b| b == b'\n').map(<[u8]>::to_vec).collect();
            let i = l % lines.len();
            if matches!(m, Mutation::DropLine(_)) {
                lines.remove(i);
            } else {
                let line = lines[i].clone();
                lines.insert(i, line);
            }
            *bytes = lines.join(&b'\n');
        }
    }
}

proptest! {
    // A fixed seed: the same cases on every run (failures are also kept in proptest-regressions/).
    #![proptest_config(ProptestConfig {
        cases: 384,
        rng_seed: RngSeed::Fixed(0x5A4D_0001),
        ..ProptestConfig::default()
    })]

    #[test]
    fn mutated_files_never_panic(
        base in 0..BASES.len(),
        mutations in prop::collection::vec(mutation(), 1..4),
    ) {
        let mut bytes = std::fs::read(data_file(BASES[base])).unwrap();
        for m in &mutations {
            apply(&mut bytes, m);
        }
        if let Ok(model) = read_model(&bytes) {
            let n = model.num_features();
            for value in [0.0, -0.5, 1.0, 3.0, 1e300, f64::NAN, -1e-36] {
                let prediction = model.predict(&vec![value; n]).unwrap();
                prop_assert!(prediction.is_finite());
            }
            if let Ok(text) = write_model(&model) {
                let again = read_model(text.as_bytes()).unwrap();
                prop_assert_eq!(write_model(&again).unwrap(), text);
            }
        }
    }
}
