#!/usr/bin/env bash
# The README's generalisation table (issue 10 item 3): everything from scratch (collect at
# (8, 4.8) and on the grid, identify, fit the paper's compensation, control), 3 seeds, noise on.
# Usage: scripts/generalisation_table.sh [OUTDIR] [--quick]   (about 10 minutes on 2 cores)
set -euo pipefail
OUT=${1:-target/generalisation}
shift || true
mkdir -p "$OUT"
cargo run --release -p inertial-platform --example generalisation -- --json "$OUT/rows.json" "$@" \
  | tee "$OUT/table.md"
