#!/usr/bin/env bash
# The EM-MPC table (docs/inertial-platform.md, "The EM-MPC table"; its headline rows in the
# README): the default pipeline (collect, identify), the EM-MPC presets and
# formulations, re-identification on closed-loop data, and the tuned PID baselines (tune-pid's
# gains per condition), 3 seeds, noise on, mean |theta| over (5, 14] s.
# The PID gains come from `tune-pid --amplitude A --frequency F --json` (seeds 1-3), run once per
# condition and cached in WORKDIR.
# Usage: [SEEDS="4 5 6"] scripts/em_mpc_table.sh [WORKDIR]   (builds the release binary first;
# SEEDS: the seeds of every closed-loop row, default 1 2 3)
set -euo pipefail
SEEDS=${SEEDS:-1 2 3}
W=${1:-target/em-mpc-table}
cargo build --release -p inertial-platform --quiet
B=target/release/inertial-platform
mkdir -p "$W"
# tune-pid's best gains per condition (cached in $W/tune-A-F.json), as --kp --ki --kd.
gains() {
  local a=${1%%:*} f=${1##*:} file="$W/tune-${1/:/-}.json"
  [ -s "$file" ] || $B tune-pid --amplitude "$a" --frequency "$f" --json 2>/dev/null | tail -1 > "$file"
  python3 - "$file" <<'PY'
import json, sys
g = json.load(open(sys.argv[1]))["outcome"]["best"]["gains"]
print(f"--kp {g['kp']} --ki {g['ki']} --kd {g['kd']}")
PY
}
row() { # name condition args...
  local name=$1 c=$2; shift 2
  local a=${c%%:*} f=${c##*:} line="" 
  for s in $SEEDS; do
    line+=" $($B simulate --amplitude "$a" --frequency "$f" --seed "$s" $(gains "$c") "$@" --json | tail -1)"
  done
  python3 - "$name" "$c" $line <<'PY'
import json, sys
name, c, rows = sys.argv[1], sys.argv[2], [json.loads(x) for x in sys.argv[3:]]
mean = lambda k: sum(r.get(k) or 0 for r in rows) / len(rows)
extra = ""
if "mpc_fraction" in rows[0]:
    extra = f" | MPC {100*mean('mpc_fraction'):.0f} % | {mean('mpc_time_ms_mean'):.2f} ms | {sum(r['numerical_errors'] for r in rows)} num. err."
print(f"| {name} | ({c.replace(':', ', ')}) | {mean('mean_abs_angle_deg'):.4f} | {mean('mean_abs_angle_gyro_deg'):.4f} | "
      + " ".join(f"{r['mean_abs_angle_deg']:.4f}" for r in rows) + extra + " |")
PY
}
[ -d "$W/pid" ] || $B collect --out "$W/pid" > /dev/null
[ -d "$W/pid-8" ] || $B collect --conditions 8:4.8 --seeds 1,2,3,4,5,6 --duration 30 --out "$W/pid-8" > /dev/null
for f in hybrid narx-trees paper; do
  [ -d "$W/$f" ] || $B identify --data "$W/pid" --out "$W/$f" --formulation $f | tee "$W/$f.txt"
done
[ -d "$W/hybrid-8" ] || $B identify --data "$W/pid-8" --out "$W/hybrid-8" | tee "$W/hybrid-8.txt"
for c in 8:4.8 6:4.8 5:3.2; do echo "tune-pid's gains at ($c): $(gains $c)"; done
echo "| controller | (A, f) | mean abs theta | gyro-integrated | per seed |"
echo "|---|---|---|---|---|"
for c in 8:4.8 6:4.8 5:3.2; do
  row "PID, tune-pid's gains" $c --controller pid
  row "EM-MPC tuned, hybrid" $c --controller em-mpc --model "$W/hybrid" --preset tuned
done
row "EM-MPC tuned, hybrid identified at (8, 4.8) alone" 5:3.2 --controller em-mpc --model "$W/hybrid-8" --preset tuned
row "EM-MPC tuned, hybrid identified at (8, 4.8) alone, --compensation adaptive" 5:3.2 --controller em-mpc --model "$W/hybrid-8" --preset tuned --compensation adaptive
# The state estimate: the integrated angle corrected by the Kalman filter on the model's
# one-step errors (--mpc-angle-filter on), beside the rows above.
for c in 8:4.8 6:4.8 5:3.2; do
  row "EM-MPC tuned, hybrid, --mpc-angle-filter on" $c --controller em-mpc --model "$W/hybrid" --preset tuned --mpc-angle-filter on
done
row "EM-MPC tuned, hybrid identified at (8, 4.8) alone, --mpc-angle-filter on" 5:3.2 --controller em-mpc --model "$W/hybrid-8" --preset tuned --mpc-angle-filter on
row "EM-MPC tuned, hybrid identified at (8, 4.8) alone, --mpc-angle-filter on --compensation adaptive" 5:3.2 --controller em-mpc --model "$W/hybrid-8" --preset tuned --mpc-angle-filter on --compensation adaptive
# Where the true and the gyro-integrated angle part: without the gyros' bias, scale and drift
# errors, then also without their white noise (the integrated angle's random walk).
row "EM-MPC tuned, hybrid, --sensor-errors off" 8:4.8 --controller em-mpc --model "$W/hybrid" --preset tuned --sensor-errors off
row "EM-MPC tuned, hybrid, --noise off" 8:4.8 --controller em-mpc --model "$W/hybrid" --preset tuned --noise off
# Where (6, 4.8) misses: each error source of the gyros alone, and none.
row "EM-MPC tuned, hybrid, --sensor-errors off" 6:4.8 --controller em-mpc --model "$W/hybrid" --preset tuned --sensor-errors off
row "EM-MPC tuned, hybrid, --white-noise off" 6:4.8 --controller em-mpc --model "$W/hybrid" --preset tuned --white-noise off
row "EM-MPC tuned, hybrid, --noise off" 6:4.8 --controller em-mpc --model "$W/hybrid" --preset tuned --noise off
row "EM-MPC paper, hybrid" 8:4.8 --controller em-mpc --model "$W/hybrid" --preset paper
row "EM-MPC paper, narx-trees" 8:4.8 --controller em-mpc --model "$W/narx-trees" --preset paper
row "EM-MPC paper, formulation paper" 8:4.8 --controller em-mpc --model "$W/paper" --preset paper
# Re-identification: closed-loop EM-MPC data with a small seeded excitation, then PID + MPC data.
[ -d "$W/mpc" ] || $B collect --controller em-mpc --model "$W/hybrid" $(gains 8:4.8) \
  --excitation-steps 1 --excitation-noise 0.5 --out "$W/mpc" > /dev/null
[ -d "$W/reidentified" ] || $B identify --data "$W/pid,$W/mpc" --out "$W/reidentified" | tee "$W/reidentified.txt"
for c in 8:4.8 6:4.8 5:3.2; do
  row "EM-MPC tuned, re-identified hybrid" $c --controller em-mpc --model "$W/reidentified" --preset tuned
done
for c in 8:4.8 6:4.8 5:3.2; do
  row "EM-MPC tuned, re-identified hybrid, --mpc-angle-filter on" $c --controller em-mpc --model "$W/reidentified" --preset tuned --mpc-angle-filter on
done
# The same re-identification with data at (8, 4.8) alone, scored at (5, 3.2).
[ -d "$W/mpc-8" ] || $B collect --controller em-mpc --model "$W/hybrid-8" $(gains 8:4.8) \
  --conditions 8:4.8 --seeds 1,2,3,4,5,6 --duration 30 --excitation-steps 1 --excitation-noise 0.5 --out "$W/mpc-8" > /dev/null
[ -d "$W/reidentified-8" ] || $B identify --data "$W/pid-8,$W/mpc-8" --out "$W/reidentified-8" | tee "$W/reidentified-8.txt"
row "EM-MPC tuned, re-identified at (8, 4.8) alone" 5:3.2 --controller em-mpc --model "$W/reidentified-8" --preset tuned
