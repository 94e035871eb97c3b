"""What a question costs: wall time of each verb in a fresh process, cold and warm, against the JAX floor.

`python experiments/bench_latency.py [--repeats N] [--only NAME ...]` prints, for `evaluate`, `optimize
--variant all` (64 starts), `testbed` (noise, 4 s), `reproduce --quick` and `identify` of a 30 s plant test
at 3 kHz (the testbed's default multisine, written first, untimed); ``--only`` runs the commands whose
name starts with one of the words given (e.g. ``--only identify``):

- the floor: a fresh `python -c` that imports jax, enables x64 and runs one tiny jitted function
  (median of ``--repeats``), and a fresh `import espijax` beside it; the floor again at the end
  (the machine's speed may drift during the run);
- cold (an empty compilation cache folder) and warm (the same folder again; the median of
  ``--repeats`` runs) wall times, each in a fresh process, and their ratios to the floor;
- the same ratios "beside": each run against a floor measured right before it (for warm, the
  median of the per-run ratios), since this machine's speed drifts within minutes;
- the fractions of the warm run spent tracing, lowering and compiling (`jax.monitoring`);
- CPU time (user + sys of the process and its threads, `resource.getrusage` of the children): the floor's,
  and each command's cold and warm (the warm median's run) with their ratios to the floor's, which a
  machine shared with other work moves far less than wall time.

``--baseline DIR`` (another checkout of espijax, e.g. ``git worktree add /tmp/base REV``) runs every
command with DIR's espijax too (``PYTHONPATH``), right after this tree's, and prints its row beside with
the warm ratio: a change's cost against the old code in one run.

A benchmark, not a test: it prints figures and checks nothing.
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

FLOOR = "import jax; jax.config.update('jax_enable_x64', True); jax.jit(lambda x: x + 1)(1.0).block_until_ready()"

# runs one verb in-process with jax.monitoring listeners, and prints the compile-time totals on stderr
PROBE = """
import json, sys, collections
from jax import monitoring
tot = collections.Counter()
monitoring.register_event_duration_secs_listener(lambda name, d, **kw: tot.update({name: d}))
from espijax.cli import main
code = main(sys.argv[1:])
keys = {"trace": "/jax/core/compile/jaxpr_trace_duration", "lower": "/jax/core/compile/jaxpr_to_mlir_module_duration",
        "compile": "/jax/core/compile/backend_compile_duration"}
