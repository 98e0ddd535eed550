#!/usr/bin/env bash
# Instructions per batched rollout (50 samples x 6 steps) of the `compensation` bench's linear
# NARX model, bare and with each compensation, counted by callgrind (machine-noise free).
# Usage: scripts/compensation-instructions.sh   (needs valgrind and python3)
set -euo pipefail
cd "$(dirname "$0")/.."
# The bench's executable as cargo names it (target/release/deps also holds the `compensation`
# test binary and older builds, so the newest file of that name need not be the bench).
build=$(cargo bench -p sampo-core --bench compensation --no-run 2>&1) || { echo "$build" >&2; exit 1; }
bin=$(sed -n 's/.*Executable benches\/compensation\.rs (\(.*\))$/\1/p' <<<"$build")
if [ -z "$bin" ]; then
  echo "could not find the compensation bench executable in cargo's output:" >&2
  echo "$build" >&2
  exit 1
fi
out=$(mktemp -d)
for f in plain mean sampled adaptive; do
  valgrind --tool=callgrind --callgrind-out-file="$out/$f" "$bin" --bench "rollout/$f\$" \
    --profile-time 2 >/dev/null 2>&1
  python3 - "$out/$f" "$f" <<'PY'
import re, sys
names, calls, cost = {}, 0, 0
lines = open(sys.argv[1]).read().split("\n")
for i, line in enumerate(lines):
    m = re.match(r"c?fn=\((\d+)\)(?: (.*))?", line)
    if not m:
        continue
    if m.group(2):
        names[m.group(1)] = m.group(2)
    if line.startswith("cfn=") and "compensation::rollout" in names.get(m.group(1), ""):
        calls += int(re.match(r"calls=(\d+)", lines[i + 1]).group(1))
        cost += int(lines[i + 2].split()[1])
print(f"{sys.argv[2]:<9} {cost / calls:>9.0f} instructions per rollout ({calls} rollouts)")
PY
done
rm -rf "$out"
