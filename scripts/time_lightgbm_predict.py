#!/usr/bin/env python3
"""Time LightGBM's own prediction on the paper-sized model files, for the side-by-side ratio with
the sampo-trees inference bench (`cargo bench -p sampo-trees --bench inference`).

For each model (crates/sampo-trees/benches/data/paper_{2,12}f.txt) and batch size (1 and 50) it
calls Booster.predict(numpy array, num_threads=1) on the committed rows
(paper_rows_{2,12}f.csv), cycling through them as the Rust bench does, and prints the per-row
time (best of several repeats; wall clock, as criterion measures, and process CPU time, which
other processes on a shared machine disturb less). Booster.predict includes Python and
input-conversion overhead, which is what a Python user pays; `--raw-loop` is not offered because
LightGBM has no lower-overhead public entry point from Python.

Run from the repository root: python3 scripts/time_lightgbm_predict.py [--repeats 7] [--seconds 0.3]
Needs lightgbm 4.x and numpy; never needed by CI.
"""

import argparse
import os
import time

import lightgbm as lgb
import numpy as np

DATA = os.path.join("crates", "sampo-trees", "benches", "data")


def per_row_seconds(booster, batches, seconds, repeats):
    """Best-of-`repeats` mean wall-clock and CPU time per row, each repeat about `seconds` long."""
    best_wall = best_cpu = float("inf")
    rows_per_call = batches[0].shape[0]
    for _ in range(repeats):
        calls = 0
        start, start_cpu = time.perf_counter(), time.process_time()
        while True:
            for batch in batches:
                booster.predict(batch, num_threads=1)
            calls += len(batches)
            elapsed = time.perf_counter() - start
            if elapsed >= seconds:
                break
        cpu = time.process_time() - start_cpu
        best_wall = min(best_wall, elapsed / (calls * rows_per_call))
        best_cpu = min(best_cpu, cpu / (calls * rows_per_call))
    return best_wall, best_cpu


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--seconds", type=float, default=0.3)
    args = parser.parse_args()
    print(f"lightgbm {lgb.__version__}, num_threads=1, best of {args.repeats}")
    for features in (2, 12):
        booster = lgb.Booster(model_file=os.path.join(DATA, f"paper_{features}f.txt"))
        table = np.loadtxt(
            os.path.join(DATA, f"paper_rows_{features}f.csv"), delimiter=",", skiprows=1
        )
        rows = np.ascontiguousarray(table[:, :features])
        expected = table[:, features]
        got = booster.predict(rows, num_threads=1)
        assert np.array_equal(got, expected), "model file and committed predictions disagree"
        for batch in (1, 50):
            n = rows.shape[0] // batch * batch
            batches = [np.ascontiguousarray(rows[i : i + batch]) for i in range(0, n, batch)]
            wall, cpu = per_row_seconds(booster, batches, args.seconds, args.repeats)
            print(
                f"paper_{features}f batch {batch:>2}: {wall * 1e9:10.1f} ns/row wall clock, "
                f"{cpu * 1e9:10.1f} ns/row CPU time"
            )


if __name__ == "__main__":
    main()
