#!/usr/bin/env bash
# The generalisation table (docs/inertial-platform.md, "Generalisation") (issue 10 item 3): everything from scratch (collect at
# (8, 4.8) and on the grid, identify, fit the paper's compensation, control), 3 seeds, noise on,
# through `inertial-platform generalisation`, which writes OUTDIR/rows.json and OUTDIR/table.md.
# --other-plant runs it on configs/other-plant.toml (the plant of tests/any_plant.rs); every
# other argument goes to the command (e.g. --quick, --at 9:5.6,11:4, --compensation-guard off,
# --compensation-p-change 0.01, --residual-leaves 31 --residual-learning-rate 0.1).
# Usage: scripts/generalisation_table.sh [OUTDIR] [--other-plant] [OPTIONS...]
#   (--quick: 6 s on the 2-core machine at load 6.7, 2026-12-24 17:22 UTC)
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
# OUTDIR is the first argument unless that is an option (then target/generalisation).
OUT=target/generalisation
if [ $# -gt 0 ] && [ "${1#-}" = "$1" ]; then
  OUT=$1
  shift
fi
config=()
options=()
for arg in "$@"; do
  if [ "$arg" = --other-plant ]; then
    config=(--config "$root/configs/other-plant.toml")
  else
    options+=("$arg")
  fi
done
cargo run --release -p inertial-platform -- ${config[@]+"${config[@]}"} \
  generalisation --out "$OUT" ${options[@]+"${options[@]}"}
