#!/usr/bin/env bash
# Why some seeds are hard: the EM-MPC table's four rows (preset tuned on `hybrid` at (8, 4.8),
# (6, 4.8), (5, 3.2), and on `hybrid-8` at (5, 3.2)) and the PID with tune-pid's gains at the
# three conditions, one `simulate --angle-offset --json` per seed: the split of each run's
# offset (true minus gyro-integrated platform angle, mean over (5, 14] s) into the bias
# calibration, the rate sampling, the rest and the readings the measurement rejected
# (experiments::angle_offset).
# Prints per row and seed: mean |theta|, mean |gyro-integrated|, the offset and its parts (deg),
# the calibration's bias error (deg/s); then per row the means and the RMS of each part.
# Usage: [SEEDS="1 2 ... 9"] [CONFIG=plant.toml] [TUNE=DIR] [EXTRA="simulate options"] \
#        scripts/angle_offset_seeds.sh WORKDIR
# WORKDIR: a workdir of scripts/em_mpc_table.sh (its hybrid, hybrid-8 and tune-A-F.json; with
# CONFIG, files made with that config, e.g. WORKDIR/NAME of scripts/identify_variants.sh with
# TUNE=WORKDIR, where it keeps the tune-pid gains). The JSON lines go to WORKDIR/offsets (or $OUT).
set -euo pipefail
SEEDS=${SEEDS:-1 2 3 4 5 6 7 8 9}
W=${1:?usage: scripts/angle_offset_seeds.sh WORKDIR}
O=${OUT:-$W/offsets}
T=${TUNE:-$W}
C=()
[ -n "${CONFIG:-}" ] && C=(--config "$CONFIG")
cargo build --release -p inertial-platform --quiet
B=target/release/inertial-platform
mkdir -p "$O"
gains() { # tune-pid's best gains at A:F from the cache (as scripts/em_mpc_table.sh)
  local file="$T/tune-${1/:/-}.json"
  [ -s "$file" ] || $B "${C[@]}" tune-pid --amplitude "${1%%:*}" --frequency "${1##*:}" --json 2>/dev/null | tail -1 > "$file"
  python3 -c "import json,sys;g=json.load(open(sys.argv[1]))['outcome']['best']['gains'];print(f\"--kp {g['kp']} --ki {g['ki']} --kd {g['kd']}\")" "$file"
}
for row in "8:4.8 hybrid" "6:4.8 hybrid" "5:3.2 hybrid" "5:3.2 hybrid-8" "8:4.8 pid" "6:4.8 pid" "5:3.2 pid"; do
  c=${row% *} m=${row#* }
  g=$(gains "$c")
  if [ "$m" = pid ]; then ctl=(--controller pid); name="PID, tune-pid's gains"
  else ctl=(--controller em-mpc --model "$W/$m" --preset tuned); name="EM-MPC tuned, $m"; fi
  file="$O/$m-${c/:/-}.jsonl"
  : > "$file"
  for s in $SEEDS; do
    # shellcheck disable=SC2086
    $B "${C[@]}" simulate --amplitude "${c%%:*}" --frequency "${c##*:}" --seed "$s" $g \
      "${ctl[@]}" ${EXTRA:-} --angle-offset --json | tail -1 >> "$file"
  done
  echo "== $name, (${c/:/, }) ${EXTRA:-}"
  python3 - "$file" <<'EOF'
import json, sys
rs = [json.loads(line) for line in open(sys.argv[1])]
keys = ["offset_deg", "sampling_deg", "calibration_deg", "rest_deg", "measurement_deg"]
print("seed | mean abs theta | gyro-integrated | offset | sampling | calibration | rest | measurement | bias error (deg/s)")
for r in rs:
    o = r["angle_offset"]
    parts = " | ".join(f"{o[k]:+.4f}" for k in keys)
    print(f"{r['seed']} | {r['mean_abs_angle_deg']:.4f} | {r['mean_abs_angle_gyro_deg']:.4f} | {parts} | {o['bias_error_dps']:+.5f}")
n = len(rs)
mean = lambda k: sum(r[k] for r in rs) / n
rms = lambda k: (sum(r["angle_offset"][k] ** 2 for r in rs) / n) ** 0.5
parts = " | ".join(f"{rms(k):.4f}" for k in keys)
print(f"mean / RMS | {mean('mean_abs_angle_deg'):.4f} | {mean('mean_abs_angle_gyro_deg'):.4f} | {parts} | {rms('bias_error_dps'):.5f}")
EOF
done
