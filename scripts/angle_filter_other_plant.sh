#!/usr/bin/env bash
# The state estimate (--mpc-angle-filter) on another plant: 2/3 of the default inertia, a 1.5
# times stiffer cable, twice the cogging torque (configs/other-plant.toml, the plant of
# tests/any_plant.rs), through the default pipeline (tune-pid at (8, 4.8) for the PID that runs
# until the lock, collect, identify), then the EM-MPC preset tuned with the filter off and on
# at (8, 4.8), (6, 4.8), (5, 3.2), seeds 1-3, noise on, mean |theta| over (5, 14] s.
# Usage: scripts/angle_filter_other_plant.sh [WORKDIR]   (builds the release binary first)
set -euo pipefail
W=${1:-target/angle-filter-other-plant}
cargo build --release -p inertial-platform --quiet
B=$PWD/target/release/inertial-platform
mkdir -p "$W"
C="--config $PWD/configs/other-plant.toml"
[ -s "$W/tune.json" ] || $B $C tune-pid --amplitude 8 --frequency 4.8 --json 2>/dev/null | tail -1 > "$W/tune.json"
G=$(python3 -c "import json,sys;g=json.load(open(sys.argv[1]))['outcome']['best']['gains'];print(f\"--kp {g['kp']} --ki {g['ki']} --kd {g['kd']}\")" "$W/tune.json")
echo "tune-pid's gains at (8, 4.8): $G"
[ -d "$W/pid" ] || $B $C collect --out "$W/pid" > /dev/null
[ -d "$W/hybrid" ] || $B $C identify --data "$W/pid" --out "$W/hybrid" | tee "$W/hybrid.txt"
echo "| (A, f) | --mpc-angle-filter | mean abs theta | gyro-integrated | per seed |"
echo "|---|---|---|---|---|"
for c in 8:4.8 6:4.8 5:3.2; do
  for f in off on; do
    line=""
    for s in 1 2 3; do
      line+=" $($B $C simulate --amplitude "${c%%:*}" --frequency "${c##*:}" --seed "$s" $G \
        --controller em-mpc --model "$W/hybrid" --preset tuned --mpc-angle-filter $f --json | tail -1)"
    done
    python3 - "$c" "$f" $line <<'PY'
import json, sys
c, f, rows = sys.argv[1], sys.argv[2], [json.loads(x) for x in sys.argv[3:]]
mean = lambda k: sum(r[k] for r in rows) / len(rows)
print(f"| ({c.replace(':', ', ')}) | {f} | {mean('mean_abs_angle_deg'):.4f} | {mean('mean_abs_angle_gyro_deg'):.4f} | "
      + " ".join(f"{r['mean_abs_angle_deg']:.4f}" for r in rows) + " |")
PY
  done
done
