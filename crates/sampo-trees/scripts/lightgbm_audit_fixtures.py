#!/usr/bin/env python3
"""Audit fixtures: LightGBM models of kinds the main fixtures do not cover (needs lightgbm 4.x, numpy).

Never needed by CI: the files are committed under crates/sampo-trees/tests/data/lightgbm/audit/
and `tests/sampo_trees/lightgbm/audit.rs` reads them.

    python3 crates/sampo-trees/scripts/lightgbm_audit_fixtures.py generate
        Per model NAME: NAME.txt (saved by LightGBM), NAME.input.csv (header = feature names,
        empty field = NaN), NAME.pred.csv (LightGBM's raw,pred per row, %.17g). Files LightGBM
        writes that sampo-trees refuses are saved as unsupported_NAME.txt. The trained_*.txt
        models are LightGBM's fits of tests/data/train/friedman12/train.csv, which
        tests/train/behaviour.rs compares with sampo's.

    python3 crates/sampo-trees/scripts/lightgbm_audit_fixtures.py generate-tiny
        Only the tiny-data fits (also part of `generate`): tiny_friedman.csv and
        tiny_friedman_nan.csv (200 rows of an 8-feature Friedman-1 set, the second with 10 % NaN)
        and LightGBM's fits of their first 40 and 200 rows with min_data_in_leaf=1 and
        min_data_in_bin=1 (tiny_NAME.txt, .input.csv, .pred.csv), which
        tests/train/behaviour.rs trains sampo on and compares bit for bit.

    python3 crates/sampo-trees/scripts/lightgbm_audit_fixtures.py generate-v3
        With lightgbm 3.3.x (numpy < 2) instead: the format-v3 files v3_*.txt (regression with
        NaN, categorical, zero as missing, binary) and unsupported_v3_linear_tree.txt.

    python3 crates/sampo-trees/scripts/lightgbm_audit_fixtures.py check-written DIR
        For every DIR/NAME.txt written by sampo-trees (e.g. by the `audit` test with
        SAMPO_AUDIT_WRITE=DIR), load it with LightGBM, predict the fixture's NAME.input.csv and
        compare with the committed NAME.pred.csv bit for bit; exit 1 on any difference.
"""

import glob
import math
import os
import struct
import sys

import lightgbm as lgb
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
OUT = os.path.join(HERE, "..", "tests", "data", "lightgbm", "audit")
SEED = 20261225


def g17(x):
    return "%.17g" % x


def write_csv(path, names, rows):
    """Shortest round-trip decimal per value (`repr`), empty for NaN."""
    with open(path, "w") as f:
        f.write(",".join(names) + "\n")
        for row in rows:
            f.write(",".join("" if math.isnan(v) else repr(float(v)) for v in row) + "\n")


def read_csv(path):
    with open(path) as f:
        lines = f.read().splitlines()
    rows = [[float("nan") if s == "" else float(s) for s in l.split(",")] for l in lines[1:]]
    return np.array(rows, dtype=np.float64)


def thresholds(text):
    """(feature, threshold) of every numerical split in a saved model."""
    out, feats, thr = [], None, None
    for line in text.splitlines():
        if line.startswith("split_feature="):
            feats = [int(t) for t in line.split("=", 1)[1].split()]
        elif line.startswith("threshold="):
            thr = [float(t) for t in line.split("=", 1)[1].split()]
        elif line.startswith("decision_type=") and feats:
            dts = [int(t) for t in line.split("=", 1)[1].split()]
            out += [(f, t) for f, t, d in zip(feats, thr, dts) if d & 1 == 0]
            feats = None
    return out


