#!/usr/bin/env bash
# Exactness (against an exhaustive search) and speed of `ckmeans` 2.2.0 versus sampo-core's
# KMeans1d, on seeded random data. Builds in its own target dir; prints a small table.
set -euo pipefail
cd "$(dirname "$0")"
cargo run --release --quiet
