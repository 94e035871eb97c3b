"""Sweep throughput with 1, 2 and 4 forced CPU devices (a benchmark, not a test).

    python experiments/bench_sweep.py [--starts 4096] [--counts 1,2,4]

Each device count runs in its own process (XLA_FLAGS must be set before JAX
starts): one warm-up batch (compilation), then one timed batch of
``4 variants × starts`` through `run_batch` (sharded surrogate stage, then
certification and polish on the first device). The 1-device figure is the
baseline of the same run. On an accelerator machine run it with ``--counts 1``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

CHILD = r"""
import json, sys, time
import jax, numpy as np
import espijax as ej
from espijax import OptimizeConfig, make_problems, run_batch
starts = int(sys.argv[1])
variants = [1, 2, 3, 4]
problems = make_problems(variants)
cfg = OptimizeConfig()
z0 = np.asarray(ej.sample_starts(jax.random.PRNGKey(0), variants, starts, False))
run_batch(problems, z0, cfg, jax.devices())  # compile
t = time.perf_counter()
out = run_batch(problems, z0, cfg, jax.devices())
dt = time.perf_counter() - t
best = np.where(out.cert.certified & out.valid, out.cert.hinf, np.inf).min(axis=1)
print(json.dumps({"devices": len(jax.devices()), "kind": jax.devices()[0].device_kind, "seconds": dt,
                  "starts_per_s": len(variants) * starts / dt, "best": best.tolist()}))
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--starts", type=int, default=4096, help="starts per variant (default 4096)")
    ap.add_argument("--counts", default="1,2,4", help="device counts (default 1,2,4)")
    args = ap.parse_args()
    rows = []
    for n in (int(c) for c in args.counts.split(",")):
        env = dict(os.environ)
        env["XLA_FLAGS"] = (env.get("XLA_FLAGS", "") + f" --xla_force_host_platform_device_count={n}").strip()
        t = time.perf_counter()
        out = subprocess.run(
            [sys.executable, "-c", CHILD, str(args.starts)], env=env, capture_output=True, text=True, check=True
        )
        row = json.loads(out.stdout.strip().splitlines()[-1])
        row["wall_with_compile_s"] = time.perf_counter() - t
        rows.append(row)
    base = rows[0]["starts_per_s"]
    print(f"sweep batch: 4 variants × {args.starts} starts (adam 120 steps, certify, polish), {os.cpu_count()} cores")
    print(f"{'devices':>8} {'kind':>6} {'batch s':>9} {'starts/s':>9} {'vs first':>9}  best ‖·‖∞ per variant")
    for r in rows:
        best = ", ".join(f"{b:.7g}" for b in r["best"])
        print(
            f"{r['devices']:>8} {r['kind'][:6]:>6} {r['seconds']:>9.2f} {r['starts_per_s']:>9.1f} "
            f"{r['starts_per_s'] / base:>8.2f}×  {best}"
        )


if __name__ == "__main__":
    main()