print("PROBE " + json.dumps({k: tot[v] for k, v in keys.items()}), file=sys.stderr)
sys.exit(code)
"""


def wall(argv: list[str], env: dict) -> tuple[float, dict, float]:
    """``(wall seconds, the PROBE's compile totals, CPU seconds: user + sys)`` of one run of ``argv``."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(argv, capture_output=True, text=True, env=env)
    seconds = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(argv)} failed ({proc.returncode}): {proc.stderr.strip()[-300:]}")
    probe = [ln for ln in proc.stderr.splitlines() if ln.startswith("PROBE ")]
    return seconds, json.loads(probe[-1][6:]) if probe else {}, cpu


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3, help="floor and warm runs (median)")
    ap.add_argument("--only", nargs="+", metavar="NAME", help="the commands whose name starts with one of these")
    ap.add_argument("--baseline", metavar="DIR", help="also run each command with this checkout's espijax, beside")
    args = ap.parse_args()
    work = Path(tempfile.mkdtemp(prefix="espijax-latency-"))
    env = dict(os.environ)
    record = work / "plant" / "plant_test.csv"  # the identify input, made before any timing
    make = ["testbed", "--signal", "plant", "--seconds", "30", "--out", str(record.parent)]
    subprocess.run([sys.executable, "-m", "espijax", *make], check=True, capture_output=True, env=env)
    floors = [wall([sys.executable, "-c", FLOOR], env) for _ in range(args.repeats)]
    floor, floor_cpu = (statistics.median(f[i] for f in floors) for i in (0, 2))
    verbs = {
        "evaluate --variant 2 --json": ["evaluate", "--variant", "2", "--json"],
        "optimize --variant all --json": ["optimize", "--variant", "all", "--json"],
        "testbed noise 4 s --json": ["testbed", "--variant", "2", "--signal", "noise", "--seconds", "4", "--json"],
        "reproduce --quick": ["reproduce", "--quick"],
        "identify 30 s at 3 kHz --json": ["identify", str(record), "--json"],
    }
    if args.only:
        verbs = {k: v for k, v in verbs.items() if any(k.startswith(w) for w in args.only)}
    imported = statistics.median(wall([sys.executable, "-c", "import espijax"], env)[0] for _ in range(args.repeats))
    print(f"floor (import jax, x64, one tiny jit): {floor:.2f} s, CPU {floor_cpu:.2f} s (medians of {args.repeats})")
    print(f"import espijax: {imported:.2f} s (median of {args.repeats}), {imported / floor:.2f}x the floor")
    print(
        f"{'command':<32} {'cold s':>7} {'warm s':>7} {'cold/floor':>10} {'warm/floor':>10}"
        f" {'cold/beside':>11} {'warm/beside':>11} {'cold CPU':>8} {'warm CPU':>8} {'cold/fl':>7} {'warm/fl':>7}"
        "  warm: trace/lower/compile"
    )
    floor_once = lambda: wall([sys.executable, "-c", FLOOR], env)[0]  # noqa: E731
    trees = [("", {})]
    if args.baseline:
        trees.append((" [baseline]", {"PYTHONPATH": str(Path(args.baseline).resolve())}))
    for i, (name, argv) in enumerate(verbs.items()):
        warms = []
        for t, (tag, tree_env) in enumerate(trees):
            cache = work / f"cache{i}-{t}"
            out = work / f"out{i}-{t}"
            extra = ["--out", str(out)] if argv[0] in ("testbed", "reproduce", "identify") else []
            run_env = env | {"ESPIJAX_CACHE": str(cache)} | tree_env
            cmd = [sys.executable, "-c", PROBE, *argv, *extra]
            # "beside": each run against a floor measured right before it, so a drift of the machine's
            # speed during the bench moves both (the ratio's median over the warm runs)
            cold_floor = floor_once()
            cold, _, cold_cpu = wall(cmd, run_env)
            runs = [(floor_once(), *wall(cmd, run_env)) for _ in range(args.repeats)]
            # like the floor, the median of --repeats warm runs (with the compile fractions of that run)
            _, warm, probe, warm_cpu = sorted(runs, key=lambda run: run[1])[args.repeats // 2]
            warms.append(warm)
            beside = statistics.median(w / f for f, w, *_ in runs)
            parts = "/".join(f"{100 * probe.get(k, 0.0) / warm:.0f}%" for k in ("trace", "lower", "compile"))
            ratio = f"  warm {warms[0] / warm:.3f}x the baseline's" if t else ""
            print(
                f"{name + tag:<32} {cold:7.1f} {warm:7.1f} {cold / floor:10.1f} {warm / floor:10.1f}"
                f" {cold / cold_floor:11.1f} {beside:11.2f} {cold_cpu:8.1f} {warm_cpu:8.1f}"
                f" {cold_cpu / floor_cpu:7.1f} {warm_cpu / floor_cpu:7.1f}  {parts}{ratio}"
            )
    # the machine's speed may drift during the run: the floor again, after the verbs
    again = [wall([sys.executable, "-c", FLOOR], env) for _ in range(args.repeats)]
    after, after_cpu = (statistics.median(f[i] for f in again) for i in (0, 2))
    print(f"floor again, after the commands: {after:.2f} s, CPU {after_cpu:.2f} s (medians of {args.repeats})")


if __name__ == "__main__":
    main()
