"""Reading configs: TOML files and their checked values, each error naming the file and key.

Shared by plant sets (`_robust`) and sweep configs (`_sweep`); every failure is a
one-line `ConfigError` (an `InputError`).
"""

from __future__ import annotations

import math
import tomllib

from ._errors import ConfigError

__all__ = [
    "read_toml",
]


def config_number(where: str, value, kind=float, positive=True):
    """A TOML number checked for type (bool is not a number; ``kind=int`` wants an integer) and
    for being finite and positive (non-negative with ``positive=False``); `ConfigError` names ``where``."""
    if isinstance(value, bool) or not isinstance(value, int | float) or (kind is int and not isinstance(value, int)):
        raise ConfigError(f"{where}: expected {'an integer' if kind is int else 'a number'}, got {value!r}")
    if not math.isfinite(value) or (positive and value <= 0) or (not positive and value < 0):
        raise ConfigError(f"{where}: must be {'positive' if positive else 'non-negative'} and finite, got {value!r}")
    return kind(value)


def config_table(where: str, value, keys) -> dict:
    """``value`` as a table whose keys are all among ``keys``; `ConfigError` names the first unknown one."""
    if not isinstance(value, dict):
        raise ConfigError(f"{where}: expected a table")
    unknown = set(value) - set(keys)
    if unknown:
        raise ConfigError(f"{where}.{sorted(unknown)[0]}: unknown key (allowed: {', '.join(keys)})")
    return value


def read_toml(path: str) -> dict:
    """A TOML file as a dict; an unreadable, undecodable or malformed file is a one-line `ConfigError`."""
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except OSError as e:
        raise ConfigError(f"{path}: {e.strerror}") from None
    except UnicodeDecodeError:
        raise ConfigError(f"{path}: not a UTF-8 text file") from None
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{path}: not valid TOML ({e})") from None
