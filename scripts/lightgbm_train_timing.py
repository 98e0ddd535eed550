#!/usr/bin/env python3
"""Time LightGBM's own training on the data shape of `benches/train.rs` (10k rows, uniform
features in [-1, 1], target 0.9 x0 + tanh(3 x1) + 0.3 sin(4 x0) + sum_i x_i / i + noise), for the
side-by-side ratio with `cargo bench -p sampo-trees --bench train`. Prints the median wall time
(and process CPU time) of several fits per case. Not used by the build or the tests.

Run: python3 scripts/lightgbm_train_timing.py [num_threads]
"""
import sys
import time

import lightgbm as lgb
import numpy as np

ROWS = 10_000
REPEATS = 7
PAPER = dict(objective="regression", num_iterations=64, max_depth=24, learning_rate=0.05,
             num_leaves=256, verbose=-1, deterministic=True, force_row_wise=True)
DEFAULT = dict(objective="regression", num_iterations=100, verbose=-1, deterministic=True,
               force_row_wise=True)


def dataset(num_features, rng):
    x = rng.uniform(-1.0, 1.0, (ROWS, num_features))
    extra = sum(x[:, i] / i for i in range(2, num_features))
    y = 0.9 * x[:, 0] + np.tanh(3.0 * x[:, 1]) + 0.3 * np.sin(4.0 * x[:, 0]) + extra
    return x, y + rng.uniform(-0.05, 0.05, ROWS)


def median_fit_seconds(params, x, y):
    """Median wall-clock and process CPU time of a fit (CPU time is less disturbed by other
    processes on a shared machine)."""
    times, cpu_times = [], []
    for _ in range(REPEATS):
        start, start_cpu = time.perf_counter(), time.process_time()
        # Dataset construction (binning) is part of the fit, as in the Rust benchmark.
        lgb.train(params, lgb.Dataset(x, y))
        times.append(time.perf_counter() - start)
        cpu_times.append(time.process_time() - start_cpu)
    return float(np.median(times)), float(np.median(cpu_times))


def main():
    threads = int(sys.argv[1]) if len(sys.argv) > 1 else 1
    rng = np.random.default_rng(7)
    for name, params, num_features in [("paper_2_features", PAPER, 2),
                                       ("paper_12_features", PAPER, 12),
                                       ("default_12_features", DEFAULT, 12)]:
        x, y = dataset(num_features, rng)
        seconds, cpu = median_fit_seconds(dict(params, num_threads=threads), x, y)
        print(f"fit_10k_rows/{name}: lightgbm {seconds * 1e3:.1f} ms, CPU {cpu * 1e3:.1f} ms "
              f"(num_threads={threads})")


if __name__ == "__main__":
    main()
