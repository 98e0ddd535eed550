#!/bin/bash
# The speed targets of issues 8 and 9 on a host of any speed: the code of the day issue 8 was
# filed (commit 5add671, whose 2-feature control step took "about 164 us here" in the issue)
# and this checkout, run in turn in the same minutes. The baseline's step time here gives the
# host's speed relative to the issue's machine, so every figure of this checkout is also
# printed scaled to that machine (time x 164 / baseline), where the targets were set:
# 2 features <= 60 us, 12 features <= 0.5 ms (issue 8 item 6); the platform's `paper` preset
# on `narx-trees` <= 0.4 ms and `tuned` on one core <= 1 ms (issue 9 item 7).
#
# Usage (from the workspace root): scripts/issue_baseline_ratio.sh [ROUNDS] [BASE_DIR]
#   BASE_DIR (default target/issue-baseline) receives a worktree of 5add671 and its build
#   (about 3 minutes the first time). Needs python3 (reads criterion's estimates).
set -euo pipefail
# One worker everywhere: the steps are sequential, and two rayon workers on a shared 2-core
# machine only add the other processes' noise.
export RAYON_NUM_THREADS=1
rounds=${1:-3}
base=${2:-target/issue-baseline}
root=$(pwd)
if [ ! -d "$base/src" ]; then
  git worktree add --detach "$base" 5add671
fi
(cd "$base" && cargo bench -p sampo --bench control_step --no-run 2>&1 | tail -1)
cargo bench -p sampo --bench control_step --no-run 2>&1 | tail -1
cargo bench -p inertial-platform --bench em_mpc --no-run 2>&1 | tail -1
bin() { ls -t "$1"/target/release/deps/"$2"-* | grep -v '\.d$' | head -1; }
old=$(bin "$base" control_step)
new=$(bin "$root" control_step)
em=$(bin "$root" em_mpc)
# Criterion writes under $CARGO_TARGET_DIR/criterion: one scratch directory for every run here.
results=$(mktemp -d)
trap 'rm -rf "$results"' EXIT
# criterion's estimate of the median, in microseconds, of a bench run here (GROUP/FUNCTION).
estimate() {
  python3 -c "import json,sys; print(json.load(open(sys.argv[1]))['median']['point_estimate'] / 1e3)" \
    "$results/criterion/$1/new/estimates.json"
}
run() { CARGO_TARGET_DIR=$results "$@" --bench --warm-up-time 1 --measurement-time 3 >/dev/null 2>&1; }
# Each figure is paired with a baseline run just before it, so a change of the host's speed
# within a round (the other processes' load, the virtual machine's share) scales both.
pair() {
  local id=$1 target=$2 label=$3
  shift 3
  run "$old" 'control_step_narx_paper_2f/compiled$'
  local b t
  b=$(estimate control_step_narx_paper_2f/compiled)
  (cd crates/inertial-platform && run "$@")
  t=$(estimate "$id")
  python3 -c "import sys; t,b,g=map(float,sys.argv[1:4]); print(f'  {sys.argv[4]:<32} {t:8.1f} us here, baseline {b:6.1f} us ({t/b:5.3f} of it): {t*164/b:7.1f} us on the issue machine (target {g:.0f})')" \
    "$t" "$b" "$target" "$label"
}
for round in $(seq "$rounds"); do
  echo "== round $round $(date -u +%H:%M:%S) $(uptime | sed 's/.*load/load/')"
  pair control_step_narx_paper_2f/compiled 60 "2 features" "$new" 'control_step_narx_paper_2f/compiled$'
  pair control_step_narx_paper_12f/compiled 500 "12 features" "$new" 'control_step_narx_paper_12f/compiled$'
  pair control_step_narx_paper_12f/compiled_closed_loop 500 "12 features, closed loop" \
    "$new" 'control_step_narx_paper_12f/compiled_closed_loop'
  pair em_mpc_step/paper_preset_narx_trees_64 400 "platform paper preset, one core" "$em" paper
  pair em_mpc_step/tuned_preset_hybrid 1000 "platform tuned preset, one core" "$em" tuned
done
