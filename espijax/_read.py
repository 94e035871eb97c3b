"""The one safe way espijax reads a user's file: CSV, JSON, TOML, plant files, sweep configs,
manifests and records on resume, `verify`'s input.

A file handed to espijax may be hostile or a mistake: a FIFO (reading it blocks forever),
``/dev/zero`` (never ends), a folder, a file of gigabytes, a million nested brackets (a
`RecursionError` in `json` and `tomllib`), a repeated key, a CSV field past `csv`'s limit.
Every reader here refuses each with one `InputError` naming the file and the limit:

- only a regular file is read (opened without blocking, checked by `os.fstat`);
- at most ``limit`` bytes (`MAX_DOCUMENT_BYTES` for JSON and TOML, `MAX_TABLE_BYTES` for CSV,
  `MAX_RECORDS_BYTES` for a sweep's records), the limit named in the message;
- JSON and TOML nested at most `MAX_DEPTH` levels; a JSON object's key at most once;
- UTF-8 text; a CSV may start with the byte-order mark spreadsheet programs write.

Standard library only (the proof stage reads through it too).
"""

from __future__ import annotations

import csv
import io
import json
import os
import stat
import tomllib

from ._errors import InputError

__all__ = [
    "MAX_DEPTH",
    "MAX_DOCUMENT_BYTES",
    "MAX_RECORDS_BYTES",
    "MAX_TABLE_BYTES",
    "read_bytes",
    "csv_rows",
    "read_csv_rows",
    "read_csv_text",
    "read_json",
    "read_json_lines",
    "read_toml_text",
]

#: the largest JSON or TOML document read (a result, plant file, config, manifest): 64 MiB
MAX_DOCUMENT_BYTES = 64 * 2**20
#: the largest CSV read (a frequency response or a time series): 256 MiB
MAX_TABLE_BYTES = 256 * 2**20
#: the largest records.jsonl a sweep resumes from: 1 GiB
MAX_RECORDS_BYTES = 2**30
#: the deepest nesting of arrays and objects (tables) in a JSON or TOML document
MAX_DEPTH = 64

_KINDS = (
    (stat.S_ISDIR, "a folder"),
    (stat.S_ISFIFO, "a FIFO (named pipe)"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISSOCK, "a socket"),
)


def _mib(n: int) -> str:
    return f"{n / 2**20:g} MiB"


def read_bytes(path, limit: int, label: str | None = None) -> bytes:
    """The bytes of the regular file ``path``, at most ``limit`` of them; ``label`` (default the
    path) starts every message."""
    label = str(path) if label is None else label
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)  # a FIFO opens at once instead of waiting for a writer
    except FileNotFoundError:
        raise InputError(f"{label}: no such file") from None
    except OSError as e:
        raise InputError(f"{label}: cannot open it ({e.strerror or type(e).__name__})") from None
    st = os.fstat(fd)
    if not stat.S_ISREG(st.st_mode):
        os.close(fd)
        kind = next((name for test, name in _KINDS if test(st.st_mode)), "not a regular file")
        raise InputError(f"{label}: {kind}, not a regular file")
    with os.fdopen(fd, "rb") as fh:
        if st.st_size > limit:
            raise InputError(f"{label}: {st.st_size} bytes, past the limit of {_mib(limit)}")
        try:
            data = fh.read(limit + 1)
        except OSError as e:
            raise InputError(f"{label}: cannot read it ({e.strerror or type(e).__name__})") from None
    if len(data) > limit:  # grew while read
        raise InputError(f"{label}: past the limit of {_mib(limit)}")
    return data


def _text(data: bytes, label: str, bom: bool = False) -> str:
    try:
        return data.decode("utf-8-sig" if bom else "utf-8")
    except UnicodeDecodeError as e:
        raise InputError(f"{label}: not UTF-8 text (byte {e.start})") from None


def _no_repeats(pairs):
    seen = {}
    for k, v in pairs:
        if k in seen:
            raise InputError(f"key {k!r} appears twice in one object"[:200])
        seen[k] = v
    return seen


def _depth(doc) -> int:
    """The nesting depth of lists and dicts in ``doc`` (iterative: no recursion limit), stopping past `MAX_DEPTH`."""
    deepest, stack = 0, [(doc, 0)]
    while stack:
        x, d = stack.pop()
        if isinstance(x, dict | list):
            d += 1
            deepest = max(deepest, d)
            if deepest > MAX_DEPTH:
                return deepest
            stack.extend((v, d) for v in (x.values() if isinstance(x, dict) else x))
    return deepest


