"""Reading configs: TOML files and their checked values, each error naming the file and key.

Shared by plant sets (`_robust`) and sweep configs (`_sweep`); every failure is a
one-line `ConfigError` (an `InputError`).
"""

from __future__ import annotations

import math

from ._errors import ConfigError, InputError
from ._limits import check_range
from ._read import read_toml_text

__all__ = [
    "read_toml",
]


def shown(value, width: int = 40) -> str:
    """``repr(value)`` cut to ``width`` characters (a 400-digit integer, a long string in a message)."""
    text = repr(value)
    return text if len(text) <= width else f"{text[: width - 12]}... ({len(text)} characters)"


def config_number(where: str, value, kind=float, positive=True):
    """A TOML number checked for type (bool is not a number; ``kind=int`` wants an integer) and
    for being finite and positive (non-negative with ``positive=False``); `ConfigError` names ``where``."""
    if isinstance(value, bool) or not isinstance(value, int | float) or (kind is int and not isinstance(value, int)):
        raise ConfigError(f"{where}: expected {'an integer' if kind is int else 'a number'}, got {shown(value)}")
    try:
        finite = math.isfinite(value)
    except OverflowError:  # an integer past float64
        finite = False
    if not finite or (positive and value <= 0) or (not positive and value < 0):
        sign = "positive" if positive else "non-negative"
        raise ConfigError(f"{where}: must be {sign} and finite, got {shown(value)}")
    return kind(value)


def config_range(where: str, value, name: str, kind=float):
    """A config number in the range of quantity or option ``name`` (`espijax._limits.RANGES`; ``kind=int``
    wants an integer), else a `ConfigError` naming ``where`` and the range."""
    if kind is int:
        config_number(where, value, int, positive=False)
    try:
        return kind(check_range(name, value, where))
    except InputError as e:
        raise ConfigError(str(e)) from None


def config_table(where: str, value, keys) -> dict:
    """``value`` as a table whose keys are all among ``keys``; `ConfigError` names the first unknown one."""
    if not isinstance(value, dict):
        raise ConfigError(f"{where}: expected a table")
    unknown = set(value) - set(keys)
    if unknown:
        raise ConfigError(f"{where}.{sorted(unknown)[0]}: unknown key (allowed: {', '.join(keys)})")
    return value


def read_toml(path: str) -> dict:
    """A TOML file as a dict (`espijax._read`: a regular file, capped, shallow); an unreadable, undecodable or
    malformed file is a one-line `ConfigError`.

    Parameters
    ----------
    path : str
        The file.

    Returns
    -------
    dict
        Its tables.

    Raises
    ------
    ConfigError
        An unreadable, undecodable or malformed file (an `InputError`).
    """
    try:
        return read_toml_text(path)
    except InputError as e:
        raise ConfigError(str(e)) from None