def input_rows(rng, x, text, edges):
    """The given rows (rounded to 4 digits, to keep the files small), rows with one feature on a threshold or one ulp beside it, and rows of
    special values (signed zeros, values around LightGBM's zero threshold, NaN, +-inf, huge)."""
    splits = thresholds(text)
    x = np.where(np.isfinite(x), np.round(x, 4), x)
    extra = []
    for _ in range(edges if splits else 0):
        f, t = splits[rng.integers(len(splits))]
        row = x[rng.integers(len(x))].copy()
        row[f] = [t, np.nextafter(t, -np.inf), np.nextafter(t, np.inf)][rng.integers(3)]
        extra.append(row)
    specials = [0.0, -0.0, 1e-36, -1e-36, 1e-35, -1e-35, 1.0000000180025095e-35, float("nan"),
                1e300, -1e300, float("inf"), -float("inf")]
    rows = [x] + ([np.array(extra)] if extra else []) + [np.full((len(specials), x.shape[1]), 0.0)]
    for i, v in enumerate(specials):
        rows[-1][i, :] = v
    return np.vstack(rows)


def fixture(name, booster, x, names=None, edges=60, save=None):
    path = os.path.join(OUT, name + ".txt")
    booster.save_model(path, **(save or {}))
    with open(path) as f:
        text = f.read()
    loaded = lgb.Booster(model_file=path)
    names = names or loaded.feature_name()
    rng = np.random.default_rng(SEED + 1)
    csv = os.path.join(OUT, name + ".input.csv")
    write_csv(csv, names, input_rows(rng, x, text, edges))
    xr = read_csv(csv)  # predict exactly what the Rust test reads
    raw, pred = loaded.predict(xr, raw_score=True), loaded.predict(xr)
    with open(os.path.join(OUT, name + ".pred.csv"), "w") as f:
        f.write("raw,pred\n")
        for r, p in zip(raw, pred):
            f.write(g17(r) + "," + g17(p) + "\n")
    print(f"{name}: {loaded.num_trees()} trees, {len(xr)} rows")


def train(params, x, y, rounds, names=None, categorical=(), **kw):
    base = {"verbose": -1, "seed": SEED, "deterministic": True, "num_threads": 1}
    base.update(params)
    data = lgb.Dataset(x, y, feature_name=names or "auto",
                       categorical_feature=list(categorical) or "auto", free_raw_data=False)
    valid = kw.pop("valid", None)
    sets = [lgb.Dataset(valid[0], valid[1], reference=data)] if valid else []
    return lgb.train(base, data, num_boost_round=rounds, valid_sets=sets, **kw)


