#!/usr/bin/env bash
# EM-MPC settings across conditions (docs/inertial-platform.md, "The tuned preset across conditions"): each variant (a quoted string of
# simulate options over preset tuned; "" is the preset itself) at (8, 4.8), (6, 4.8), (5, 3.2)
# on the default pipeline's hybrid model, and at (5, 3.2), (9, 5.6), (11, 5.6) on the model
# identified at (8, 4.8) alone (where the PWM reaches both bounds at 5.6 Hz); mean |theta| in
# deg over (5, 14] s, noise on, the PID before the lock with tune-pid's gains for the condition
# ((8, 4.8)'s at 5.6 Hz, as the generalisation experiment).
# Usage: [SEEDS="1 2 3"] [CONFIG=plant.toml] scripts/em_mpc_settings_sweep.sh WORKDIR [VARIANT...]
# WORKDIR holds (or gets) the datasets pid, pid-8, the models hybrid, hybrid-8 and tune-A-F.json
# (scripts/em_mpc_table.sh's layout, so its WORKDIR can be reused); CONFIG: a config file with
# a [plant] section for another plant (use a WORKDIR of its own). Default variants: the preset
# and the earlier preset of docs/inertial-platform.md "The tuned preset across conditions" (N 4, M_s 100, 0.03 on
# the PWM change, rate limit 10).
set -euo pipefail
SEEDS=${SEEDS:-1 2 3}
W=${1:?usage: scripts/em_mpc_settings_sweep.sh WORKDIR [VARIANT...]}
shift
if [ $# -eq 0 ]; then
  set -- "" "--mpc-horizon 4 --mpc-samples 100 --mpc-p-change 0.03 --mpc-rate-limit 10"
fi
cargo build --release -p inertial-platform --quiet
B=$PWD/target/release/inertial-platform
C=()
[ -n "${CONFIG:-}" ] && C=(--config "$CONFIG")
mkdir -p "$W"
[ -d "$W/pid" ] || $B "${C[@]}" collect --out "$W/pid" > /dev/null
[ -d "$W/pid-8" ] || $B "${C[@]}" collect --conditions 8:4.8 --seeds 1,2,3,4,5,6 --duration 30 --out "$W/pid-8" > /dev/null
[ -d "$W/hybrid" ] || $B "${C[@]}" identify --data "$W/pid" --out "$W/hybrid" > /dev/null
[ -d "$W/hybrid-8" ] || $B "${C[@]}" identify --data "$W/pid-8" --out "$W/hybrid-8" > /dev/null
gains() {
  local a=${1%%:*} f=${1##*:} file="$W/tune-${1/:/-}.json"
  [ -s "$file" ] || $B "${C[@]}" tune-pid --amplitude "$a" --frequency "$f" --json 2>/dev/null | tail -1 > "$file"
  python3 -c "import json,sys;g=json.load(open(sys.argv[1]))['outcome']['best']['gains'];print(f\"--kp {g['kp']} --ki {g['ki']} --kd {g['kd']}\")" "$file"
}
echo "| variant | model | (A, f) | mean abs theta | gyro-integrated | per seed | PWM range |"
echo "|---|---|---|---|---|---|---|"
for v in "$@"; do
  for case in hybrid@8:4.8@8:4.8 hybrid@6:4.8@6:4.8 hybrid@5:3.2@5:3.2 hybrid-8@5:3.2@5:3.2 \
      hybrid-8@9:5.6@8:4.8 hybrid-8@11:5.6@8:4.8; do
    IFS=@ read -r model c g <<< "$case"
    line=""
    for s in $SEEDS; do
      # shellcheck disable=SC2086
      line+=" $($B "${C[@]}" simulate --amplitude "${c%%:*}" --frequency "${c##*:}" --seed "$s" $(gains "$g") \
        --controller em-mpc --model "$W/$model" --preset tuned $v --json | tail -1)"
    done
    python3 - "${v:-preset tuned}" "$model" "$c" $line <<'PY'
import json, sys
v, model, c, rows = sys.argv[1], sys.argv[2], sys.argv[3], [json.loads(x) for x in sys.argv[4:]]
mean = lambda k: sum(r[k] for r in rows) / len(rows)
print(f"| {v} | {model} | ({c.replace(':', ', ')}) | {mean('mean_abs_angle_deg'):.4f} | {mean('mean_abs_angle_gyro_deg'):.4f} | "
      + " ".join(f"{r['mean_abs_angle_deg']:.4f}" for r in rows)
      + f" | [{min(r['pwm_min'] for r in rows):.1f}, {max(r['pwm_max'] for r in rows):.1f}] |")
PY
  done
done
