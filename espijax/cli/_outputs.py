"""Output paths: ``--out DIR``, one convention in every verb, every path tried by writing before any work.

``--out`` names a folder everywhere (created if missing, its files replaced). Without it, ``optimize``
and ``evaluate`` write no file, ``sweep`` refuses to start (its folder is its state: the same ``--out``
resumes it), and every other verb writes into a new folder ``out/VERB``, ``out/VERB-2``, ...
Every failure is an `InputError` naming ``--out`` (exit code 2).
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from .._errors import InputError

#: the longest output path, and the longest name in it (Linux's PATH_MAX and NAME_MAX)
MAX_PATH, MAX_NAME = 4096, 255


def _output_path(option: str, path: str) -> Path:
    """``path`` within `MAX_PATH` and `MAX_NAME` (a 100,000-character ``--out`` is refused, not an OSError)."""
    size = len(os.fsencode(path))
    if size > MAX_PATH:
        raise InputError(f"{option}: a path of {size} bytes, longer than the limit of {MAX_PATH}")
    longest = max((len(os.fsencode(part)) for part in Path(path).parts), default=0)
    if longest > MAX_NAME:
        raise InputError(f"{option}: a name of {longest} bytes in the path, longer than the limit of {MAX_NAME}")
    return Path(path)


def output_file(option: str, path: str) -> Path:
    """``path`` as a file this process can write, tried by writing before any work (an existing file is replaced).

    Trying is the only sure test: permission bits do not bind root, and folders such as /proc refuse files.
    An existing ``path`` must be a regular file (``/dev/full`` or a FIFO is refused: the result is written
    to a temporary file and renamed over it, which would replace the device).
    """
    p = _output_path(option, path)
    if p.is_dir():
        raise InputError(f"{option} {path}: is a folder, not a file")
    if p.exists() and not p.is_file():
        raise InputError(f"{option} {path}: exists and is not a regular file")
    existed = p.exists()
    try:
        with open(p, "a"):
            pass
    except OSError as e:
        raise InputError(f"{option} {path}: cannot write there ({e.strerror})") from None
    if not existed:
        p.unlink()
    return p


def output_folder(option: str, path: str, create: bool = True) -> Path:
    """``path`` as a folder this process can write into, tried by writing before any work; a missing one is
    created, or with ``create=False`` left to the writer (its nearest existing ancestor is tried instead,
    so nothing is made before the input is accepted)."""
    p = _output_path(option, path)
    if p.exists() and not p.is_dir():
        raise InputError(f"{option} {path}: exists and is not a folder")
    probe_in = p
    if not create:
        while not probe_in.exists():
            probe_in = probe_in.parent
        if not probe_in.is_dir():
            raise InputError(f"{option} {path}: {probe_in} is not a folder")
    try:
        if create:
            p.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=probe_in, prefix=".espijax-write-test-")
        os.close(fd)
        os.unlink(probe)
    except OSError as e:
        raise InputError(f"{option} {path}: cannot write there ({e.strerror})") from None
    return p


#: the file that ``optimize --out DIR`` and ``evaluate --out DIR`` write, and ``--from DIR`` reads
RESULT_FILE = "result.json"

#: ``--out``'s help, the same convention in every verb
OUT_HELP = "output folder, created if missing, its files replaced"


def result_path(args) -> Path | None:
    """``--out DIR/result.json`` of optimize and evaluate (None without ``--out``), tried by writing.

    ``--out`` names a folder in every verb; a path ending in ``.json`` (the spelling of a file) is refused
    rather than made a folder of that name.
    """
    if getattr(args, "out", None) is None:
        return None
    if args.out.lower().endswith(".json"):
        raise InputError(
            f"--out {args.out}: --out names a folder in every verb (the result is written to FOLDER/{RESULT_FILE}); "
            f"give --out {args.out[: -len('.json')] or '.'}"
        )
    folder = output_folder("--out", args.out, create=False)
    path = folder / RESULT_FILE
    not_an_input("--out", [path], args)
    if path.exists() and not path.is_file():
        raise InputError(f"--out {args.out}: {path} exists and is not a regular file")
    return path


def out_folder(args, verb: str) -> Path:
    """``--out DIR`` (tried by writing; made by the writer), or a new ``out/VERB``, ``out/VERB-2``, ..."""
    if args.out is None:
        return new_folder(f"out/{verb}")
    return output_folder("--out", args.out, create=False)


def new_folder(base: str) -> Path:
    """The first of ``base``, ``base-2``, ``base-3``, ... that does not exist (never an existing folder).

    Not created here (the writer creates it); its nearest existing ancestor is tried by writing.
    """
    p, k = Path(base), 2
    while p.exists():
        p, k = Path(f"{base}-{k}"), k + 1
    return output_folder("--out", str(p), create=False)


#: the arguments of a verb that name a file it reads
INPUT_ARGS = ("data", "config", "file", "plant_file", "plant_set", "source")


def not_an_input(option: str, outputs, args) -> None:
    """`InputError` if an output path is one of the files ``args`` reads (``optimize --plant-file
    DIR/result.json --out DIR``; a time series named frf.csv in identify's ``--out``): an input is never
    overwritten."""
    inputs = [getattr(args, name, None) for name in INPUT_ARGS]
    inputs = [os.path.realpath(x) for x in inputs if isinstance(x, str)]
    for out in outputs:
        if os.path.realpath(out) in inputs:
            raise InputError(f"{option}: {out} is an input of this command; it would be overwritten")
