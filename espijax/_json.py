"""The one JSON number policy of every verb and result type.

- finite numbers are JSON numbers (full float64 precision: ``repr`` round-trips);
- ±∞ are the strings ``"inf"`` and ``"-inf"`` (an unstable loop's H∞, an
  infeasible point's improvement);
- ``null`` only where the quantity does not exist: a parameter the variant has
  no element for, a peak frequency of an infinite norm (NaN inside espijax), or
  where float64 cannot compute it (an evaluate document names such figures and
  the reason in its ``float64`` block; never a made-up ±∞);
- NaN is never written (`dumps` refuses it).
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np

__all__ = [
    "dumps",
    "jsonable",
]


def number(x) -> float | str | None:
    """One number under the policy (module docstring); ``None`` stays ``null``."""
    if x is None:
        return None
    x = float(x)
    if math.isnan(x):
        return None
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return x


def jsonable(obj: Any) -> Any:
    """``obj`` with every float (numpy scalars and arrays too) mapped by `number`, recursively.

    Parameters
    ----------
    obj : object
        Plain data.

    Returns
    -------
    object
        The same structure with floats by the number policy (±∞ -> "inf"/"-inf").

    Raises
    ------
    Nothing.
    """
    if isinstance(obj, bool | np.bool_):
        return bool(obj)
    if isinstance(obj, int | np.integer):
        return int(obj)
    if isinstance(obj, float | np.floating):
        return number(obj)
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [jsonable(v) for v in obj]
    return obj


def dumps(obj: Any, **kwargs) -> str:
    """``json.dumps`` of `jsonable` (obj); NaN or ±∞ left over is an error, never ``NaN`` in a file.

    Parameters
    ----------
    obj : object
        Plain data (dicts, lists, numbers, numpy values).
    **kwargs
        Passed to ``json.dumps``.

    Returns
    -------
    str
        The JSON text.

    Raises
    ------
    ValueError
        A NaN or ±∞ that `jsonable` left (``allow_nan=False``).
    """
    return json.dumps(jsonable(obj), allow_nan=False, **kwargs)
