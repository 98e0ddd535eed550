#!/usr/bin/env python3
"""Instructions per batch of rollouts of the platform's EM-MPC benchmark, counted by callgrind
(deterministic, unlike wall-clock time on a shared machine).

Builds inertial-platform's `em_mpc` bench, runs one of its benchmarks under valgrind's callgrind
with counting switched on only inside the optimizer's batch (`BatchContext::run`: one batch of
samples drawn, rolled out over the horizon and evaluated), and prints the instructions per batch
with the share of the regressor's batched predict. The batch is the unit because preset `tuned`
evaluates its batches on rayon's worker threads, outside criterion's timed loop; the count
covers every batch of the process (the bench's closed-loop warm-up and its timed steps, the same
model and settings). A control step runs `iterations x ceil(samples / batch_size)` batches
(preset `paper`: 5, `tuned`: 40) plus the per-iteration work (weighting, policy fit), which is
not counted. Needs valgrind; not used by CI. The bench identifies its models first (a minute or
two under valgrind).

Usage (from the workspace root):
    python3 scripts/callgrind_em_mpc.py                                  # paper_preset_narx_trees_64
    python3 scripts/callgrind_em_mpc.py em_mpc_step/tuned_preset_hybrid
"""
import sys

from callgrind_control_step import calls_into, profile
from callgrind_inference import bench_binary


def main() -> None:
    bench = sys.argv[1] if len(sys.argv) > 1 else "em_mpc_step/paper_preset_narx_trees_64"
    binary = bench_binary("inertial-platform", "em_mpc")
    text, total = profile(binary, bench, "*BatchContext*run*", cwd="crates/inertial-platform")
    batches, _ = calls_into(text, r"BatchContext.*::run")
    if batches == 0:
        sys.exit(f"no batches recorded for {bench}")
    _, predict = calls_into(text, r"Regressor>?::predict_batch_with_scratch")
    print(f"{bench}: {total} instructions in {batches} batches: {total / batches:.0f} per batch, "
          f"of which the regressor's predict_batch_with_scratch {predict / batches:.0f} "
          f"({100 * predict / total:.0f} %)")


if __name__ == "__main__":
    main()