def _shallow(doc, label: str):
    if _depth(doc) > MAX_DEPTH:
        raise InputError(f"{label}: nested deeper than {MAX_DEPTH} levels")
    return doc


def read_json(path, limit: int = MAX_DOCUMENT_BYTES, label: str | None = None):
    """A JSON document (`read_bytes`' checks; nested at most `MAX_DEPTH` levels; no key twice in an object)."""
    label = str(path) if label is None else label
    return parse_json(_text(read_bytes(path, limit, label), label), label)


def parse_json(text: str | bytes, label: str):
    """JSON text as `read_json` holds it; ``label`` starts every message."""
    try:
        doc = json.loads(text, object_pairs_hook=_no_repeats)
    except InputError as e:
        raise InputError(f"{label}: {e}") from None
    except RecursionError:
        raise InputError(f"{label}: nested deeper than {MAX_DEPTH} levels") from None
    except (ValueError, TypeError) as e:  # JSONDecodeError; an integer past int's 4300 digits
        raise InputError(f"{label}: not valid JSON ({str(e).splitlines()[0][:120]})") from None
    return _shallow(doc, label)


def read_toml_text(path, limit: int = MAX_DOCUMENT_BYTES, label: str | None = None) -> dict:
    """A TOML document (`read_bytes`' checks; nested at most `MAX_DEPTH` levels)."""
    label = str(path) if label is None else label
    text = _text(read_bytes(path, limit, label), label)
    try:
        doc = tomllib.loads(text)
    except RecursionError:
        raise InputError(f"{label}: nested deeper than {MAX_DEPTH} levels") from None
    except tomllib.TOMLDecodeError as e:
        raise InputError(f"{label}: not valid TOML ({e})") from None
    except ValueError as e:  # an integer past int's 4300 digits
        raise InputError(f"{label}: not valid TOML ({str(e)[:120]})") from None
    return _shallow(doc, label)


def read_csv_rows(path, limit: int = MAX_TABLE_BYTES, label: str | None = None) -> list[tuple[int, list[str]]]:
    """The non-blank rows of a CSV as (line number, fields); a leading UTF-8 byte-order mark is dropped,
    a field past `csv.field_size_limit` is refused naming its line."""
    label = str(path) if label is None else label
    return csv_rows(read_csv_text(path, limit, label), label)


def read_csv_text(path, limit: int = MAX_TABLE_BYTES, label: str | None = None) -> str:
    """The text of a CSV file (the checks of `read_bytes`, UTF-8, a leading byte-order mark dropped), for
    `csv_rows` or a reader of its own (a numeric table parsed at once)."""
    label = str(path) if label is None else label
    return _text(read_bytes(path, limit, label), label, bom=True)


def csv_rows(text: str, label: str) -> list[tuple[int, list[str]]]:
    """The non-blank rows of a CSV's ``text`` (`read_csv_text`) as (line number, fields); a field past
    `csv.field_size_limit` is refused naming its line, ``label`` first."""
    reader = csv.reader(io.StringIO(text, newline=""))
    rows = []
    try:
        for r in reader:
            if r and "".join(r).strip():  # some field not blank (one join, not a test per field)
                rows.append((reader.line_num, r))
    except csv.Error as e:
        raise InputError(f"{label}: line {reader.line_num}: {str(e)[:120]}") from None
    return rows


def read_json_lines(path) -> list[tuple[object, int]]:
    """The complete lines of a JSON-lines file (a sweep's records.jsonl): ``(value, end)`` per line, ``end``
    the byte offset after its newline, up to the first line that is not complete (no newline: a kill
    mid-write) or not JSON; ``[]`` where the file does not exist. A regular file within `MAX_RECORDS_BYTES`.
    """
    if not os.path.exists(path):
        return []
    out, end = [], 0
    for line in read_bytes(path, MAX_RECORDS_BYTES).splitlines(keepends=True):
        if not line.endswith(b"\n"):
            break
        try:
            value = json.loads(line)
        except (ValueError, RecursionError):
            break
        end += len(line)
        out.append((value, end))
    return out