def generate():
    os.makedirs(OUT, exist_ok=True)
    for old in glob.glob(os.path.join(OUT, "*")):
        if not (old.endswith(".md") or "v3_" in os.path.basename(old)):
            os.remove(old)
    rng = np.random.default_rng(SEED)

    # Friedman-1 (5 informative of 8 features) with 10 % NaN.
    n = 1500
    x = rng.uniform(0, 1, (n, 8))
    y = (10 * np.sin(np.pi * x[:, 0] * x[:, 1]) + 20 * (x[:, 2] - 0.5) ** 2 + 10 * x[:, 3]
         + 5 * x[:, 4] + rng.normal(size=n))
    xn = x.copy()
    xn[rng.random(xn.shape) < 0.1] = np.nan
    tr, te = slice(0, 1200), slice(1200, 1300)
    small = {"num_leaves": 7}

    # Regression objectives (identity output) and the log-link ones (exp output).
    positive = np.abs(y) + 0.5
    for obj, extra, target in [
        ("regression_l1", {}, y), ("huber", {"alpha": 2.0}, y), ("quantile", {"alpha": 0.9}, y),
        ("fair", {}, y), ("mape", {}, positive), ("gamma", {}, positive),
        ("tweedie", {"tweedie_variance_power": 1.3}, positive),
    ]:
        b = train({"objective": obj, **small, **extra}, xn[tr], target[tr], 6)
        fixture("objective_" + obj, b, xn[te])

    # Binary with another sigmoid slope, cross-entropy, a custom objective (no objective line).
    labels = (y > np.median(y)).astype(float)
    fixture("binary_sigmoid_half",
            train({"objective": "binary", "sigmoid": 0.5, **small}, xn[tr], labels[tr], 6), xn[te])
    fixture("cross_entropy",
            train({"objective": "cross_entropy", **small}, xn[tr], labels[tr], 6), xn[te])
    fixture("custom_objective",
            train({"objective": lambda p, d: (p - d.get_label(), np.ones_like(p)), **small},
                  xn[tr], y[tr], 6), xn[te])

    # NaN in training but use_missing=false: missing type None, NaN predicted as 0.
    fixture("use_missing_false", train({"use_missing": False, **small}, xn[tr], y[tr], 6), xn[te])
    # Zeros as missing together with NaN inputs.
    xz = xn.copy()
    xz[rng.random(xz.shape) < 0.2] = 0.0
    fixture("zero_as_missing_nan", train({"zero_as_missing": True, **small}, xz[tr], y[tr], 6), xz[te])

    # Dart, GOSS, extremely randomised trees, monotone constraints, L1/L2 and path smoothing.
    for name, p in [("dart", {"boosting": "dart"}), ("goss", {"data_sample_strategy": "goss"}),
                    ("extra_trees", {"extra_trees": True}),
                    ("monotone", {"monotone_constraints": [1, 1, 0, 1, 1, 0, 0, 0]}),
                    ("regularised", {"lambda_l1": 1.0, "lambda_l2": 5.0, "path_smooth": 2.0})]:
        fixture(name, train({**small, **p}, xn[tr], y[tr], 6), xn[te])

    # Early stopping: the file saved at the best iteration, and a slice of iterations.
    b = train({"num_leaves": 7, "learning_rate": 0.5}, xn[:900], y[:900], 300,
              valid=(xn[900:1200], y[900:1200]), keep_training_booster=True,
              callbacks=[lgb.early_stopping(3, verbose=False)])
    assert 0 < b.best_iteration < b.current_iteration(), (b.best_iteration, b.current_iteration())
    fixture("early_stopping_best", b, xn[te])
    fixture("iterations_2_to_5", b, xn[te], save={"start_iteration": 2, "num_iteration": 4})

    # Single-leaf trees: a constant target (one tree, one leaf), and splits refused by
    # min_data_in_leaf without boost_from_average (LightGBM still makes that tree the mean).
    fixture("constant_target", train(small, x[tr], np.full(1200, 3.25), 6), x[te], edges=0)
    fixture("no_split_no_average",
            train({**small, "min_data_in_leaf": 5000, "boost_from_average": False},
                  x[tr], y[tr], 6), x[te], edges=0)

    # Categorical: 100 categories and 5 levels, no NaN in training (LightGBM gives the splits
    # missing type NaN and None), inputs outside the categories seen.
    xc = np.column_stack([rng.integers(0, 100, 1500), rng.normal(size=1500),
                          rng.integers(0, 5, 1500)]).astype(float)
    effect = rng.normal(size=100) * 3
    yc = effect[xc[:, 0].astype(int)] + xc[:, 1] + xc[:, 2] + 0.1 * rng.normal(size=1500)
    b = train({"num_leaves": 7, "min_data_per_group": 5, "cat_smooth": 1, "max_cat_threshold": 64},
              xc[tr], yc[tr], 6, names=["cat100", "num", "cat5"], categorical=[0, 2])
    xi = xc[te].copy()
    xi[:30, 0] = [-1, -0.5, 0.5, 99, 100, 127, 128, 1e9, 2.0 ** 31, np.nan] * 3
    xi[:30, 2] = [np.nan, -1, 4.9, 5, 31, 32, 1e20, -0.0, 0.9999, 3] * 3
    fixture("categorical_100", b, xi)

    # A very deep tree (depth 126): targets doubling along one feature make a chain of splits
    # that each peel off a row or two (LightGBM keeps labels in float32, hence 2^-125..2^124).
    xd = np.sort(rng.uniform(0, 1, 250))[:, None]
    yd = 2.0 ** (np.arange(250) - 125)
    b = train({"num_leaves": 500, "min_data_in_leaf": 1, "min_data_in_bin": 1,
               "min_sum_hessian_in_leaf": 0, "max_bin": 2000, "learning_rate": 1.0,
               "boost_from_average": False}, xd, yd, 1)
    fixture("deep_chain", b, rng.uniform(0, 1, (200, 1)))

    # 600 features (inputs with 2 decimals to keep the file small).
    xm = rng.normal(size=(1200, 600))
    ym = xm[:, :40].sum(axis=1) + 2 * xm[:, 599]
    b = train({"num_leaves": 7, "feature_fraction": 0.5}, xm[:1000], ym[:1000], 8)
    fixture("many_features_600", b, np.round(xm[1000:1020], 2), edges=10)

    # Feature names LightGBM accepts: a space (LightGBM writes `_`), a tab, `=`, non-ASCII.
    names = ["has space", "tab\there", "a=b", "temp°C", "Ω", "x/y", "f(0)", "q#1"]
    b = train(small, xn[tr], y[tr], 6, names=names)
    fixture("odd_feature_names", b, xn[te])

    # Log-link models from diverging fits on zero-heavy counts: gamma's one (learning rate 2)
    # tree has a leaf near -1474 (exp gives 0 there, every prediction is finite); poisson's has
    # (learning rate 30) a leaf near +834, where LightGBM predicts inf (sampo refuses the file).
    xl = rng.normal(size=(2000, 3))
    counts = rng.poisson(np.exp(2.5 * xl[:, 0] - 3)).astype(float)
    log_link = {"num_leaves": 3, "min_data_in_leaf": 1}
    b = train({"objective": "gamma", "learning_rate": 2.0, **log_link}, xl, counts + 1e-3, 200)
    fixture("gamma_huge_negative_leaf", b, xl[:100])
    b = train({"objective": "poisson", "learning_rate": 30.0, **log_link}, xl, counts, 100)
    assert np.isinf(b.predict(xl)).any()
    b.save_model(os.path.join(OUT, "refused_poisson_overflow.txt"))

    # Trained on the committed training fixture, for sampo's trainer to match: no split in the
    # first tree (min_data_in_leaf above the rows) without boost_from_average, and five
    # ordinary iterations without boost_from_average.
    friedman = os.path.join(HERE, "..", "tests", "data", "train", "friedman12", "train.csv")
    data = np.genfromtxt(friedman, delimiter=",", skip_header=1)
    fx, fy = data[:, :-1], data[:, -1]
    for name, p, rounds in [("trained_no_split_no_average", {"min_data_in_leaf": 100000}, 3),
                            ("trained_no_average", {}, 5)]:
        b = train({"boost_from_average": False, "force_row_wise": True, **p}, fx, fy, rounds)
        b.save_model(os.path.join(OUT, name + ".txt"))
        print(f"{name}: {b.num_trees()} trees")

    generate_tiny()

    # Kinds sampo-trees refuses with a typed error (Unsupported).
    ym3 = np.digitize(y, np.quantile(y, [0.33, 0.66])).astype(float)
    train({"objective": "multiclassova", "num_class": 3, "num_leaves": 4}, xn[tr], ym3[tr], 2) \
        .save_model(os.path.join(OUT, "unsupported_multiclassova.txt"))
    train({"objective": "cross_entropy_lambda", "num_leaves": 4}, xn[tr], labels[tr], 2) \
        .save_model(os.path.join(OUT, "unsupported_cross_entropy_lambda.txt"))


