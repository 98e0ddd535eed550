#!/usr/bin/env bash
# Diagnostics of our adaptive compensation (docs/inertial-platform.md, vibration compensation and
# generalisation), through the commands: the EM-MPC (tuned preset, the generalisation
# experiment's handover PID gains) on the model identified at (8, 4.8) alone (the
# generalisation experiment's main model: collect --conditions 8:4.8 --seeds 1-6 --duration 30,
# identify; made once in $W), at each condition A:F, for each variant of the compensation,
# seeds $SEEDS. Per condition and variant the mean |theta| over the seeds (deg); per seed its
# mean |theta| and what `simulate --json` reports under "diagnostics" (over the metric window
# (5, 14] s: the PWM range, the share of steps within 1 of a bound, the RMS change per step;
# the components at the vibration frequency of the PWM's excursion from 50 and of the angle,
# amplitude@phase against the base angle's, deg, positive = lagging) and "compensation" (the
# adaptive part's trial record (won, lost) and block, coefficients [bias, pwm, base rate, base
# angle] in deg/s, validated gain, share of the one-step error energy it explains).
#
# Usage: [SEEDS="1 2 3"] [VARIANTS=none,unguarded,guarded] [EXTRA="simulate options"] \
#          [IDENTIFY="identify options"] [W=target/compensation-variants] \
#          scripts/compensation_variants.sh A:F [A:F ...]
# Variants: none (no compensation), guarded (ours, the default), unguarded (ours without the
# validated gain and the trial); no-pwm, no-base, bias (neither) and forgetting=X are unguarded
# with those features off or that forgetting factor. EXTRA goes to every run over the preset,
# e.g. EXTRA="--mpc-p-change 0 --mpc-rate-limit 0" or "--mpc-horizon 4 --mpc-samples 100
# --compensation-p-change 0". IDENTIFY goes to the model's identify (a new W for each, the
# model is made once per W), e.g. IDENTIFY="--residual-leaves 31 --residual-learning-rate 0.1".
set -euo pipefail
SEEDS=${SEEDS:-1 2 3}
VARIANTS=${VARIANTS:-none,unguarded,guarded}
EXTRA=${EXTRA:-}
IDENTIFY=${IDENTIFY:-}
W=${W:-target/compensation-variants}
[ $# -gt 0 ] || { sed -n '2,/^set -euo/p' "$0" | sed '$d'; exit 2; }
cargo build --release -p inertial-platform --quiet
B=target/release/inertial-platform
mkdir -p "$W"
[ -d "$W/data" ] || $B collect --conditions 8:4.8 --seeds 1,2,3,4,5,6 --duration 30 --out "$W/data" > /dev/null
# shellcheck disable=SC2086 # word splitting of the option list is intended
[ -d "$W/model" ] || $B identify --data "$W/data" --out "$W/model" $IDENTIFY > "$W/identify.txt"
# The generalisation experiment's PID gains for the handover (GeneralisationSettings::default).
PID="--kp 4.362 --ki 0.0021 --kd 0.180"
options() { # variant -> simulate options
  local unguarded="--compensation adaptive --compensation-guard off"
  case $1 in
    none) echo "--compensation none --compensation-guard off" ;;
    guarded) echo "--compensation adaptive --compensation-guard on" ;;
    unguarded) echo "$unguarded" ;;
    no-pwm) echo "$unguarded --compensation-pwm-feature off" ;;
    no-base) echo "$unguarded --compensation-base-features off" ;;
    bias) echo "$unguarded --compensation-pwm-feature off --compensation-base-features off" ;;
    forgetting=*) echo "$unguarded --compensation-forgetting ${1#forgetting=}" ;;
    *) echo "unknown variant $1" >&2; return 1 ;;
  esac
}
for c in "$@"; do
  a=${c%%:*} f=${c##*:}
  for v in ${VARIANTS//,/ }; do
    opts=$(options "$v")
    lines=()
    for s in $SEEDS; do
      # shellcheck disable=SC2086 # word splitting of the option lists is intended
      lines+=("$($B simulate --controller em-mpc --model "$W/model" --amplitude "$a" \
        --frequency "$f" --seed "$s" $PID $opts $EXTRA --json | tail -1)")
    done
    python3 - "($a, $f) $v" "${lines[@]}" <<'PY'
import json, sys
label, runs = sys.argv[1], [json.loads(x) for x in sys.argv[2:]]
angle = lambda r: r["mean_abs_angle_deg"]
print(f"{label}: {sum(angle(r) for r in runs) / len(runs):.4f}")
for r in runs:
    d = r["diagnostics"]
    at = lambda c: f"{c['amplitude']:.3f}@{c['phase_deg']:+.1f}" if c else "n/a"
    line = (f"   {angle(r):.4f} pwm [{d['pwm_min']:.2f}, {d['pwm_max']:.2f}] near-bound "
            f"{d['near_bound_fraction']:.3f} rms-change {d['pwm_change_rms']:.2f}; at f: pwm "
            f"{at(d['pwm'])} theta {at(d['angle_deg'])}")
    c = r.get("compensation")
    if c:
        t = c["trial"]
        trial = f"({t['wins']}, {t['losses']}) {t['phase']}" if t else "none"
        k = c["coefficients"]
        theta = [k[n] for n in ("bias_dps", "pwm_dps", "base_rate_dps", "base_angle_dps")
                 if k[n] is not None]
        line += (f"; trial {trial} theta [{', '.join(f'{x:.3f}' for x in theta)}] "
                 f"gain {c['gain']:.3f} explained {c['explained']:.3f}")
    print(line)
PY
  done
done
