"""``espijax sweep``: a resumable, device-sharded sweep from a TOML config."""

from __future__ import annotations

import contextlib
import os
import sys

import jax

from .._errors import InputError
from .._sweep import init_distributed, load_config, run_sweep
from . import _options as opt
from ._optimize import _infeasible
from ._render import echo_lines, print_json, problem_echo, progress_printer, sweep_lines, versioned


def add_parser(sub) -> None:
    sw = sub.add_parser(
        "sweep",
        help="resumable, device-sharded sweep from a TOML config",
        epilog="example: espijax sweep experiments/data/sweep.toml --out runs/demo",
    )
    sw.add_argument("config", help="sweep config (TOML)")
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
    echo = problem_echo(cfg.plant, cfg.ref, cfg.weight, cfg.band, "free" if cfg.free else "thesis", None, cfg.plants)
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
