"""Benchmark: the espijax multi-start sweep vs a scipy.optimize loop, in one run.

    python experiments/bench_optimize.py [--starts 1024] [--scipy-starts 16] [--method SLSQP]

espijax: 4 variants × N starts through `espijax.optimize` (surrogate stage,
certification of every end point, exact polish, local check); the first call
compiles, the second is timed. scipy: a plain loop of scipy.optimize.minimize
(SLSQP or COBYLA) over a numpy dense-grid objective (2000 points, 1..1e4 rad/s,
plus the ω → ∞ limit) with the thesis-grid constraint, finite-difference
gradients. Both best points are re-evaluated with the exact machinery.

``--whole-process`` also times a whole ``espijax optimize --variant all --starts N --json``
process, start-up included, with a warm cache folder (a first process fills it; the median of
three), against the same scipy loop's starts per second.

``--routes`` times, instead of the above, the thesis problem through both pipelines, warm, in fresh processes:
``espijax optimize --variant N`` (the thesis pipeline, `espijax.tuning`) against ``espijax optimize --problem
experiments/problems/thesis_table41_espiN.toml`` (the design route, `espijax.design`) for N = 1..4, in
interleaved rounds (A, B, A, B, ...: on a shared machine only ratios within one run mean anything), after
one untimed run of each that fills a fresh cache folder; it prints the median wall and CPU time (user + sys
of the process and its threads) per variant and route, their ratio design/thesis, and the four's totals.
``--rounds`` sets the rounds (default 5).

``--baseline DIR`` (another checkout of espijax, e.g. ``git worktree add /tmp/base REV``) times the
espijax sweep (compile, then the timed call) in fresh processes of this tree and of DIR, alternately,
``--baseline-repeats`` times each, and prints both with their ratio: a change's cost beside the old code.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

import espijax as ej
from espijax import SurrogateConfig

sys.path.insert(0, str(Path(__file__).parent))
from _numpy_model import margin_grid, objective_dense  # noqa: E402

VARIANTS = (1, 2, 3, 4)


def scipy_sweep(n: int, method: str, seed: int):
    from scipy.optimize import minimize

    omega = np.logspace(0, 4, 2000)
    key = jax.random.PRNGKey(seed)
    z0 = np.asarray(ej.sample_starts(key, list(VARIANTS), n, False))
    best = {}
    t0 = time.perf_counter()
    for i, v in enumerate(VARIANTS):
        dims = 1 if v in (1, 3) else 2

        def full(x, dims=dims):
            th = np.ones(2)
            th[:dims] = np.exp(x)
            return th

        for z in z0[i]:
            with np.errstate(all="ignore"):  # SLSQP may probe non-finite points
                res = minimize(
                    lambda x, v=v: np.log(objective_dense(v, full(x), omega)),
                    z[:dims],
                    method=method,
                    constraints=[{"type": "ineq", "fun": lambda x, v=v: -margin_grid(v, full(x))}],
                    options={"maxiter": 200},
                )
            th = full(res.x)
            # SLSQP meets constraints to its tolerance, not exactly: accept 1e-6 dB and
            # print the exact margin of the chosen point below
            if margin_grid(v, th) <= 1e-6:
                val = objective_dense(v, th, omega)
                if val < best.get(v, (np.inf,))[0]:
                    best[v] = (val, th)
    return time.perf_counter() - t0, best


def exact_value(v: int, theta) -> tuple[float, float]:
    """Exact ‖·‖∞ and exact grid margin of a scipy end point (numpy's feasibility is not a certificate)."""
    ev = ej.evaluate(v, ej.from_thesis(v, jnp.asarray(theta)))
    return ev.hinf, ev.impedance_margin_db


def cost_per_step(n: int) -> float:
    """µs of surrogate value+gradient per start, batched over 4 variants × n starts."""
    prob = ej.Problem(
        jnp.asarray(VARIANTS),
        *(jax.tree.map(lambda x: jnp.full(4, x), t) for t in (ej.Plant(), ej.Reference(), ej.Weight())),
        jnp.full(4, 6.0),
    )
    z = ej.sample_starts(jax.random.PRNGKey(1), list(VARIANTS), n, False)
    f = jax.value_and_grad(lambda p, zz: ej.surrogate(p, zz, False, SurrogateConfig()), argnums=1)
    g = jax.jit(jax.vmap(jax.vmap(f, in_axes=(None, 0)), in_axes=(0, 0)))
    jax.block_until_ready(g(prob, z))
    t0 = time.perf_counter()
    for _ in range(5):
        jax.block_until_ready(g(prob, z))
    return (time.perf_counter() - t0) / 5 / (4 * n) * 1e6


def whole_process(starts: int, seed: int, repeats: int = 3) -> list[float]:
    """Wall times of ``repeats`` more ``espijax optimize --variant all --starts N --json`` processes
    with the cache folder a first one filled (kernel artefacts and XLA compilations)."""
    env = os.environ | {"ESPIJAX_CACHE": tempfile.mkdtemp(prefix="espijax-bench-")}
    argv = [sys.executable, "-m", "espijax", "optimize", "--variant", "all", "--starts", str(starts)]
    argv += ["--seed", str(seed), "--json"]
    subprocess.run(argv, env=env, check=True, capture_output=True)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        subprocess.run(argv, env=env, check=True, capture_output=True)
        times.append(time.perf_counter() - t0)
    return times


# one espijax sweep in a fresh process: the first call compiles, the second is timed (whichever espijax
# the process imports: this tree's, or a baseline's by PYTHONPATH)
SWEEP = """
import json, sys, time
import espijax as ej
starts, seed = int(sys.argv[1]), int(sys.argv[2])
t0 = time.perf_counter(); ej.optimize((1, 2, 3, 4), starts=starts, seed=seed + 1); first = time.perf_counter() - t0
t0 = time.perf_counter(); res = ej.optimize((1, 2, 3, 4), starts=starts, seed=seed); wall = time.perf_counter() - t0
print(json.dumps({"first": first, "wall": wall, "best": [r.best.hinf if r.best else None for r in res]}))
"""


def beside(baseline: str, starts: int, seed: int, repeats: int) -> None:
    """Print the espijax sweep's timings of this tree and of ``baseline``, alternately in fresh processes."""
    here = str(Path(__file__).resolve().parents[1])
    runs: dict[str, list[dict]] = {here: [], baseline: []}
    for _ in range(repeats):
        for tree in (here, baseline):
            env = os.environ | {"PYTHONPATH": tree, "ESPIJAX_CACHE": tempfile.mkdtemp(prefix="espijax-bench-")}
            out = subprocess.run([sys.executable, "-c", SWEEP, str(starts), str(seed)], env=env, check=True,
                                 capture_output=True, text=True)  # fmt: skip
            runs[tree].append(json.loads(out.stdout.strip().splitlines()[-1]))
    med = {t: {k: statistics.median(r[k] for r in rs) for k in ("first", "wall")} for t, rs in runs.items()}
    print(f"espijax sweep, 4×{starts} starts, fresh processes, median of {repeats} (this tree | baseline {baseline}):")
    for key, label in (("wall", "timed call [s]"), ("first", "first call, compiling [s]")):
        a, b = med[here][key], med[baseline][key]
        print(f"  {label:<28}{a:>10.2f}{b:>10.2f}   ratio {a / b:.3f}")
    mine, theirs = runs[here][0]["best"], runs[baseline][0]["best"]
    print(f"  best ‖·‖∞ per variant: {mine} ({'the same' if mine == theirs else f'baseline: {theirs}'})")


ROUTES = {
    "thesis": lambda v: ["--variant", str(v)],
    "design": lambda v: ["--problem", str(Path(__file__).parent / "problems" / f"thesis_table41_espi{v}.toml")],
}


def timed(argv: list[str], env: dict) -> tuple[float, float]:
    """``(wall seconds, CPU seconds: user + sys of the child and its threads)`` of one process."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run(argv, env=env, check=True, capture_output=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def routes(rounds: int) -> None:
    """Print the thesis pipeline against the design route on Table 4.1's problems (module docstring)."""
    env = os.environ | {"ESPIJAX_CACHE": tempfile.mkdtemp(prefix="espijax-bench-")}
    out = tempfile.mkdtemp(prefix="espijax-routes-")
    argv = lambda route, v: [sys.executable, "-m", "espijax", "optimize", *ROUTES[route](v), "--out",  # noqa: E731
                             f"{out}/{route}{v}"]  # fmt: skip
    for v in VARIANTS:  # untimed: fills the cache folder (kernel artefacts, XLA compilations)
        for route in ROUTES:
            subprocess.run(argv(route, v), env=env, check=True, capture_output=True)
    runs: dict = {(r, v): [] for r in ROUTES for v in VARIANTS}
    for _ in range(rounds):
        for v in VARIANTS:
            for route in ROUTES:  # interleaved: A, B, A, B, ...
                runs[route, v].append(timed(argv(route, v), env))
    med = {k: [statistics.median(t[i] for t in ts) for i in (0, 1)] for k, ts in runs.items()}
    print(f"optimize, warm, fresh processes, median of {rounds} interleaved rounds [s] (CPU: user + sys)")
    print(f"{'':<10}{'thesis wall':>12}{'design wall':>12}{'ratio':>7}{'thesis CPU':>12}{'design CPU':>12}{'ratio':>7}")
    rows = [(f"ESπ{v}", med["thesis", v], med["design", v]) for v in VARIANTS]
    total = lambda r: [sum(med[r, v][i] for v in VARIANTS) for i in (0, 1)]  # noqa: E731
    for label, a, b in rows + [("all four", total("thesis"), total("design"))]:
        print(f"{label:<10}{a[0]:>12.2f}{b[0]:>12.2f}{b[0] / a[0]:>7.2f}{a[1]:>12.2f}{b[1]:>12.2f}{b[1] / a[1]:>7.2f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--starts", type=int, default=1024, help="espijax starts per variant")
    ap.add_argument("--scipy-starts", type=int, default=16, help="scipy starts per variant")
    ap.add_argument("--method", default="SLSQP", choices=("SLSQP", "COBYLA"))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--whole-process", action="store_true", help="also time a whole CLI process (warm cache)")
    ap.add_argument("--baseline", metavar="DIR", help="also time the sweep with another checkout's espijax, beside")
    ap.add_argument("--baseline-repeats", type=int, default=3, help="fresh processes per tree with --baseline")
    ap.add_argument("--routes", action="store_true", help="only the thesis pipeline against the design route")
    ap.add_argument("--rounds", type=int, default=5, help="interleaved rounds with --routes")
    args = ap.parse_args()
    if args.routes:
        routes(args.rounds)
        return
    if args.baseline:
        beside(str(Path(args.baseline).resolve()), args.starts, args.seed, args.baseline_repeats)

    process = whole_process(args.starts, args.seed) if args.whole_process else None
    t0 = time.perf_counter()
    ej.optimize(VARIANTS, starts=args.starts, seed=args.seed + 1)
    first = time.perf_counter() - t0
    t0 = time.perf_counter()
    res = ej.optimize(VARIANTS, starts=args.starts, seed=args.seed)
    wall = time.perf_counter() - t0
    step_us = cost_per_step(args.starts)

    sp_wall, sp_best = scipy_sweep(args.scipy_starts, args.method, args.seed)

    n_ej, n_sp = 4 * args.starts, 4 * args.scipy_starts
    print(
        f"CPU: {jax.devices()[0]}; espijax {4}×{args.starts} starts, scipy {args.method} {4}×{args.scipy_starts} starts"
    )
    print(f"{'':<28}{'espijax':>14}{'scipy ' + args.method:>16}{'ratio':>10}")
    print(f"{'wall time [s]':<28}{wall:>14.2f}{sp_wall:>16.2f}")
    print(
        f"{'starts per second':<28}{n_ej / wall:>14.1f}{n_sp / sp_wall:>16.2f}{(n_ej / wall) / (n_sp / sp_wall):>9.0f}x"
    )
    for r in res:
        v = r.variant
        e_best = r.best.hinf if r.best else float("inf")
        s_best, s_margin = exact_value(v, sp_best[v][1]) if v in sp_best else (float("inf"), float("nan"))
        label = f"best exact ‖·‖∞ ESπ{v}"
        print(
            f"{label:<28}{e_best:>14.6f}{s_best:>16.6f}{e_best / s_best:>10.5f}"
            f"   (scipy point's exact grid margin {s_margin:+.1e} dB)"
        )
    if process is not None:
        median = statistics.median(process)
        rate = n_ej / median
        runs = ", ".join(f"{t:.2f}" for t in process)
        print(
            f"{'whole CLI process [s]':<28}{median:>14.2f}{'':>16}   (warm cache, start-up included; median of {runs})"
            f"\n{'  starts per second':<28}{rate:>14.1f}{n_sp / sp_wall:>16.2f}{rate / (n_sp / sp_wall):>9.0f}x"
        )
    print(f"compile (first call minus second): {first - wall:.1f} s")
    print(f"surrogate objective+gradient per start per step: {step_us:.1f} µs (batched over {n_ej} starts)")


if __name__ == "__main__":
    main()
