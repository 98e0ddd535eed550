#!/usr/bin/env python3
"""Instructions per row of the compiled inference, counted by callgrind (deterministic, unlike
wall-clock time on a shared machine).

Builds the `inference` bench, runs one of its benchmarks under valgrind's callgrind with counting
switched on only inside `CompiledEnsemble::predict_batch*`, and prints the instructions per call
and per row. Needs valgrind; not used by CI.

Usage (from the workspace root):
    python3 scripts/callgrind_inference.py                      # lightgbm_12f/compiled/50
    python3 scripts/callgrind_inference.py lightgbm_2f/table/50
"""
import re
import subprocess
import sys
import tempfile
from pathlib import Path


def bench_binary(package: str = "sampo-trees", bench: str = "inference") -> str:
    """Builds `cargo bench -p PACKAGE --bench BENCH` and returns the executable's path."""
    build = subprocess.run(
        ["cargo", "bench", "-p", package, "--bench", bench, "--no-run"],
        capture_output=True, text=True, check=True,
    )
    match = re.search(rf"Executable benches/{bench}\.rs \(([^)]+)\)", build.stderr)
    if not match:
        sys.exit("could not find the bench executable in cargo's output:\n" + build.stderr)
    # Absolute, so that callers may run it from another directory (the platform's bench).
    return str(Path(match.group(1)).resolve())


def main() -> None:
    bench = sys.argv[1] if len(sys.argv) > 1 else "lightgbm_12f/compiled/50"
    batch = int(bench.rsplit("/", 1)[1])
    binary = bench_binary()
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "callgrind.out"
        subprocess.run(
            ["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}",
             "--toggle-collect=*CompiledEnsemble*predict_batch*",
             binary, "--bench", f"^{re.escape(bench)}$", "--profile-time", "1"],
            capture_output=True, text=True, check=True,
        )
        text = out.read_text()
    total = int(re.search(r"^(?:summary|totals): (\d+)", text, re.M).group(1))
    # Calls into predict_batch* (counting is on only inside them, so all calls come from outside).
    # Callgrind names a function once, `(id) name`, and later by `(id)` alone.
    names = dict(re.findall(r"^c?fn=\((\d+)\) (.+)$", text, re.M))
    calls = sum(
        int(n)
        for fid, n in re.findall(r"^cfn=\((\d+)\)[^\n]*\ncalls=(\d+)", text, re.M)
        if "predict_batch" in names.get(fid, "")
    )
    if calls == 0:
        sys.exit(f"no calls of predict_batch* recorded for {bench}")
    print(f"{bench}: {total} instructions in {calls} calls: "
          f"{total / calls:.0f} per call, {total / calls / batch:.0f} per row")


if __name__ == "__main__":
    main()
