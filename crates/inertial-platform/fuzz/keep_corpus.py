#!/usr/bin/env python3
"""Refreshes the committed corpus of one target from a minimized one.

Usage: keep_corpus.py MERGED DEST

MERGED holds libFuzzer's `-set_cover_merge=1` minimization of a run (README.md); DEST is
`../tests/data/fuzz/<target>/`. Its inputs named by a SHA-1 (the fuzzer's names) are replaced
by the 100 smallest inputs of MERGED plus every 15th of the rest by size, to keep the
repository small; the named files (seeds `valid-*`, `bad*`, regression inputs `crash-*`)
stay, and inputs equal to one of them are not kept twice.
"""

import hashlib
import os
import re
import sys


def is_named(name):
    return not re.fullmatch(r"[0-9a-f]{40}", name)


def main():
    merged, dest = sys.argv[1], sys.argv[2]
    named = set()
    for name in os.listdir(dest):
        if is_named(name):
            with open(os.path.join(dest, name), "rb") as f:
                named.add(hashlib.sha1(f.read()).hexdigest())
    inputs = []
    for name in os.listdir(merged):
        with open(os.path.join(merged, name), "rb") as f:
            data = f.read()
        sha = hashlib.sha1(data).hexdigest()
        if sha not in named:
            inputs.append((len(data), sha, data))
    inputs.sort()
    kept = inputs[:100] + inputs[100:][::15]
    old = [name for name in os.listdir(dest) if not is_named(name)]
    for name in old:
        os.remove(os.path.join(dest, name))
    for _, sha, data in kept:
        with open(os.path.join(dest, sha), "wb") as f:
            f.write(data)
    print(
        f"{len(inputs)} minimized inputs (besides {len(named)} named files): kept {len(kept)}, "
        f"replacing {len(old)}"
    )


if __name__ == "__main__":
    main()
