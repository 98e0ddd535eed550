#!/usr/bin/env python3
"""LightGBM fixtures for sampo-trees' model-file reader and writer (needs lightgbm 4.x, numpy).

Never needed by CI: the files it writes are committed under
crates/sampo-trees/tests/data/lightgbm/ and the Rust tests only read them.

    python3 scripts/lightgbm_fixtures.py generate
        Train the fixture models and write, per model NAME:
          NAME.txt            the model file LightGBM saved
          NAME.input.csv      feature rows (header = feature names, empty field = NaN)
          NAME.pred.csv       LightGBM's prediction per row: columns raw,pred (%.17g)

    python3 scripts/lightgbm_fixtures.py check-written MODEL.txt INPUT.csv OUT.pred.csv [--expect RUST.csv]
        Load a model file written by sampo-trees with LightGBM, predict INPUT.csv and write
        LightGBM's raw,pred to OUT.pred.csv. With --expect, compare with a prediction file made by
        sampo (one value a line, or raw,pred columns) as float64 bits and exit 1 on any difference.
"""

import argparse
import math
import os
import struct
import sys

import lightgbm as lgb
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
OUT_DIR = os.path.join(HERE, "..", "crates", "sampo-trees", "tests", "data", "lightgbm")
SEED = 20261212


def g17(x):
    return "%.17g" % x


def write_csv(path, names, rows):
    with open(path, "w") as f:
        f.write(",".join(names) + "\n")
        for row in rows:
            f.write(",".join("" if math.isnan(v) else g17(v) for v in row) + "\n")


def read_csv(path):
    with open(path) as f:
        lines = f.read().splitlines()
    names = lines[0].split(",")
    rows = [[float("nan") if s == "" else float(s) for s in line.split(",")] for line in lines[1:]]
    return names, np.array(rows, dtype=np.float64).reshape(len(rows), len(names))


def predict_both(booster, x):
    raw = booster.predict(x, raw_score=True)
    pred = booster.predict(x)
    return raw, pred


def write_pred(path, raw, pred):
    with open(path, "w") as f:
        f.write("raw,pred\n")
        for r, p in zip(raw, pred):
            f.write(g17(r) + "," + g17(p) + "\n")


def model_thresholds(model_text):
    """(feature, threshold) of every numerical split, read from the saved text."""
    out = []
    feats = thresholds = decisions = None
    for line in model_text.splitlines():
        if line.startswith("split_feature="):
            feats = [int(t) for t in line.split("=", 1)[1].split()]
        elif line.startswith("threshold="):
            thresholds = [float(t) for t in line.split("=", 1)[1].split()]
        elif line.startswith("decision_type="):
            decisions = [int(t) for t in line.split("=", 1)[1].split()]
        elif line.startswith("left_child=") and feats:
            for f, t, d in zip(feats, thresholds, decisions):
                if d & 1 == 0:
                    out.append((f, t))
            feats = None
    return out


def edge_rows(rng, x_pool, model_text, count):
    """Rows that put one feature exactly on a split threshold or one ulp either side."""
    splits = model_thresholds(model_text)
    rows = []
    for _ in range(count):
        f, t = splits[rng.integers(len(splits))]
        row = x_pool[rng.integers(len(x_pool))].copy()
        row[f] = [t, np.nextafter(t, -np.inf), np.nextafter(t, np.inf)][rng.integers(3)]
        rows.append(row)
    return np.array(rows)


def special_rows(num_features):
    """Zeros of both signs, tiny values around LightGBM's zero threshold, NaN, huge values."""
    specials = [0.0, -0.0, 1e-36, -1e-36, 1e-35, -1e-35, float("nan"), 1e300, -1e300, 1e-300]
    return np.array([[v] * num_features for v in specials])


def fixture(name, booster, x_input, names):
    path = os.path.join(OUT_DIR, name + ".txt")
    booster.save_model(path)
    with open(path) as f:
        text = f.read()
    rng = np.random.default_rng(SEED + 1)
    rows = np.vstack([x_input, edge_rows(rng, x_input, text, 300), special_rows(x_input.shape[1])])
    write_csv(os.path.join(OUT_DIR, name + ".input.csv"), names, rows)
    # Predict on the values as read back from the CSV, exactly what the Rust test sees.
    _, x_read = read_csv(os.path.join(OUT_DIR, name + ".input.csv"))
    raw, pred = predict_both(lgb.Booster(model_file=path), x_read)
    write_pred(os.path.join(OUT_DIR, name + ".pred.csv"), raw, pred)
    print(f"{name}: {booster.num_trees()} trees, {len(x_read)} rows")


