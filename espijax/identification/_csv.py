"""The cells of a measurement CSV (`_data`): its header and named columns as floats, every value checked
(finite, within `espijax._limits.RANGES` for its quantity), a bad cell named by its row and column.

A numeric table (a header line, then numbers of its width: what the testbed and `write_frf_csv` write) is
parsed at once by numpy (`_numeric_table`); anything else, and a table with a bad value, goes through
`csv` row by row, which names the first bad cell (the same rules: the fast path only ever accepts what the
row-by-row path accepts, and gives the same floats).
"""

from __future__ import annotations

import csv
import io
import math

import numpy as np

from .._errors import InputError
from .._limits import RANGES, check_range
from .._read import csv_rows, read_csv_text


def _numeric_table(text: str) -> tuple[list[str], np.ndarray] | None:
    """``(header, values)`` of a CSV's ``text`` whose first line is its header and whose body is numbers of
    the header's width, every cell (rows, columns), parsed at once by numpy (a 30 s record at 3 kHz is
    360,000 cells: 0.2 s, not 0.7 s through `csv` and ``float``); None for anything else (quotes, a line
    past `csv.field_size_limit`, a cell numpy does not read, no body), which `csv` then reads."""
    if '"' in text or max(map(len, text.splitlines()), default=0) > csv.field_size_limit():
        return None  # before any `csv` read: a longer field is `csv_rows`'s to refuse, naming its line
    first, _, body = text.partition("\n")
    head = next(csv.reader([first.rstrip("\r")]), [])
    if not "".join(head).strip() or not body.strip():
        return None
    try:
        values = np.loadtxt(io.StringIO(body), delimiter=",", comments=None, dtype=np.float64, ndmin=2)
    except ValueError:
        return None
    return ([h.strip() for h in head], values) if values.shape[1] == len(head) else None


class Table:
    """A CSV's header and body (`read_table`): ``values`` (rows, columns) where the body is a numeric table
    (`_numeric_table`), else None, and the body's rows of fields (`rows`, read by `csv`, on demand where
    ``values`` is given: what names a bad cell)."""

    def __init__(self, path: str, text: str):
        self.path, self._text, self._rows = path, text, None
        numeric = _numeric_table(text)
        if numeric is None:
            rows = [r for _, r in csv_rows(text, path)]
            if not rows:
                raise InputError(f"{path}: empty file (expected a header row)")
            numeric, self._rows = ([h.strip() for h in rows[0]], None), rows[1:]
        self.header, self.values = numeric

    def rows(self) -> list[list[str]]:
        """The body's rows of fields, as `csv` reads them."""
        if self._rows is None:
            self._rows = [r for _, r in csv_rows(self._text, self.path)][1:]
        return self._rows


def read_table(path: str) -> tuple[list[str], Table]:
    """The header (fields stripped) and the `Table` of the CSV file ``path``; `InputError` for a file that
    `espijax._read` refuses and for one without a header row."""
    table = Table(path, read_csv_text(path))  # a regular file, size capped, a byte-order mark dropped
    return table.header, table


def _range_of(column: str) -> str | None:
    """The quantity of `espijax._limits.RANGES` a column is held to (coherence is checked in [0, 1] apart)."""
    if column in ("frequency_rad_s", "time_s"):
        return column
    if column in ("u", "q", "theta"):
        return "signal"
    return next((q for q in ("mag_db", "phase_deg") if column.endswith(q)), None)


def _in_range(x: np.ndarray, quantity: str | None) -> bool:
    """Whether every value of a column is finite and within `espijax._limits.RANGES`' range of ``quantity``."""
    ok = np.isfinite(x)
    if quantity is not None:
        r = RANGES[quantity]
        ok &= ((r.lo < x) if r.open_lo else (r.lo <= x)) & (x <= r.hi) | ((x == 0) & r.zero)
    return bool(ok.all())


def _columns_at_once(header: list[str], rows: list[list[str]], index: dict, ranges: dict) -> dict | None:
    """The named columns as floats where every row and cell is good (the rules of `read_columns`, checked a
    column at a time: a 30 s record at 3 kHz is 360,000 cells), else None: `read_columns` then finds and names
    the first bad one."""
    if set(map(len, rows)) - {len(header)}:
        return None
    out = {}
    for n, i in index.items():
        try:
            x = np.fromiter((float(row[i]) for row in rows), np.float64, len(rows))
        except ValueError:
            return None
        if not _in_range(x, ranges[n]):
            return None
        out[n] = x
    return out


def read_columns(path: str, header: list[str], table: Table, names: list[str]) -> dict[str, np.ndarray]:
    """The named columns as floats; a bad cell names its row (1 = the header) and column."""
    if len(set(header)) < len(header):
        dup = next(h for h in header if header.count(h) > 1)
        raise InputError(f"{path}: column {dup!r} appears twice in the header")
    index = {h: i for i, h in enumerate(header)}
    ranges = {n: _range_of(n) for n in names}
    if table.values is not None:
        cols = {n: np.ascontiguousarray(table.values[:, index[n]]) for n in names}
        if all(_in_range(x, ranges[n]) for n, x in cols.items()):
            return cols
    rows = table.rows()
    fast = _columns_at_once(header, rows, {n: index[n] for n in names}, ranges)
    if fast is not None:
        return fast
    out = {n: np.empty(len(rows)) for n in names}
    for r, row in enumerate(rows, start=2):
        if len(row) != len(header):
            raise InputError(f"{path}: row {r} has {len(row)} fields, the header has {len(header)}")
        for n in names:
            cell = row[index[n]].strip()
            try:
                value = float(cell)
            except ValueError:
                raise InputError(f"{path}: row {r}, column {n!r}: not a number ({cell!r})") from None
            if not math.isfinite(value):
                raise InputError(f"{path}: row {r}, column {n!r}: {cell} is not a finite number")
            if ranges[n] is not None:  # `espijax._limits.RANGES`
                check_range(ranges[n], value, f"{path}: row {r}, column {n!r}")
            out[n][r - 2] = value
    return out
