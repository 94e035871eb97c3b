"""``espijax sweep``: a resumable, device-sharded sweep from a TOML config."""

from __future__ import annotations

import contextlib
import os
import sys

import jax

from .._design_sweep import design_sweep
from .._errors import InputError
from .._sweep import init_distributed, load_config, run_sweep
from ..design import read_problem, tune_options
from . import _options as opt
from . import _problem
from ._optimize import _infeasible
from ._render import echo_lines, print_json, problem_echo, progress_printer, sweep_lines, versioned, write_json


def add_parser(sub) -> None:
    sw = sub.add_parser(
        "sweep",
        help="resumable, device-sharded sweep from a TOML config",
        epilog="example: espijax sweep experiments/data/sweep.toml --out runs/demo",
    )
    sw.add_argument("config", nargs="?", help="sweep config (TOML) of the thesis problem; or give --problem")
    sw.add_argument(
        "--problem",
        metavar="FILE",
        help="sweep a design problem file instead: its starts in resumable batches, the best polished, checked "
        "and proven (default: none, the config's thesis problem)",
    )
    sw.add_argument("--starts", type=int, help="with --problem: starts in all (default: the file's [tune] starts)")
    sw.add_argument(
        "--batch-starts", type=int, help="with --problem: starts per batch, one record each (default: --starts/4)"
    )
    sw.add_argument(
        "--out",
        required=True,
        metavar="DIR",
        help=f"{opt.OUT_HELP}: manifest.json, records.jsonl, results.json; required (no default): the folder is the "
        "sweep's state, and the same --out resumes it",
    )
    sw.add_argument("--devices", type=int, help="use the first N JAX devices (default: all)")
    sw.add_argument("--json", action="store_true", help="print JSON instead of text")
    sw.add_argument("--coordinator", help="multi-host: jax.distributed coordinator HOST:PORT (default: none, one host)")
    sw.add_argument("--num-processes", type=int, help="multi-host: number of processes (default: none, one host)")
    sw.add_argument("--process-id", type=int, help="multi-host: this process's index (default: none, one host)")
    opt.add_progress_option(sw)
    sw.set_defaults(func=run)


@contextlib.contextmanager
def _stdout_to_stderr(enabled: bool):
    """Point file descriptor 1 at stderr while active (``enabled``), so C++ libraries'
    logging cannot mix into the JSON that the command prints on stdout."""
    if not enabled:
        yield
        return
    sys.stdout.flush()
    saved = os.dup(1)
    os.dup2(2, 1)
    try:
        yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)


def run(args) -> int:
    if (args.config is None) == (args.problem is None):
        raise InputError("sweep: give a sweep config (TOML) or --problem FILE, one of them")
    if args.problem is not None:
        return _run_design(args)
    for flag, v in (("--starts", args.starts), ("--batch-starts", args.batch_starts)):
        if v is not None:
            raise InputError(f"{flag} applies with --problem only (a sweep config states its starts)")
    multi_host = args.coordinator is not None
    cfg = load_config(args.config)
    out = opt.output_folder("--out", args.out, create=False)  # made by the sweep, after the config is accepted
    with _stdout_to_stderr(multi_host):  # gloo logs its connections on the C-level stdout
        init_distributed(args.coordinator, args.num_processes, args.process_id)
        devices = jax.devices()
        if args.devices is not None:
            if not 1 <= args.devices <= len(devices):
                raise InputError(f"--devices must be between 1 and {len(devices)}, got {args.devices}")
            devices = devices[: args.devices]
        outcome = run_sweep(cfg, out, devices, progress=progress_printer(opt.progress_enabled(args)))
    param_set = "free" if cfg.free else "thesis"
    echo = problem_echo(cfg.plant, cfg.ref, cfg.weight, cfg.band, param_set, cfg.sensors, cfg.plants, cfg.sampling)
    if args.json:
        print_json(
            versioned(
                "sweep",
                echo,
                config=cfg.canonical(),
                out=str(out),
                batches=cfg.batches,
                batches_run=outcome.batches_run,
                batches_resumed=outcome.batches_resumed,
                devices=len(devices),
                results=[r.to_json() for r in outcome.results],
            )
        )
    else:
        print("\n".join(echo_lines(echo) + sweep_lines(cfg, outcome, len(devices), out)))
    return _infeasible(outcome.results, cfg.band, robust=cfg.plants is not None)  # exit 1 with its one line


def _run_design(args) -> int:
    """``sweep --problem FILE --out DIR``: `espijax.design_sweep`; exit 1 where no start was certified."""
    for flag, v in (("--devices", args.devices), ("--coordinator", args.coordinator)):
        if v is not None:
            raise InputError(f"{flag}: a design sweep runs on one device")
    problem, tables = read_problem(args.problem)
    options = tune_options(tables, args.problem)
    starts = options.get("starts", 16) if args.starts is None else args.starts
    batch = max(1, starts // 4) if args.batch_starts is None else args.batch_starts
    if starts < 1 or batch < 1 or starts % batch:
        raise InputError(f"--batch-starts: {batch} must be positive and divide --starts ({starts})")
    out = opt.output_folder("--out", args.out, create=False)
    say = progress_printer(opt.progress_enabled(args))
    given = {k: options[k] for k in ("seed", "steps", "learning_rate") if k in options}  # else design_sweep's
    r = design_sweep(problem, tables, out, starts, batch, progress=say, **given)
    head = (
        f"sweep of {args.problem}: {r['batches']} batches of {batch} starts ({r['batches_resumed']} resumed), "
        f"{r['certified_starts']} certified end points"
    )
    doc = _problem.design_document("sweep", args.problem, tables, r)
    write_json(out / "results.json", doc)
    if args.json:
        print_json(doc)
    elif r["certified"]:
        lc = r["local_check"]
        print("\n".join([head, "    " + "  ".join(f"{k} = {v!r}" for k, v in r["values"].items()),
            f"    objective {r['certificate']['objective']:.9g} (best record {r['descent_objective']:.9g}, polished in "
            f"{r['polish_polls']} polls); local check {'verified' if lc['verified'] else 'NOT verified'}",
            f"    proof: {'proven' if r['proof'].proven else 'NOT proven'} (exact rational arithmetic)",
            f"files: {out / 'manifest.json'}, {out / 'records.jsonl'}, {out / 'results.json'}"]))  # fmt: skip
    else:
        print(head)
    if not r["certified"]:
        print(f"espijax: infeasible: no start of {args.problem} met every hard goal", file=sys.stderr)
        return 1
    return 0
