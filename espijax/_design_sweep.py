"""Resumable sweeps of a design problem: ``espijax sweep --problem FILE --out DIR``.

The starts of a design problem's descent run in batches of ``batch_starts``; batch b draws its
starts from the seed ``SeedSequence([seed, b])``, so a batch's result does not depend on when it
ran. Each finished batch appends one JSON line to ``DIR/records.jsonl`` (flushed and fsynced
before the next batch): its certified end points' best (parameters and exact objective) and how
many were certified. ``DIR/manifest.json`` holds the problem's tables and the sweep's settings with
their SHA-256 hash; the same command resumes an interrupted sweep (a partial last line, from a kill
mid-write, is dropped), and a folder holding another sweep's records is refused.

At the end the best certified record is polished on the exact certificate and locally checked
(`polish_design`, `local_check_design`), certified again and proven (`prove_design`): the summary
reads only the records, so an interrupted and an uninterrupted sweep give the same result
(``espijax sweep --problem`` writes it to ``DIR/results.json``).
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Callable
from pathlib import Path

import numpy as np

from ._artefact import write_atomic
from ._errors import ConfigError, InputError
from ._json import dumps
from ._read import read_json, read_json_lines
from .design import DesignProblem, certify_design, polish_and_check, tune
from .proof import prove_design

__all__ = ["design_sweep"]


def _batch_seed(seed: int, batch: int) -> int:
    return int(np.random.SeedSequence([seed, batch]).generate_state(1)[0])


def _records(path: Path) -> tuple[dict[int, dict], int]:
    """Complete records by batch, and the byte length of the complete lines (a partial tail dropped)."""
    records, good = {}, 0
    for rec, end in read_json_lines(path):
        try:
            records[int(rec["batch"])] = rec
        except (ValueError, KeyError, TypeError):
            break
        good = end
    return records, good


def _open(out: Path, manifest: dict, digest: str) -> dict[int, dict]:
    records, good = _records(out / "records.jsonl")
    path = out / "manifest.json"
    if path.exists() and records:
        old = read_json(path)
        if not isinstance(old, dict) or old.get("hash") != digest:
            raise ConfigError(f"{out} holds another sweep's records; use another --out or delete that folder")
    else:
        out.mkdir(parents=True, exist_ok=True)
        write_atomic(path, dumps(manifest | {"hash": digest}, indent=2))
    rec_path = out / "records.jsonl"
    if rec_path.exists() and rec_path.stat().st_size != good:
        with open(rec_path, "r+b") as fh:  # the partial line of a killed run
            fh.truncate(good)
    return records


def design_sweep(
    problem: DesignProblem, tables: dict, out: Path, starts: int, batch_starts: int, seed: int = 0,
    steps: int = 300, learning_rate: float = 0.05, progress: Callable[[str], None] | None = None,
) -> dict:  # fmt: skip
    """Run (or resume) the sweep of ``problem`` into folder ``out`` (module docstring).

    Parameters
    ----------
    problem : DesignProblem
        The problem (built from ``tables``).
    tables : dict
        The problem file's tables, kept in the manifest and hashed with the settings.
    out : pathlib.Path
        The sweep's folder: manifest.json, records.jsonl, results.json.
    starts : int
        Random starts in all, a multiple of ``batch_starts``.
    batch_starts : int
        Starts per batch (one record each).
    seed : int
        The sweep's seed (default 0).
    steps : int
        Adam steps per start (default 300).
    learning_rate : float
        Adam's step size (default 0.05).
    progress : callable or None
        Called with one line per batch (None: silent).

    Returns
    -------
    dict
        ``batches``, ``batches_run``, ``batches_resumed``, ``certified_starts``, ``certified``, and for a
        certified sweep ``values``, ``certificate``, ``descent_objective``, ``polish_polls``, ``local_check``,
        ``proof`` (`DesignProof`). (``espijax sweep --problem`` writes it as ``out/results.json``, a design
        result document that ``espijax verify`` re-proves.)

    Raises
    ------
    InputError
        ``starts`` not a positive multiple of ``batch_starts``.
    ConfigError
        ``out`` holds another sweep's records.
    """
    if not (isinstance(batch_starts, int) and isinstance(starts, int) and batch_starts >= 1 and starts >= 1):
        raise InputError("sweep: starts and batch_starts must be positive integers")
    if starts % batch_starts:
        raise InputError(f"sweep: starts ({starts}) must be a multiple of batch_starts ({batch_starts})")
    settings = {"starts": starts, "batch_starts": batch_starts, "seed": seed, "steps": steps,
                "learning_rate": learning_rate}  # fmt: skip
    manifest = {"kind": "design", "tables": tables, "settings": settings}
    digest = hashlib.sha256(dumps(manifest, sort_keys=True).encode()).hexdigest()
    records = _open(out, manifest, digest)
    batches = starts // batch_starts
    resumed = len([b for b in records if b < batches])
    with open(out / "records.jsonl", "ab") as fh:
        for b in range(batches):
            if b in records:
                continue
            r = tune(problem, starts=batch_starts, seed=_batch_seed(seed, b), steps=steps,
                     learning_rate=learning_rate, polish=False)  # fmt: skip
            rec = {"batch": b, "certified_starts": r.certified_starts,
                   "best": {"values": r.values, "objective": r.objective} if r.certified else None}  # fmt: skip
            fh.write((dumps(rec) + "\n").encode())
            fh.flush()
            os.fsync(fh.fileno())
            records[b] = rec
            if progress is not None:
                best = "none certified" if rec["best"] is None else f"best {r.objective:.9g}"
                progress(f"sweep: batch {b + 1}/{batches}: {r.certified_starts} of {batch_starts} certified, {best}")
    return _summary(problem, out, [records[b] for b in range(batches)], batches, resumed)


def _summary(problem: DesignProblem, out: Path, records: list[dict], batches: int, resumed: int) -> dict:
    """The best certified record polished, checked and proven."""
    certified_starts = sum(r["certified_starts"] for r in records)
    best = [r["best"] for r in records if r["best"] is not None]
    result = {"batches": batches, "batches_run": batches - resumed, "batches_resumed": resumed,
              "certified_starts": certified_starts, "certified": bool(best)}  # fmt: skip
    if best:
        # ties broken by batch order: the summary depends on the records only
        start = min(best, key=lambda r: r["objective"])
        z0 = problem.decision(start["values"])
        _, cert, polls, check = polish_and_check(problem, z0, certify_design(problem, z0))
        proof = prove_design(problem.description(), cert["values"])
        result |= {"values": cert["values"], "certificate": cert, "descent_objective": start["objective"],
                   "polish_polls": polls, "local_check": check.as_json(), "proof": proof}  # fmt: skip
    return result