def train(params, x, y, rounds, names, categorical=()):
    base = {"verbose": -1, "seed": SEED, "deterministic": True, "num_threads": 1}
    base.update(params)
    data = lgb.Dataset(x, y, feature_name=names, categorical_feature=list(categorical) or "auto")
    return lgb.train(base, data, num_boost_round=rounds)


def with_nans(rng, x, columns, fraction):
    x = x.copy()
    for c in columns:
        x[rng.random(len(x)) < fraction, c] = np.nan
    return x


def generate():
    os.makedirs(OUT_DIR, exist_ok=True)
    rng = np.random.default_rng(SEED)

    # Regression with NaN inputs (missing type NaN, default_left both ways).
    names = ["a", "b", "c", "d"]
    x = rng.normal(size=(4000, 4))
    y = np.sin(x[:, 0]) + x[:, 1] * x[:, 2] + 0.3 * x[:, 3] + 0.1 * rng.normal(size=4000)
    x = with_nans(rng, x, [0, 2], 0.15)
    y = np.where(np.isnan(x[:, 0]), y + 1.5, y)
    b = train({"num_leaves": 31, "learning_rate": 0.1}, x[:3000], y[:3000], 40, names)
    fixture("regression_nan", b, x[3000:], names)

    # A categorical feature (categories 0..11) next to numerical ones.
    names = ["num0", "cat", "num1"]
    x = np.column_stack([rng.normal(size=4000), rng.integers(0, 12, 4000), rng.normal(size=4000)])
    effect = rng.normal(size=12) * 2
    y = effect[x[:, 1].astype(int)] + x[:, 0] + 0.5 * x[:, 2] ** 2 + 0.1 * rng.normal(size=4000)
    x = with_nans(rng, x, [0, 1], 0.05)
    b = train({"num_leaves": 15, "learning_rate": 0.1, "min_data_per_group": 20, "cat_smooth": 1,
               "max_cat_to_onehot": 4}, x[:3000], y[:3000], 40, names, categorical=[1])
    x_in = x[3000:].copy()
    x_in[:40, 1] = [-0.5, -1, -3.7, 12, 13, 31, 32, 33, 100, 1e10, 3.7, 2.999999, 0.5, -0.0,
                    2147483647.0, 2147483648.0, -2147483649.0, 1e300, 7.5, 11.9] * 2
    fixture("categorical", b, x_in, names)

    # Zero as missing (missing type Zero) on sparse-looking data.
    names = ["s0", "s1", "s2"]
    x = rng.normal(size=(4000, 3))
    x[rng.random(x.shape) < 0.3] = 0.0
    y = x[:, 0] * 2 + np.abs(x[:, 1]) + (x[:, 2] == 0) * 1.0 + 0.1 * rng.normal(size=4000)
    b = train({"num_leaves": 15, "learning_rate": 0.1, "zero_as_missing": True},
              x[:3000], y[:3000], 30, names)
    fixture("zero_missing", b, x[3000:], names)

    # Binary classification (sigmoid transform).
    names = ["p", "q", "r"]
    x = rng.normal(size=(4000, 3))
    logit = 1.5 * x[:, 0] - x[:, 1] * x[:, 2]
    y = (rng.random(4000) < 1 / (1 + np.exp(-logit))).astype(float)
    x = with_nans(rng, x, [1], 0.1)
    b = train({"objective": "binary", "num_leaves": 15, "learning_rate": 0.1}, x[:3000], y[:3000],
              40, names)
    fixture("binary", b, x[3000:], names)

    # Regression with reg_sqrt (signed-square transform).
    names = ["u", "v"]
    x = rng.normal(size=(3000, 2))
    y = 4 * x[:, 0] ** 3 + x[:, 1] + rng.normal(size=3000)
    b = train({"num_leaves": 15, "learning_rate": 0.1, "reg_sqrt": True}, x[:2000], y[:2000],
              30, names)
    fixture("regression_sqrt", b, x[2000:], names)

    # Poisson (exp transform).
    names = ["e0", "e1", "e2"]
    x = rng.normal(size=(3000, 3))
    y = rng.poisson(np.exp(0.5 * x[:, 0] + 0.3 * x[:, 1])).astype(float)
    b = train({"objective": "poisson", "num_leaves": 15, "learning_rate": 0.1}, x[:2000],
              y[:2000], 30, names)
    fixture("poisson", b, x[2000:], names)

    # Random forest mode (average_output).
    names = ["w0", "w1", "w2"]
    x = rng.normal(size=(3000, 3))
    y = x[:, 0] - x[:, 1] ** 2 + 0.2 * rng.normal(size=3000)
    b = train({"boosting": "rf", "num_leaves": 31, "bagging_fraction": 0.7, "bagging_freq": 1,
               "feature_fraction": 0.8}, x[:2000], y[:2000], 20, names)
    fixture("rf_average", b, x[2000:], names)

    # Paper-sized models (64 trees, num_leaves 256, max_depth 24, learning rate 0.05), named
    # large_*: the inference benches read other models of this size, benches/data/paper_*f.txt.
    paper = {"num_leaves": 256, "max_depth": 24, "learning_rate": 0.05}
    names = ["y_lag1", "u_lag1"]
    x = np.column_stack([rng.uniform(-30, 30, 22000), rng.uniform(-1, 1, 22000)])
    y = 0.95 * x[:, 0] + 8 * np.tanh(3 * x[:, 1]) + 0.5 * rng.normal(size=22000)
    b = train(paper, x[:20000], y[:20000], 64, names)
    fixture("large_2f", b, x[20000:], names)

    names = [f"x{i}" for i in range(12)]
    x = rng.normal(size=(22000, 12))
    y = (np.sin(x[:, 0]) * x[:, 1] + np.tanh(x[:, 2] * x[:, 3]) + x[:, 4:8].sum(axis=1) * 0.3
         + np.abs(x[:, 8]) - x[:, 9] * x[:, 10] * 0.5 + 0.1 * x[:, 11] + 0.1 * rng.normal(size=22000))
    b = train(paper, x[:20000], y[:20000], 64, names)
    fixture("large_12f", b, x[20000:], names)

    # Files the reader must refuse with `Unsupported`: linear trees and multiclass.
    names = ["l0", "l1"]
    x = rng.normal(size=(1000, 2))
    y = 2 * x[:, 0] + x[:, 1] + 0.1 * rng.normal(size=1000)
    train({"linear_tree": True, "num_leaves": 4}, x, y, 3, names).save_model(
        os.path.join(OUT_DIR, "unsupported_linear_tree.txt"))
    y = rng.integers(0, 3, 1000).astype(float)
    train({"objective": "multiclass", "num_class": 3, "num_leaves": 4}, x, y, 2, names).save_model(
        os.path.join(OUT_DIR, "unsupported_multiclass.txt"))


