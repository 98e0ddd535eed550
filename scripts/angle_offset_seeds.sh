#!/usr/bin/env bash
# Why some seeds are hard: the EM-MPC table's four rows (preset tuned on `hybrid` at (8, 4.8),
# (6, 4.8), (5, 3.2), and on `hybrid-8` at (5, 3.2)), one `simulate --out` per seed, and the
# angle_offset example's split of each run's offset (true minus gyro-integrated platform angle,
# mean over (5, 14] s) into the rate sampling, the bias calibration and the rest.
# Prints per row and seed: mean |theta|, mean |gyro-integrated|, the offset and its parts (deg),
# the calibration's bias error (deg/s); then per row the means and the RMS of each part.
# Usage: [SEEDS="1 2 ... 9"] [CONFIG=plant.toml] [EXTRA="simulate options"] \
#        scripts/angle_offset_seeds.sh WORKDIR
# WORKDIR: a workdir of scripts/em_mpc_table.sh (its hybrid, hybrid-8 and tune-A-F.json; with
# CONFIG, files made with that config, e.g. WORKDIR/NAME of scripts/identify_variants.sh with
# TUNE=WORKDIR, where it keeps the tune-pid gains). The runs go to WORKDIR/offsets (or $OUT).
set -euo pipefail
SEEDS=${SEEDS:-1 2 3 4 5 6 7 8 9}
W=${1:?usage: scripts/angle_offset_seeds.sh WORKDIR}
O=${OUT:-$W/offsets}
T=${TUNE:-$W}
C=()
[ -n "${CONFIG:-}" ] && C=(--config "$CONFIG")
cargo build --release -p inertial-platform --quiet --bin inertial-platform --example angle_offset
B=target/release/inertial-platform
E=target/release/examples/angle_offset
mkdir -p "$O"
gains() { # tune-pid's best gains at A:F from the workdir's cache (as scripts/em_mpc_table.sh)
  local file="$T/tune-${1/:/-}.json"
  [ -s "$file" ] || $B "${C[@]}" tune-pid --amplitude "${1%%:*}" --frequency "${1##*:}" --json 2>/dev/null | tail -1 > "$file"
  python3 -c "import json,sys;g=json.load(open(sys.argv[1]))['outcome']['best']['gains'];print(f\"--kp {g['kp']} --ki {g['ki']} --kd {g['kd']}\")" "$file"
}
for row in "8:4.8 hybrid" "6:4.8 hybrid" "5:3.2 hybrid" "5:3.2 hybrid-8"; do
  c=${row% *} m=${row#* }
  g=$(gains "$c")
  dirs=()
  for s in $SEEDS; do
    d="$O/$m-${c/:/-}-$s"
    # shellcheck disable=SC2086
    $B "${C[@]}" simulate --amplitude "${c%%:*}" --frequency "${c##*:}" --seed "$s" $g \
      --controller em-mpc --model "$W/$m" --preset tuned ${EXTRA:-} --out "$d" > /dev/null 2> "$d.log" \
      || { cat "$d.log" >&2; exit 1; }
    dirs+=("$d")
  done
  echo "== EM-MPC tuned, $m, (${c/:/, }) ${EXTRA:-}"
  $E "${C[@]}" "${dirs[@]}" > "$O/$m-${c/:/-}.jsonl"
  python3 - "$O/$m-${c/:/-}.jsonl" <<'EOF'
import json, sys
rs = [json.loads(line) for line in open(sys.argv[1])]
keys = ["offset_deg", "sampling_deg", "calibration_deg", "rest_deg"]
print("seed | mean abs theta | gyro-integrated | offset | sampling | calibration | rest | bias error (deg/s)")
for r in rs:
    parts = " | ".join(f"{r[k]:+.4f}" for k in keys)
    print(f"{r['seed']} | {r['mean_abs_angle_deg']:.4f} | {r['mean_abs_angle_gyro_deg']:.4f} | {parts} | {r['bias_error_dps']:+.5f}")
n = len(rs)
mean = lambda k: sum(r[k] for r in rs) / n
rms = lambda k: (sum(r[k] ** 2 for r in rs) / n) ** 0.5
parts = " | ".join(f"{rms(k):.4f}" for k in keys)
print(f"mean / RMS | {mean('mean_abs_angle_deg'):.4f} | {mean('mean_abs_angle_gyro_deg'):.4f} | {parts} | {rms('bias_error_dps'):.5f}")
EOF
done