TINY_PARAMS = {"min_data_in_leaf": 1, "min_data_in_bin": 1}
TINY_ROUNDS = 10


def generate_tiny():
    """Leaves of one or two rows, where LightGBM's kEpsilon terms in the hessian sums are not
    lost in rounding (its own rng, so that the other fixtures do not change)."""
    rng = np.random.default_rng(SEED + 4)
    n = 200
    x = rng.uniform(0, 1, (n, 8))
    y = (10 * np.sin(np.pi * x[:, 0] * x[:, 1]) + 20 * (x[:, 2] - 0.5) ** 2 + 10 * x[:, 3]
         + 5 * x[:, 4] + rng.normal(size=n))
    xn = x.copy()
    xn[rng.random(xn.shape) < 0.1] = np.nan
    names = [f"x{i}" for i in range(8)]
    for suffix, xs in [("", x), ("_nan", xn)]:
        # Rounded to 6 digits (small files); the fits read the CSV back, as the Rust test does.
        xs = np.where(np.isfinite(xs), np.round(xs, 6), xs)
        csv = os.path.join(OUT, f"tiny_friedman{suffix}.csv")
        write_csv(csv, names + ["y"], np.column_stack([xs, np.round(y, 6)]))
        data = read_csv(csv)
        for rows in [40, 200]:
            b = train(TINY_PARAMS, data[:rows, :-1], data[:rows, -1], TINY_ROUNDS, names=names)
            fixture(f"tiny_{rows}{suffix}", b, data[:40, :-1], edges=20)


