#!/usr/bin/env python3
"""Per-row time of the fastest criterion sample of every benchmark of the sampo-trees inference
bench, read from criterion's saved samples.

On a shared machine other processes interrupt some samples and inflate criterion's mean; the
fastest sample (time / iterations) is the one least disturbed. Run after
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
                per_row = int(batch)
                rows.append((group, function, per_row, best / per_row, mean / per_row))
    print(f"{'benchmark':34} {'best ns/row':>12} {'mean ns/row':>12}")
    for group, function, batch, best, mean in rows:
        print(f"{group + '/' + function + '/' + str(batch):34} {best:12.1f} {mean:12.1f}")


if __name__ == "__main__":
    main()
