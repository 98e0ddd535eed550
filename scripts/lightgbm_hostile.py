#!/usr/bin/env python3
"""Write the corpus of malformed LightGBM model files for sampo-trees' reader tests.

    python3 scripts/lightgbm_hostile.py

Each file is a small valid model (BASE below) with one defect. The expected error of each file
(line, field, kind) is listed in crates/sampo-trees/tests/sampo_trees/lightgbm/hostile.rs;
crashers found by fuzzing are added to the folder by hand (prefix `fuzz_`).
"""

import os

HERE = os.path.dirname(os.path.abspath(__file__))
OUT = os.path.join(HERE, "..", "crates", "sampo-trees", "tests", "data", "lightgbm", "hostile")

# Line numbers matter: the tests expect errors on these lines (1-based).
BASE = """tree
version=v4
num_class=1
num_tree_per_iteration=1
label_index=0
max_feature_idx=2
objective=regression
feature_names=a b c
feature_infos=[-1:1] [-1:1] 0:1:2:3


Tree=0
num_leaves=4
num_cat=1
split_feature=0 2 1
split_gain=1 2 3
threshold=0.5 0 -0.25
decision_type=10 1 2
left_child=1 -1 -3
right_child=2 -2 -4
leaf_value=0.1 0.2 0.3 0.4
leaf_weight=1 1 1 1
leaf_count=5 5 5 5
internal_value=0 0 0
internal_weight=4 2 2
internal_count=20 10 10
cat_boundaries=0 1
cat_threshold=5
is_linear=0
shrinkage=1


Tree=1
num_leaves=1
num_cat=0
split_feature=
split_gain=
threshold=
decision_type=
left_child=
right_child=
leaf_value=0.05
leaf_weight=
leaf_count=20
internal_value=
internal_weight=
internal_count=
is_linear=0
shrinkage=0.1


end of trees

parameters:
[boosting: gbdt]
end of parameters
"""


def replace_line(text, prefix, new_line):
    lines = text.split("\n")
    index = next(i for i, l in enumerate(lines) if l.startswith(prefix))
    if new_line is None:
        del lines[index]
    else:
        lines[index] = new_line
    return "\n".join(lines)


def chain(leaves):
    """A valid tree that is a chain `leaves - 1` splits deep."""
    internal = leaves - 1
    left = " ".join(str(-(i + 1)) for i in range(internal))
    right = " ".join(str(i + 1) if i + 1 < internal else str(-(internal + 1)) for i in range(internal))
    return "\n".join([
        "tree", "version=v4", "num_class=1", "num_tree_per_iteration=1", "label_index=0",
        "max_feature_idx=0", "objective=regression", "feature_names=x", "feature_infos=[0:1]", "",
        "Tree=0", f"num_leaves={leaves}", "num_cat=0",
        "split_feature=" + " ".join("0" for _ in range(internal)),
        "threshold=" + " ".join(str(i) for i in range(internal)),
        "decision_type=" + " ".join("2" for _ in range(internal)),
        "left_child=" + left, "right_child=" + right,
        "leaf_value=" + " ".join(str(i % 7) for i in range(leaves)),
        "shrinkage=1", "", "", "end of trees", ""])