def generate_v3():
    assert lgb.__version__.startswith("3."), lgb.__version__
    rng = np.random.default_rng(SEED + 3)
    n = 1500
    x = rng.uniform(0, 1, (n, 6))
    y = (10 * np.sin(np.pi * x[:, 0] * x[:, 1]) + 20 * (x[:, 2] - 0.5) ** 2 + 10 * x[:, 3]
         + rng.normal(size=n))
    x[rng.random(x.shape) < 0.1] = np.nan
    x = np.column_stack([x, rng.integers(0, 40, n)])
    y = y + 4 * (x[:, 6] % 3)
    labels = (y > np.median(y)).astype(float)
    inputs = x[1200:1300].copy()
    inputs[:10, 6] = [-1, np.nan, 40, 100, 0.5, 2.0 ** 31, 1e300, -0.0, 39.99, 5]
    for name, params, target, categorical in [
        ("v3_regression_nan", {"num_leaves": 7}, y, ()),
        ("v3_categorical", {"num_leaves": 7, "min_data_per_group": 5, "cat_smooth": 1}, y, (6,)),
        ("v3_zero_as_missing", {"num_leaves": 7, "zero_as_missing": True}, y, ()),
        ("v3_binary", {"objective": "binary", "num_leaves": 7}, labels, ()),
    ]:
        fixture(name, train(params, x[:1200], target[:1200], 6, categorical=categorical), inputs)
    train({"linear_tree": True, "num_leaves": 4}, np.nan_to_num(x[:1200]), y[:1200], 2) \
        .save_model(os.path.join(OUT, "unsupported_v3_linear_tree.txt"))


def bits(v):
    return struct.unpack("<Q", struct.pack("<d", v))[0]


def check_written(directory):
    bad = 0
    files = sorted(glob.glob(os.path.join(directory, "*.txt")))
    for path in files:
        name = os.path.basename(path)[:-4]
        xr = read_csv(os.path.join(OUT, name + ".input.csv"))
        b = lgb.Booster(model_file=path)
        raw, pred = b.predict(xr, raw_score=True), b.predict(xr)
        with open(os.path.join(OUT, name + ".pred.csv")) as f:
            want = [tuple(float(v) for v in l.split(",")) for l in f.read().splitlines()[1:]]
        diff = sum(bits(r) != bits(w[0]) or bits(p) != bits(w[1]) for r, p, w in zip(raw, pred, want))
        bad += diff + (len(want) != len(pred))
        print(f"{name}: {len(pred) - diff} of {len(want)} rows bit-identical")
    print(f"{len(files)} files, lightgbm {lgb.__version__}")
    return 1 if bad or not files else 0


def main():
    if sys.argv[1:] == ["generate"]:
        generate()
        return 0
    if sys.argv[1:] == ["generate-tiny"]:
        generate_tiny()
        return 0
    if sys.argv[1:] == ["generate-v3"]:
        generate_v3()
        return 0
    if len(sys.argv) == 3 and sys.argv[1] == "check-written":
        return check_written(sys.argv[2])
    print(__doc__)
    return 2


if __name__ == "__main__":
    sys.exit(main())
