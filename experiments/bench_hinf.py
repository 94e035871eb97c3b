"""Benchmark: exact peak search batched over controllers vs a numpy dense grid.

    python experiments/bench_hinf.py [--n 1000] [--grid 20000]

Prints the time per controller of `espijax.hinf_norm` (jit + vmap over the
batch, after compilation; compile time separately) side by side with a numpy
evaluation of the same objective on a dense log grid, and the largest
disagreement between the two. The exact peak can never be below the grid's
maximum; where the grid is lower, it missed part of a peak.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

import espijax as ej

sys.path.insert(0, str(Path(__file__).parent))
from _numpy_model import objective_dense  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1000, help="controllers (default 1000)")
    ap.add_argument("--grid", type=int, default=20000, help="numpy grid points, 1e-2..1e6 rad/s")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()

    rng = np.random.default_rng(args.seed)
    variants = rng.integers(1, 5, args.n)
    p1 = np.where(
        variants <= 2,
        np.exp(rng.uniform(np.log(0.5), np.log(50), args.n)),
        np.exp(rng.uniform(np.log(300), np.log(2e4), args.n)),
    )
    p2 = np.exp(rng.uniform(np.log(0.01), np.log(2.0), args.n))
    theta = np.stack([p1, p2], axis=1)

    def one(v, th):
        row = ej.objective_row(v, ej.from_thesis(v, th))
        return ej.hinf_norm(row.num, row.den)

    batched = jax.jit(jax.vmap(one))
    v_j, th_j = jnp.asarray(variants), jnp.asarray(theta)
    t0 = time.perf_counter()
    jax.block_until_ready(batched(v_j, th_j))
    compile_s = time.perf_counter() - t0
    reps = 3
    t0 = time.perf_counter()
    for _ in range(reps):
        peaks = jax.block_until_ready(batched(v_j, th_j))
    exact_s = (time.perf_counter() - t0) / reps

    omega = np.logspace(-2, 6, args.grid)
    t0 = time.perf_counter()
    dense = np.array([objective_dense(int(v), th, omega) for v, th in zip(variants, theta, strict=True)])
    dense_s = time.perf_counter() - t0

    exact = np.asarray(peaks.value)
    rel = (dense - exact) / exact
    print(f"controllers: {args.n} (ESπ1-4 mixed, log-uniform thesis parameters), CPU: {jax.devices()[0]}")
    print(f"{'method':<34}{'time/controller':>18}{'total':>12}")
    print(f"{'espijax exact peak (jit+vmap)':<34}{exact_s / args.n * 1e6:>15.1f} µs{exact_s:>10.3f} s")
    label = f"numpy dense grid ({args.grid} pts)"
    print(f"{label:<34}{dense_s / args.n * 1e6:>15.1f} µs{dense_s:>10.3f} s")
    print(f"compile time (once): {compile_s:.2f} s; speed-up {dense_s / exact_s:.1f}x")
    print(f"grid above exact (must be <= rounding): max {rel.max():+.2e}")
    print(
        f"grid below exact (peak missed by grid): max {-rel.min():.2e} relative, "
        f"{int(np.sum(rel < -1e-6))} of {args.n} controllers below by > 1e-6"
    )


if __name__ == "__main__":
    main()
