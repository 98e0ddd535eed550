#!/usr/bin/env bash
# Measures a variant of the default pipeline (collect, then identify) for the EM-MPC targets of
# issue 9 item 7: the held-out errors `identify` prints and the closed-loop mean |theta| (deg,
# (5, 14] s, noise on, preset tuned, tune-pid's gains per condition) at (8, 4.8), (6, 4.8),
# (5, 3.2) on the grid model and at (5, 3.2) on the model identified at (8, 4.8) alone, the
# datasets made as scripts/em_mpc_table.sh makes them with the variant's extra options.
# Usage: [SEEDS="1 2 3"] [COLLECT="..."] [IDENTIFY="..."] [CONFIG=plant.toml]
#        scripts/identify_variants.sh WORKDIR NAME
# GRID_SEEDS / ONE_SEEDS: the collect seeds of the grid dataset / of the (8, 4.8) one (default
# 1,2,3,4 / 1,2,3,4,5,6, the defaults and em_mpc_table.sh's); COLLECT / IDENTIFY: extra options of every collect / identify call (default none, i.e. the
# defaults); CONFIG: a config file for every command (e.g. another plant's [plant] section).
# Prints one table row: NAME | held-out 1-step/6-step angle RMSE (grid, (8, 4.8) alone) | the four
# closed-loop figures (mean over SEEDS, then per seed).
set -euo pipefail
SEEDS=${SEEDS:-1 2 3}
W=$1 NAME=$2
COLLECT=${COLLECT:-} IDENTIFY=${IDENTIFY:-}
GRID_SEEDS=${GRID_SEEDS:-1,2,3,4} ONE_SEEDS=${ONE_SEEDS:-1,2,3,4,5,6}
cargo build --release -p inertial-platform --quiet
B=target/release/inertial-platform
CFG=()
[ -n "${CONFIG:-}" ] && CFG=(--config "$CONFIG")
mkdir -p "$W/$NAME"
V=$W/$NAME
gains() {
  local a=${1%%:*} f=${1##*:} file="$W/tune-${1/:/-}.json"
  [ -s "$file" ] || $B tune-pid "${CFG[@]}" --amplitude "$a" --frequency "$f" --json 2>/dev/null | tail -1 > "$file"
  python3 - "$file" <<'PY'
import json, sys
g = json.load(open(sys.argv[1]))["outcome"]["best"]["gains"]
print(f"--kp {g['kp']} --ki {g['ki']} --kd {g['kd']}")
PY
}
# shellcheck disable=SC2086
{
  [ -d "$V/pid" ] || $B collect "${CFG[@]}" --seeds "$GRID_SEEDS" $COLLECT --out "$V/pid" > /dev/null
  [ -d "$V/pid-8" ] || $B collect "${CFG[@]}" --conditions 8:4.8 --seeds "$ONE_SEEDS" --duration 30 $COLLECT --out "$V/pid-8" > /dev/null
  [ -d "$V/hybrid" ] || $B identify "${CFG[@]}" --data "$V/pid" --out "$V/hybrid" $IDENTIFY > "$V/hybrid.txt"
  [ -d "$V/hybrid-8" ] || $B identify "${CFG[@]}" --data "$V/pid-8" --out "$V/hybrid-8" $IDENTIFY > "$V/hybrid-8.txt"
}
heldout() { awk '/^  held out /{print $6 "/" $11}' "$1"; }
cell() { # condition model
  local c=$1 model=$2 a=${1%%:*} f=${1##*:} vals=""
  for s in $SEEDS; do
    vals+=" $($B simulate "${CFG[@]}" --amplitude "$a" --frequency "$f" --seed "$s" $(gains "$c") \
      --controller em-mpc --model "$model" --preset tuned --json | tail -1 \
      | python3 -c 'import json,sys; print("%.4f" % json.load(sys.stdin)["mean_abs_angle_deg"])')"
  done
  python3 -c 'import sys; v=[float(x) for x in sys.argv[1:]]; print("%.4f (%s)" % (sum(v)/len(v), " ".join(sys.argv[1:])))' $vals
}
echo "| $NAME | $(heldout "$V/hybrid.txt"), $(heldout "$V/hybrid-8.txt") | $(cell 8:4.8 "$V/hybrid") | $(cell 6:4.8 "$V/hybrid") | $(cell 5:3.2 "$V/hybrid") | $(cell 5:3.2 "$V/hybrid-8") |"