def cases():
    b = BASE
    r = replace_line
    yield "empty", b""
    yield "whitespace_only", b"\n  \n\t\n"
    yield "not_utf8", r(b, "feature_names=", "feature_names=a b \xff").encode("utf-8").replace(
        "\xff".encode("utf-8"), b"\xff")
    yield "not_a_model", b"hello world\n"
    yield "only_tree_line", b"tree\n"
    yield "header_without_trees", "\n".join(b.split("\n")[:11]).encode()
    yield "missing_end_of_trees", b.split("end of trees")[0].encode()
    yield "truncated_in_leaf_value", b[: b.index("leaf_value=0.1 0.2") + len("leaf_value=0.1 0.2")].encode()
    yield "missing_num_class", r(b, "num_class=", None).encode()
    yield "missing_label_index", r(b, "label_index=", None).encode()
    yield "missing_feature_names", r(b, "feature_names=", None).encode()
    yield "missing_num_leaves", r(b, "num_leaves=4", None).encode()
    yield "missing_threshold", r(b, "threshold=0.5", None).encode()
    yield "missing_leaf_value", r(b, "leaf_value=0.1", None).encode()
    yield "missing_cat_threshold", r(b, "cat_threshold=", None).encode()
    yield "duplicate_key", r(b, "leaf_weight=1", "leaf_value=0.1 0.2 0.3 0.4").encode()
    yield "garbage_line_in_tree", r(b, "leaf_weight=1", "garbage").encode()
    yield "garbage_line_in_header", r(b, "objective=", "garbage").encode()
    yield "tree_index_out_of_order", r(b, "Tree=0", "Tree=5").encode()
    yield "feature_names_count", r(b, "feature_names=", "feature_names=a b").encode()
    yield "feature_infos_count", r(b, "feature_infos=", "feature_infos=[-1:1]").encode()
    yield "max_feature_idx_absurd", r(b, "max_feature_idx=", "max_feature_idx=1000000000000").encode()
    yield "max_feature_idx_big", r(b, "max_feature_idx=", "max_feature_idx=2000000000").encode()
    yield "max_feature_idx_negative", r(b, "max_feature_idx=", "max_feature_idx=-1").encode()
    yield "num_leaves_absurd", r(b, "num_leaves=4", "num_leaves=1000000000000").encode()
    yield "num_leaves_big", r(b, "num_leaves=4", "num_leaves=2000000000").encode()
    yield "num_leaves_zero", r(b, "num_leaves=4", "num_leaves=0").encode()
    yield "num_leaves_negative", r(b, "num_leaves=4", "num_leaves=-3").encode()
    yield "num_leaves_mismatch", r(b, "num_leaves=4", "num_leaves=5").encode()
    yield "num_cat_absurd", r(b, "num_cat=1", "num_cat=99").encode()
    yield "truncated_left_child", r(b, "left_child=", "left_child=1 -1").encode()
    yield "child_out_of_range", r(b, "left_child=", "left_child=1 -1 7").encode()
    yield "child_negative_out_of_range", r(b, "right_child=", "right_child=2 -2 -9").encode()
    yield "child_huge", r(b, "left_child=", "left_child=1 -1 99999999999").encode()
    yield "child_is_root", r(b, "left_child=", "left_child=0 -1 -3").encode()
    yield "shared_child", r(b, "right_child=", "right_child=1 -2 -4").encode()
    yield "shared_leaf", r(b, "left_child=", "left_child=1 -1 -1").encode()
    cycle = r(r(b, "left_child=", "left_child=-1 2 1"), "right_child=", "right_child=-2 -3 -4")
    yield "cycle", cycle.encode()
    yield "split_feature_out_of_range", r(b, "split_feature=", "split_feature=0 7 1").encode()
    yield "split_feature_negative", r(b, "split_feature=", "split_feature=0 2 -1").encode()
    yield "nan_threshold", r(b, "threshold=0.5", "threshold=nan 0 -0.25").encode()
    yield "bad_float", r(b, "threshold=0.5", "threshold=0.5 zero -0.25").encode()
    yield "huge_token", r(b, "threshold=0.5", "threshold=0.5 " + "9" * 100000 + "x -0.25").encode()
    yield "infinite_leaf_value", r(b, "leaf_value=0.1", "leaf_value=0.1 inf 0.3 0.4").encode()
    yield "decision_type_unknown_bits", r(b, "decision_type=", "decision_type=10 17 2").encode()
    yield "decision_type_missing_type_3", r(b, "decision_type=", "decision_type=12 1 2").encode()
    yield "decision_type_overflow", r(b, "decision_type=", "decision_type=10 300 2").encode()
    yield "category_index_out_of_range", r(b, "threshold=0.5", "threshold=0.5 3 -0.25").encode()
    yield "category_index_fractional", r(b, "threshold=0.5", "threshold=0.5 0.5 -0.25").encode()
    yield "cat_boundaries_not_from_zero", r(b, "cat_boundaries=", "cat_boundaries=1 1").encode()
    yield "cat_boundaries_past_end", r(b, "cat_boundaries=", "cat_boundaries=0 4000000000").encode()
    yield "cat_boundaries_count", r(b, "cat_boundaries=", "cat_boundaries=0 1 1").encode()
    decreasing = r(r(r(b, "num_cat=1", "num_cat=2"), "cat_boundaries=", "cat_boundaries=0 2 1"),
                   "cat_threshold=", "cat_threshold=5 1")
    yield "cat_boundaries_decreasing", decreasing.encode()
    yield "cat_threshold_negative", r(b, "cat_threshold=", "cat_threshold=-5").encode()
    yield "leaf_count_negative", r(b, "leaf_count=5", "leaf_count=5 -5 5 5").encode()
    yield "is_linear_bad", r(b, "is_linear=0", "is_linear=2").encode()
    yield "linear_tree", r(b, "is_linear=0", "is_linear=1").encode()
    yield "multiclass", r(b, "num_class=", "num_class=3").encode()
    yield "unknown_objective", r(b, "objective=", "objective=my_loss").encode()
    yield "unknown_version", r(b, "version=", "version=v99").encode()
    yield "binary_without_sigmoid", r(b, "objective=", "objective=binary").encode()
    yield "binary_negative_sigmoid", r(b, "objective=", "objective=binary sigmoid:-1").encode()
    # Valid files that stress the reader: a deep chain, CRLF line endings.
    yield "valid_deep_chain", chain(5000).encode()
    yield "valid_crlf", b.replace("\n", "\r\n").encode()


def main():
    os.makedirs(OUT, exist_ok=True)
    for name, data in cases():
        with open(os.path.join(OUT, name + ".txt"), "wb") as f:
            f.write(data)
    print(f"wrote {sum(1 for _ in cases())} files to {OUT}")


if __name__ == "__main__":
    main()