def bits(x):
    return struct.unpack("<Q", struct.pack("<d", x))[0]


def check_written(model, csv, out, expect):
    _, x = read_csv(csv)
    raw, pred = predict_both(lgb.Booster(model_file=model), x)
    write_pred(out, raw, pred)
    print(f"LightGBM predicted {len(pred)} rows of {model} into {out}")
    if expect is None:
        return 0
    with open(expect) as f:
        lines = [l for l in f.read().splitlines() if l and not l.startswith("raw")]
    ours = [float(l.split(",")[-1]) for l in lines]
    if len(ours) != len(pred):
        print(f"row count differs: sampo {len(ours)}, LightGBM {len(pred)}")
        return 1
    diff = [i for i, (a, b) in enumerate(zip(ours, pred)) if bits(a) != bits(b)]
    print(f"{len(pred) - len(diff)} of {len(pred)} predictions bit-identical")
    return 1 if diff else 0


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser("generate")
    check = sub.add_parser("check-written")
    check.add_argument("model")
    check.add_argument("csv")
    check.add_argument("out")
    check.add_argument("--expect")
    args = parser.parse_args()
    if args.command == "generate":
        generate()
        return 0
    return check_written(args.model, args.csv, args.out, args.expect)


if __name__ == "__main__":
    sys.exit(main())
