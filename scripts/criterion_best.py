#!/usr/bin/env python3
"""Per-row time of the fastest criterion sample of every benchmark of the sampo-trees inference
bench, read from criterion's saved samples.

On a shared machine other processes interrupt some samples and inflate criterion's mean; the
fastest sample (time / iterations) is the one least disturbed. Also printed: the mean over all
samples and criterion's own estimate (what it prints as `time:`), per row. Run after
`cargo bench -p sampo-trees --bench inference`, from the repository root:
    python3 scripts/criterion_best.py [target/criterion]
Benchmark ids are GROUP/FUNCTION/BATCH; the per-row time divides by BATCH.
"""

import json
import os
import sys


def main():
    root = sys.argv[1] if len(sys.argv) > 1 else os.path.join("target", "criterion")
    rows = []
    for group in sorted(os.listdir(root)):
        group_dir = os.path.join(root, group)
        if not os.path.isdir(group_dir) or group == "report":
            continue
        for function in sorted(os.listdir(group_dir)):
            function_dir = os.path.join(group_dir, function)
            if not os.path.isdir(function_dir) or function == "report":
                continue
            for batch in sorted(os.listdir(function_dir), key=lambda b: (len(b), b)):
                path = os.path.join(function_dir, batch, "new", "sample.json")
                if not os.path.exists(path):
                    continue
                with open(path) as f:
                    sample = json.load(f)
                best = min(t / n for t, n in zip(sample["times"], sample["iters"]))
                mean = sum(sample["times"]) / sum(sample["iters"])
                # Criterion's own point estimate, the one it prints as `time:` (the slope of
                # the linear fit when it has one).
                with open(os.path.join(os.path.dirname(path), "estimates.json")) as f:
                    estimates = json.load(f)
                typical = (estimates.get("slope") or estimates["mean"])["point_estimate"]
                per_row = int(batch)
                rows.append(
                    (group, function, per_row, best / per_row, mean / per_row, typical / per_row)
                )
    print(f"{'benchmark':34} {'best ns/row':>12} {'mean ns/row':>12} {'criterion ns/row':>17}")
    for group, function, batch, best, mean, typical in rows:
        name = group + "/" + function + "/" + str(batch)
        print(f"{name:34} {best:12.1f} {mean:12.1f} {typical:17.1f}")


if __name__ == "__main__":
    main()
