#!/usr/bin/env python3
"""Train the paper-sized LightGBM models the sampo-trees inference benches and tests read.

The paper identifies its platform with LightGBM: 64 estimators, max_depth 24, learning rate 0.05,
num_leaves 256, on two inputs (angular velocity v(k) and PWM u(k) -> v(k+1)). We do not have the
paper's data, so a synthetic plant of the same shape generates it; what matters for inference is
the size and shape of the trees, not the plant.

Writes, under crates/sampo-trees/benches/data/:
  paper_2f.txt   two features (v, u), the paper's model shape
  paper_12f.txt  twelve features (six lags of v and six of u)
  paper_rows_2f.csv, paper_rows_12f.csv  500 input rows drawn like the training data (some set
                 to NaN, 0 or a split threshold) and LightGBM's prediction for each, last column

Run from the repository root: python3 scripts/make_inference_models.py
Needs lightgbm 4.x and numpy. Never needed by CI: the outputs are committed.
"""

import os

import lightgbm as lgb
import numpy as np

SEED = 20261212
OUT = os.path.join("crates", "sampo-trees", "benches", "data")
PARAMS = dict(
    objective="regression",
    n_estimators=64,
    max_depth=24,
    learning_rate=0.05,
    num_leaves=256,
    num_threads=1,
    seed=SEED,
    deterministic=True,
    verbose=-1,
)


def simulate(rng, steps):
    """A nonlinear single-axis plant driven by PWM in [40, 60] and a base vibration."""
    v = np.zeros(steps + 1)
    u = np.clip(50 + np.cumsum(rng.normal(0, 1.5, steps)) * 0.3 + rng.normal(0, 3, steps), 40, 60)
    t = np.arange(steps) * 0.02
    for k in range(steps):
        drive = 4.0 * np.tanh((u[k] - 50.0) / 4.0)
        friction = -2.0 * np.tanh(v[k] / 0.5) - 0.05 * v[k] * abs(v[k]) / 10.0
        vibration = 3.0 * np.sin(2 * np.pi * 4.8 * t[k])
        v[k + 1] = 0.85 * v[k] + drive + friction + vibration + rng.normal(0, 0.3)
    return v, u


def lagged(v, u, lags):
    """Rows [v(k), ..., v(k-lags+1), u(k), ..., u(k-lags+1)] and targets v(k+1)."""
    n = len(u)
    rows = []
    for k in range(lags - 1, n):
        rows.append(
            [v[k - i] for i in range(lags)] + [u[k - i] for i in range(lags)]
        )
    x = np.array(rows)
    y = v[lags : n + 1]
    return x, y


def main():
    rng = np.random.default_rng(SEED)
    v, u = simulate(rng, 60000)
    os.makedirs(OUT, exist_ok=True)
    for lags, name in [(1, "2f"), (6, "12f")]:
        x, y = lagged(v, u, lags)
        names = [f"v_lag{i}" for i in range(lags)] + [f"u_lag{i}" for i in range(lags)]
        model = lgb.LGBMRegressor(**PARAMS)
        model.fit(x, y, feature_name=names)
        path = os.path.join(OUT, f"paper_{name}.txt")
        model.booster_.save_model(path)
        pick = rng.choice(len(x), size=500, replace=False)
        rows = x[pick].copy()
        # Some missing and zero inputs, and exact thresholds, so the check covers those paths.
        rows[:20, 0] = np.nan
        rows[20:40, -1] = np.nan
        rows[40:60, 0] = 0.0
        rows[60:80, 0] = model.booster_.dump_model()["tree_info"][1]["tree_structure"]["threshold"]
        pred = model.booster_.predict(rows, num_threads=1)
        np.savetxt(
            os.path.join(OUT, f"paper_rows_{name}.csv"),
            np.column_stack([rows, pred]),
            delimiter=",",
            header=",".join(names + ["lightgbm_prediction"]),
            comments="",
            fmt="%.17g",
        )
        depth = [
            t["tree_structure"] for t in model.booster_.dump_model()["tree_info"]
        ]

        def max_depth(node):
            if "leaf_value" in node:
                return 0
            return 1 + max(max_depth(node["left_child"]), max_depth(node["right_child"]))

        depths = [max_depth(t) for t in depth]
        print(
            f"{path}: {model.booster_.num_trees()} trees, max depth per tree "
            f"min {min(depths)} mean {np.mean(depths):.1f} max {max(depths)}"
        )


if __name__ == "__main__":
    main()
