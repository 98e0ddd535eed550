#!/bin/bash
# Side-by-side (A/B) wall-clock run of the EM-MPC step benches of two builds, in turn, with the
# load average before each, then LightGBM's timing of the same step (for the ratio).
#
# Usage (from the workspace root): scripts/ab_control_step.sh OLD_DEPS NEW_DEPS [ROUNDS]
#   OLD_DEPS, NEW_DEPS: target/release/deps directories holding both builds' control_step-* and
#   em_mpc-* bench binaries (`cargo bench -p sampo --bench control_step --no-run` and
#   `cargo bench -p inertial-platform --bench em_mpc --no-run`, e.g. with CARGO_TARGET_DIR
#   set for the old checkout).
set -euo pipefail
old=$1 new=$2 rounds=${3:-2}
root=$(pwd)
bin() { ls -t "$1"/"$2"-* | grep -v '\.d$' | head -1; }
for round in $(seq "$rounds"); do
  for v in old new; do
    d=$([ "$v" = old ] && echo "$old" || echo "$new")
    echo "== round $round $v $(date -u +%H:%M:%S) $(uptime | sed 's/.*load/load/')"
    "$(bin "$d" control_step)" --bench --warm-up-time 1 --measurement-time 3 compiled 2>&1 |
      grep -E "^control_step|time:"
    (cd "$root/crates/inertial-platform" &&
      "$(bin "$d" em_mpc)" --bench --warm-up-time 1 --measurement-time 4 2>&1 | grep -E "^em_mpc|time:")
  done
done
echo "== lightgbm $(date -u +%H:%M:%S) $(uptime | sed 's/.*load/load/')"
python3 scripts/lightgbm_control_step.py
