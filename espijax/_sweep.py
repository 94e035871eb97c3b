"""Resumable, device-sharded sweeps: ``espijax sweep CONFIG.toml --out DIR``.

A sweep runs `run_batch` on ``starts / batch_starts`` batches of starts (all
variants at once) and appends one JSON line per finished batch to
``DIR/records.jsonl`` (written, flushed and fsynced before the next batch
starts). ``DIR/manifest.json`` holds the config and its SHA-256 hash. Run
again with the same command, a sweep reads the complete records, drops a
partial last line (a kill mid-write), and goes on with the first missing batch:
a SIGKILL loses at most the batch in flight. Batch b draws its starts from
``fold_in(PRNGKey(seed), b)``, so a batch's record does not depend on when it
ran, and the final summary (`summarise` over the records read back from disk)
is identical for an interrupted and an uninterrupted sweep.

Config (TOML; every key optional except ``variants`` and ``starts``)::

    seed = 0
    variants = [1, 2, 3, 4]
    starts = 4096            # per variant
    batch_starts = 256       # per record; starts must be a multiple of it
    param_set = "thesis"     # or "free"
    band = 6.0               # dB
    plant = {M = 1.0, B = 0.598, K = 374.0}      # design plant
    reference = {Kv = 200.0, zeta = 0.7}
    weight = {KN = 150.0, wc = 100.0}
    box = {X = [0.5, 50.0], Km = [300.0, 2e4], m = [0.01, 2.0]}
    optimizer = {name = "adam", steps = 120, learning_rate = 0.05, polish_steps = 400, max_clusters = 6}
    [plants]                 # optional: robust over a plant set (see `_robust`)
    grid = {K = {min = 350.0, max = 400.0, count = 3}}

and optionally a noise model (`_sweep_model`: ``noise_model``, ``sensors``, ``sampling``; the
sampled model with a plant set holds each plant's own joint).
"""

from __future__ import annotations

import dataclasses
import json
import os
import time
from collections.abc import Callable
from pathlib import Path

import jax
import numpy as np

from ._artefact import write_atomic
from ._errors import ConfigError
from ._json import dumps
from ._random import fold_in, prng_key, split
from ._read import read_json, read_json_lines
from ._sweep_config import SweepConfig, load_config, parse_config
from .tuning import (
    Candidates,
    Certificate,
    VariantResult,
    make_problems,
    prefetch_run,
    run_batch,
    sample_starts,
    summarise,
)

__all__ = [
    "SweepConfig",
    "SweepOutcome",
    "init_distributed",
    "load_config",
    "parse_config",
    "read_records",
    "run_sweep",
]


def _encode(c: Candidates) -> dict:
    def arr(a):
        return np.asarray(a).tolist()

    return {
        "z": arr(c.z),
        "cert": {k: arr(v) for k, v in c.cert._asdict().items()},
        "valid": arr(c.valid),
        "feasible_starts": arr(c.feasible_starts),
        "least_z": arr(c.least_z),
        "least_cert": {k: arr(v) for k, v in c.least_cert._asdict().items()},
    }


def _floats(x) -> np.ndarray:
    """The inverse of the JSON number policy on an array: null -> NaN, "inf"/"-inf" -> ±∞."""
    return np.asarray(x, dtype=np.float64)


def _decode(d: dict) -> Candidates:
    def cert(x):
        return Certificate(
            hinf=_floats(x["hinf"]),
            peak_frequency=_floats(x["peak_frequency"]),
            margin_db=_floats(x["margin_db"]),
            stable=np.asarray(x["stable"], dtype=bool),
            certified=np.asarray(x["certified"], dtype=bool),
        )

    c = Candidates(
        z=_floats(d["z"]),
        cert=cert(d["cert"]),
        valid=np.asarray(d["valid"], dtype=bool),
        feasible_starts=np.asarray(d["feasible_starts"], dtype=np.int64),
        least_z=_floats(d["least_z"]),
        least_cert=cert(d["least_cert"]),
    )
    _check_shapes(c)
    return c


def _check_shapes(c: Candidates) -> None:
    """`ValueError` unless a decoded record's arrays agree: z (V, K, D), least_z (V, D), the rest (V, K) or (V,)."""
    if c.z.ndim != 3 or c.least_z.shape != (c.z.shape[0], c.z.shape[2]):
        raise ValueError("a record of another shape")
    per_cluster = [c.valid, *c.cert]
    per_variant = [c.feasible_starts, *c.least_cert]
    if any(a.shape != c.z.shape[:2] for a in per_cluster) or any(a.shape != c.z.shape[:1] for a in per_variant):
        raise ValueError("a record of another shape")


def read_records(path: Path) -> tuple[dict[int, Candidates], int]:
    """Complete records by batch index, and the byte length of the complete lines.

    A last line without its newline (a kill mid-write) or one that does not
    parse is not complete; everything after the first such line is dropped.

    Parameters
    ----------
    path : Path
        ``records.jsonl``.

    Returns
    -------
    tuple of dict, int
        Batch index -> `Candidates`, and the byte length of the complete lines.

    Raises
    ------
    Nothing: an incomplete or unparsable tail is dropped.
    """
    records: dict[int, Candidates] = {}
    good = 0
    for rec, end in read_json_lines(path):  # a regular file, capped; complete JSON lines
        try:
            records[int(rec["batch"])] = _decode(rec["candidates"])
        except (ValueError, KeyError, TypeError, IndexError, AttributeError, OverflowError, RecursionError):
            break  # not a record of this format: not complete
        good = end
    return records, good


