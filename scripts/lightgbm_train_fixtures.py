#!/usr/bin/env python3
"""Make the training fixtures of sampo-trees with Python LightGBM (4.x).

Writes crates/sampo-trees/tests/data/train/<dataset>/ with
  train.csv, test.csv     features then the target `y` (rounded to 6 decimals, written exactly);
                          an empty field is a missing value (NaN)
and for every parameter case <case> trained on that dataset
  <case>.params.txt       key=value, the LightGBM parameters both sides use
  <case>.pred.txt         LightGBM's held-out prediction per test row (%.17g)
  <case>.result.txt       lightgbm_version, test_mse (%.17g); for randomised cases also the
                          MSE for each of several seeds and their mean (our random streams
                          differ from LightGBM's, so only seed-averaged accuracy is comparable)
  <case>.model.txt        LightGBM's model file (only for cases with save_model)

Run once from the repository root: python3 scripts/lightgbm_train_fixtures.py
Never needed by the build or the tests (they read the committed files).
"""
import os

import lightgbm as lgb
import numpy as np

OUT = os.path.join(os.path.dirname(__file__), "..", "crates", "sampo-trees", "tests", "data", "train")

# LightGBM's defaults, written out so both sides use the same values.
BASE = dict(
    objective="regression",
    max_bin=255,
    min_data_in_bin=3,
    bin_construct_sample_cnt=200000,
    feature_pre_filter=True,
    num_leaves=31,
    max_depth=-1,
    learning_rate=0.1,
    num_iterations=100,
    min_data_in_leaf=20,
    min_sum_hessian_in_leaf=1e-3,
    lambda_l2=0.0,
    min_gain_to_split=0.0,
    bagging_fraction=1.0,
    bagging_freq=0,
    feature_fraction=1.0,
    use_missing=True,
    zero_as_missing=False,
    boost_from_average=True,
    seed=0,
    num_threads=1,
    deterministic=True,
    force_row_wise=True,
    verbose=-1,
)
# Seeds over which randomised cases (bagging, feature_fraction) are averaged.
SEEDS = [0, 1, 2, 3, 4]
PAPER = dict(BASE, num_iterations=64, max_depth=24, learning_rate=0.05, num_leaves=256)


def dyn2(rng, n):
    """v(k+1) = f(v(k), u(k)): a smooth nonlinear one-step map with noise."""
    v = rng.uniform(-20.0, 20.0, n)
    u = rng.uniform(40.0, 60.0, n)
    y = 0.92 * v + 6.0 * np.tanh((u - 50.0) / 3.0) + 1.5 * np.sin(v / 4.0) + rng.normal(0.0, 0.5, n)
    return np.column_stack([v, u]), y, ["v", "u"]


def friedman12(rng, n):
    x = rng.uniform(0.0, 1.0, (n, 12))
    y = (10.0 * np.sin(np.pi * x[:, 0] * x[:, 1]) + 20.0 * (x[:, 2] - 0.5) ** 2 + 10.0 * x[:, 3]
         + 5.0 * x[:, 4] + 3.0 * x[:, 5] * x[:, 6] + 2.0 * np.cos(3.0 * x[:, 7]) + rng.normal(0.0, 1.0, n))
    return x, y, [f"x{i}" for i in range(12)]


def missing12(rng, n):
    """friedman12 with NaNs, a zero-heavy, a discrete and a signed feature."""
    x, y, names = friedman12(rng, n)
    x[:, 9] = np.where(rng.uniform(size=n) < 0.5, 0.0, x[:, 9])
    x[:, 10] = np.round(x[:, 10] * 4.0)
    x[:, 11] = 2.0 * x[:, 11] - 1.0
    y = y + 2.0 * x[:, 11] + 1.5 * (x[:, 9] > 0.0)
    for f, share in ((0, 0.1), (3, 0.15), (8, 0.2)):
        x[rng.uniform(size=n) < share, f] = np.nan
    return x, y, names


DATASETS = [
    # name, generator, train rows, test rows, data seed, [(case, params, save_model)]
    ("dyn2", dyn2, 4000, 2000, 1, [("default", BASE, True), ("paper", PAPER, False)]),
    ("friedman12", friedman12, 5000, 2000, 2, [
        ("default", BASE, True),
        ("bagging", dict(BASE, bagging_fraction=0.7, bagging_freq=1, feature_fraction=0.8), False),
    ]),
    ("missing12", missing12, 5000, 2000, 3, [
        ("default", dict(BASE, lambda_l2=1.0, min_data_in_leaf=10, num_leaves=63), True),
    ]),
]


def write_csv(path, x, y, names):
    with open(path, "w") as f:
        f.write(",".join(names + ["y"]) + "\n")
        for row, target in zip(x, y):
            f.write(",".join("" if np.isnan(v) else repr(float(v)) for v in row) + ",%r\n" % float(target))


def main():
    for name, gen, n_train, n_test, data_seed, cases in DATASETS:
        rng = np.random.default_rng(data_seed)
        x, y, names = gen(rng, n_train + n_test)
        # Short decimal values keep the CSV small and are read back exactly.
        x, y = np.round(x, 6), np.round(y, 6)
        x_train, y_train, x_test, y_test = x[:n_train], y[:n_train], x[n_train:], y[n_train:]
        d = os.path.join(OUT, name)
        os.makedirs(d, exist_ok=True)
        write_csv(os.path.join(d, "train.csv"), x_train, y_train, names)
        write_csv(os.path.join(d, "test.csv"), x_test, y_test, names)
        for case, params, save_model in cases:
            train_set = lgb.Dataset(x_train, y_train, feature_name=names, free_raw_data=False)
            booster = lgb.train(params, train_set)
            pred = booster.predict(x_test)
            mse = float(np.mean((pred - y_test) ** 2))
            with open(os.path.join(d, f"{case}.params.txt"), "w") as f:
                for k, v in params.items():
                    f.write(f"{k}={v}\n")
            with open(os.path.join(d, f"{case}.pred.txt"), "w") as f:
                f.writelines("%.17g\n" % p for p in pred)
            if save_model:
                booster.save_model(os.path.join(d, f"{case}.model.txt"))
            with open(os.path.join(d, f"{case}.result.txt"), "w") as f:
                f.write(f"lightgbm_version={lgb.__version__}\ntest_mse=%.17g\n" % mse)
                if params["bagging_freq"] > 0 or params["feature_fraction"] < 1.0:
                    mses = []
                    for seed in SEEDS:
                        b = lgb.train(dict(params, seed=seed), train_set)
                        mses.append(float(np.mean((b.predict(x_test) - y_test) ** 2)))
                    f.write("seeds=%s\n" % " ".join(map(str, SEEDS)))
                    f.write("test_mse_per_seed=%s\n" % " ".join("%.17g" % m for m in mses))
                    f.write("test_mse_seed_mean=%.17g\n" % float(np.mean(mses)))
            print(f"{name}/{case}: trees={booster.num_trees()} test_mse={mse:.6f}")


if __name__ == "__main__":
    main()
