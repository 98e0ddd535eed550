#!/usr/bin/env python3
"""Instructions per control step of the EM-MPC learned-dynamics benchmark, counted by callgrind
(deterministic, unlike wall-clock time on a shared machine).

Builds the root `control_step` bench, runs one of its benchmarks under valgrind's callgrind with
counting switched on only inside criterion's timed loop (`Bencher::iter`), and prints the
instructions per control step and per model evaluation (1,500 per step), with the share of the
model's batched predict. Needs valgrind; not used by CI.

Usage (from the workspace root):
    python3 scripts/callgrind_control_step.py                      # control_step_narx_paper_2f/compiled
    python3 scripts/callgrind_control_step.py control_step_narx_paper_12f/compiled
"""
import re
import subprocess
import sys
import tempfile
from pathlib import Path

from callgrind_inference import bench_binary

EVALUATIONS = 6 * 5 * 50  # N x M_I x M_s


def calls_into(text: str, pattern: str):
    """(calls, inclusive cost) of the calls into functions whose name matches `pattern`, made
    from functions that do not match it (so that nested calls are not counted twice)."""
    calls = cost = 0
    caller = ""
    lines = text.splitlines()
    for i, line in enumerate(lines):
        if line.startswith("fn="):
            caller = line[3:]
        elif line.startswith("cfn=") and re.search(pattern, line[4:]) and not re.search(pattern, caller):
            # cfn=NAME, then calls=COUNT TARGET, then "POSITION INCLUSIVE_COST"
            calls += int(lines[i + 1].split("=")[1].split()[0])
            cost += int(lines[i + 2].split()[1])
    return calls, cost


def profile(binary: str, bench: str, toggle: str, cwd=None):
    """Runs criterion benchmark `bench` of `binary` for one second of profiling under callgrind,
    counting only inside functions matching `toggle`; returns the profile's text and its total
    instruction count."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "callgrind.out"
        subprocess.run(
            ["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}",
             f"--toggle-collect={toggle}", "--compress-strings=no", "--compress-pos=no",
             binary, "--bench", f"^{re.escape(bench)}$", "--profile-time", "1"],
            capture_output=True, text=True, check=True, cwd=cwd,
        )
        text = out.read_text()
    return text, int(re.search(r"^(?:summary|totals): (\d+)", text, re.M).group(1))


def main() -> None:
    bench = sys.argv[1] if len(sys.argv) > 1 else "control_step_narx_paper_2f/compiled"
    binary = bench_binary("sampo", "control_step")
    text, total = profile(binary, bench, "*Bencher*iter*")
    steps, _ = calls_into(text, r"RecedingHorizon.*::step_observed")
    if steps == 0:
        sys.exit(f"no control steps recorded for {bench}")
    _, predict = calls_into(text, r"as sampo_core::learned::regressor::Regressor>::predict_batch")
    print(f"{bench}: {total} instructions in {steps} steps: {total / steps:.0f} per step, "
          f"{total / steps / EVALUATIONS:.0f} per evaluation, of which the regressor's "
          f"predict_batch {predict / steps / EVALUATIONS:.0f} ({100 * predict / total:.0f} %)")


if __name__ == "__main__":
    main()