@dataclasses.dataclass
class SweepOutcome:
    """What a sweep ends with.

    Parameters
    ----------
    results : list of VariantResult
        One per variant, as `espijax.optimize` returns them.
    batches_run : int
        Batches run by this invocation.
    batches_resumed : int
        Batches found complete on disk.
    seconds : float
        Wall time [s].

    Raises
    ------
    Nothing.
    """

    results: list[VariantResult]
    batches_run: int  # by this invocation
    batches_resumed: int  # found complete on disk
    seconds: float


def _open_folder(cfg: SweepConfig, out: Path, digest: str, writer: bool) -> dict[int, Candidates]:
    """Check or write the manifest of ``out``, and read its complete records (a partial last line is cut off).

    A manifest of another config is refused only where complete records stand behind it.
    """
    manifest_path, records_path = out / "manifest.json", out / "records.jsonl"
    # a folder without a complete record holds nothing to lose: a sweep that failed before its
    # first batch (a bad config found late, an interrupt) does not keep its folder from another config
    records, good = read_records(records_path)
    if manifest_path.exists() and records:
        manifest = read_json(manifest_path)
        old = manifest.get("config_hash") if isinstance(manifest, dict) else None
        if not isinstance(old, str):
            raise ConfigError(f"{manifest_path}: not a sweep manifest (no config_hash string); use another --out")
        if old != digest:
            raise ConfigError(
                f"{out} holds a sweep of another config (hash {old[:12]}, this config {digest[:12]}); "
                "use another --out or delete that folder"
            )
    elif writer:
        out.mkdir(parents=True, exist_ok=True)
        write_atomic(manifest_path, dumps({"config_hash": digest, "config": cfg.canonical()}, indent=2))
    if writer and records_path.exists() and records_path.stat().st_size != good:
        with open(records_path, "r+b") as fh:  # drop the partial line of a killed run
            fh.truncate(good)
    return records


def run_sweep(
    cfg: SweepConfig,
    out: Path,
    devices=None,
    progress: Callable[[str], None] | None = None,
) -> SweepOutcome:
    """Run (or resume) the sweep of ``cfg`` into folder ``out`` (module docstring).

    ``devices`` (default: every JAX device, all hosts under `jax.distributed`)
    share each batch along its start axis. Only process 0 writes files.

    Parameters
    ----------
    cfg : SweepConfig
        The config.
    out : Path
        The folder: manifest.json, records.jsonl, results.json.
    devices : sequence of jax.Device or None
        The devices (None: all).
    progress : callable or None
        Called with one line per batch.

    Returns
    -------
    SweepOutcome
        The results and the batch counts.

    Raises
    ------
    ConfigError
        A folder holding another config's manifest, or a file there that is not a sweep manifest.
    """
    say = progress or (lambda _msg: None)
    t0 = time.perf_counter()
    devices = list(devices) if devices is not None else jax.devices()
    writer = jax.process_index() == 0
    out = Path(out)
    records_path = out / "records.jsonl"
    digest = cfg.digest()
    records = _open_folder(cfg, out, digest, writer)
    resumed = len(records)
    variants = list(cfg.variants)
    problems = make_problems(variants, cfg.plant, cfg.ref, cfg.weight, cfg.band, cfg.plants, cfg.sensors, cfg.sampling)
    k_start, k_probe = split(prng_key(cfg.seed))
    todo = [b for b in range(cfg.batches) if b not in records]
    if resumed:
        say(f"resuming: {resumed} of {cfg.batches} batches on disk")
    ran = 0
    if todo:
        say(f"{len(todo)} batch(es) to run; the first one includes compilation")
        prefetch_run(problems, cfg.optimizer)  # compiled beside the first batch's surrogate stage
    for b in todo:
        tb = time.perf_counter()
        z0 = np.asarray(sample_starts(fold_in(k_start, b), variants, cfg.batch_starts, cfg.free, cfg.box))
        cand = run_batch(problems, z0, cfg.optimizer, devices)
        line = dumps({"batch": b, "candidates": _encode(cand)}) + "\n"
        if writer:
            with open(records_path, "a") as fh:
                fh.write(line)
                fh.flush()
                os.fsync(fh.fileno())
        records[b] = _decode(json.loads(line)["candidates"])  # exactly what a resumed run reads back
        ran += 1
        done = len(records)
        rate = cfg.batch_starts * len(variants) / (time.perf_counter() - tb)
        say(f"batch {b + 1}/{cfg.batches} done ({done}/{cfg.batches}, {rate:.3g} starts/s on {len(devices)} device(s))")
    batches = [records[b] for b in range(cfg.batches)]
    results = summarise(problems, variants, batches, cfg.starts, cfg.optimizer, k_probe, time.perf_counter() - t0)
    if writer:
        payload = {"config_hash": digest, "results": [r.to_json() for r in results]}
        write_atomic(out / "results.json", dumps(payload, indent=2))
    return SweepOutcome(results, ran, resumed, time.perf_counter() - t0)


def init_distributed(coordinator: str | None, num_processes: int | None, process_id: int | None) -> None:
    """`jax.distributed.initialize` for a multi-host sweep (all three given), else nothing.

    Parameters
    ----------
    coordinator : str or None
        HOST:PORT of process 0.
    num_processes : int or None
        The process count.
    process_id : int or None
        This process's index.

    Raises
    ------
    ConfigError
        Some of the three given but not all.
    """
    given = [x is not None for x in (coordinator, num_processes, process_id)]
    if not any(given):
        return
    if not all(given):
        raise ConfigError("--coordinator, --num-processes and --process-id go together")
    # cross-process collectives (the gather of sharded results) need gloo on XLA:CPU;
    # only the CPU backend reads this setting
    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    jax.distributed.initialize(coordinator_address=coordinator, num_processes=num_processes, process_id=process_id)
