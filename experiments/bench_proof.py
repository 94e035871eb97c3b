"""Benchmark (not a test): what the exact proofs cost.

Prints, in one run on this machine:

- the time of one proof (`espijax.prove_point`: exact loop, Routh array, H∞ enclosure, grid
  and continuous band), SISO and MISO, for the certified optimum of each variant;
- the extra time on ``espijax optimize --variant all`` (64 starts per variant): the whole
  command's wall time, next to the time its proofs take (`attach_proofs` on its own JSON,
  with the proof blocks removed), and their share.

    python3 experiments/bench_proof.py [--starts 64] [--repeats 3]
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time

import espijax as ej


def _median_seconds(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def _strip(doc):
    """The document without its proof blocks (what the verb had before proving)."""
    if isinstance(doc, dict):
        return {k: _strip(v) for k, v in doc.items() if k != "proof"}
    if isinstance(doc, list):
        return [_strip(v) for v in doc]
    return doc


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--starts", type=int, default=64)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()

    t0 = time.perf_counter()
    run = subprocess.run(
        [sys.executable, "-m", "espijax", "optimize", "--variant", "all", "--starts", str(args.starts), "--json"],
        capture_output=True,
        text=True,
        check=True,
    )
    wall = time.perf_counter() - t0
    doc = json.loads(run.stdout)
    bare = _strip(doc)
    proof_seconds = _median_seconds(lambda: ej.attach_proofs(_strip(bare)), args.repeats)
    points = len(ej.points_of(bare, "bench"))

    siso = ej.ExactProblem.of((1.0, 0.598, 374.0), (200.0, 0.7), (150.0, 100.0), 6.0)
    miso = ej.ExactProblem.of(
        (1.0, 0.598, 374.0), (200.0, 0.7), (150.0, 100.0), 6.0, {"observer_gain": 100.0, "velocity_corner": 2000.0}
    )
    print(f"espijax {ej.__version__}; {args.repeats} repeats, medians")
    print()
    print("| variant | SISO proof [ms] | MISO proof (observer, velocity filter) [ms] |")
    print("|---|---|---|")
    for v in doc["variants"]:
        params = v["params"]
        s = _median_seconds(lambda p=params, var=v["variant"]: ej.prove_point(var, p, siso), args.repeats)
        m = _median_seconds(lambda p=params, var=v["variant"]: ej.prove_point(var, p, miso), args.repeats)
        print(f"| ESπ{v['variant']} | {1e3 * s:.0f} | {1e3 * m:.0f} |")
    print()
    print(f"| `espijax optimize --variant all --starts {args.starts}` | seconds |")
    print("|---|---|")
    print(f"| whole command, proofs included | {wall:.1f} |")
    print(f"| its proofs ({points} points, duplicates proven once) | {proof_seconds:.2f} |")
    print(f"| share of the command | {100 * proof_seconds / wall:.1f} % |")


if __name__ == "__main__":
    main()
