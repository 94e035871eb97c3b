"""Elasticities of a design problem's certified optimum to the numbers of its problem file.

For a datum p of the file (a number named by its path, `data_path`), the elasticity of the optimum
objective J* and of each tuned parameter θ_i::

    ε_J = d log J* / d log p ≈ (log J*(p e^h) − log J*(p e^−h)) / (2h),   ε_θ = d log θ_i / d log p alike,

each J*(p e^±h) the exact re-optimisation of the changed problem: the exact polish (`polish_design`)
from the optimum, certified. This is a re-optimisation, not an implicit (KKT) derivative: it holds for
any goal structure and for peaks at any frequency, and it needs the optimum to move smoothly with p.
A perturbed problem whose polished point is not certified, or where the polish stopped at its poll limit,
gives no elasticity and says why.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping, Sequence

import numpy as np

from .._errors import InputError
from ._certify import certify_design
from ._file import problem_from_dict
from ._polish import polish_design

__all__ = ["SENSITIVITY_STEP", "data_path", "design_sensitivity"]

#: the relative step h of the central differences (in log p)
SENSITIVITY_STEP = 1e-3


def data_path(tables: dict, path: str) -> tuple[list | dict, str | int]:
    """The container and key of the number at ``path`` in the problem file's tables.

    ``path`` is dotted: table keys, list indices (``plant_set.0.K``), and a goal or controller by its
    ``name`` (``goal.impedance_band.upper``, ``goal.noise_disturbance.weights.0.num.0``). `InputError`
    names the path where it does not lead to a finite, positive number (an elasticity is in log p).

    Parameters
    ----------
    tables : dict
        The problem file's tables (as `read_problem` returns them).
    path : str
        The dotted path.

    Returns
    -------
    tuple
        ``(container, key)``: ``container[key]`` is the number.

    Raises
    ------
    InputError
        A path that leads nowhere, or to something other than a positive finite number.
    """
    parts = path.split(".")
    node, key = tables, None
    for k, part in enumerate(parts):
        if key is not None:
            node = node[key]
        if isinstance(node, list):
            named = [i for i, x in enumerate(node) if isinstance(x, dict) and x.get("name") == part]
            if named:
                key = named[0]
            elif part.isdigit() and int(part) < len(node):
                key = int(part)
            else:
                raise InputError(f"sensitivity: {path}: no element {part!r} in {'.'.join(parts[:k]) or 'the file'}")
        elif isinstance(node, dict) and part in node:
            key = part
        else:
            raise InputError(f"sensitivity: {path}: no key {part!r} in {'.'.join(parts[:k]) or 'the file'}")
    value = node[key]
    if isinstance(value, bool) or not isinstance(value, int | float) or not (math.isfinite(value) and value > 0):
        raise InputError(f"sensitivity: {path} must name a positive finite number, got {value!r}")
    return node, key


def _changed(tables: dict, path: str, factor: float) -> dict:
    doc = copy.deepcopy(tables)
    node, key = data_path(doc, path)
    node[key] = float(node[key]) * factor
    return doc


def design_sensitivity(
    tables: dict, values: Mapping[str, float], paths: Sequence[str], step: float = SENSITIVITY_STEP,
    max_polls: int = 400,
) -> dict:  # fmt: skip
    """Elasticities (module docstring) of the certified point ``values`` of the problem ``tables`` (the
    file's dict) to each datum in ``paths``.

    Returns ``{path: {"objective": ε_J, "params": {name: ε_θ}, "objective_minus", "objective_plus"}}``, or
    for a datum where the re-optimisation fails ``{path: {"objective": None, "error": reason}}``.
    `InputError` for a bad path (before any work), an uncertified ``values``, or a bad ``step``.

    Parameters
    ----------
    tables : dict
        The problem file's tables.
    values : mapping of str to float
        The certified point (parameters by name).
    paths : sequence of str
        The data, as dotted paths (`data_path`).
    step : float
        The relative step h in log p, in [1e-8, 0.1] (default `SENSITIVITY_STEP`).
    max_polls : int
        The polish's poll limit per re-optimisation (default 400).

    Returns
    -------
    dict
        Per path: ``objective`` (ε_J), ``params`` (name → ε_θ), ``objective_plus``, ``objective_minus``; or
        ``objective`` None and ``error``.

    Raises
    ------
    InputError
        A bad path, step or ``values``, or a point that is not certified.
    """
    if not (isinstance(step, float) and 1e-8 <= step <= 0.1):
        raise InputError(f"sensitivity: step must be a float in [1e-8, 0.1], got {step!r}")
    if not paths:
        raise InputError("sensitivity: name at least one datum (a dotted path of the problem file)")
    for p in paths:
        data_path(tables, p)
    base = problem_from_dict(tables)
    z0 = base.decision(values)
    if not certify_design(base, z0)["certified"]:
        raise InputError("sensitivity: the point is not certified on its problem: no optimum to differentiate")
    out = {}
    for p in paths:
        ends = []
        for sign in (1.0, -1.0):
            prob = problem_from_dict(_changed(tables, p, math.exp(sign * step)))
            # a first poll step of 10 h (the optimum moves by about its elasticity times h), the last 1e-10:
            # the difference quotient divides the polish's error by 2h
            start = certify_design(prob, z0)
            z, cert, polls = polish_design(prob, z0, start, step=10 * step, min_step=1e-10, max_polls=max_polls)
            ends.append((z, cert, polls))
        failed = [c for c in ends if not c[1]["certified"] or c[2] >= max_polls]
        if failed:
            why = "not certified" if not failed[0][1]["certified"] else f"the polish reached its {max_polls} polls"
            out[p] = {"objective": None, "error": f"the re-optimised point at p·e^(±{step:g}) is {why}"}
            continue
        (zp, cp, _), (zm, cm, _) = ends
        theta = lambda c: np.array([c["values"][q.name] for q in base.free])  # noqa: E731
        d_theta = (np.log(np.abs(theta(cp))) - np.log(np.abs(theta(cm)))) / (2 * step)
        out[p] = {
            "objective": (math.log(cp["objective"]) - math.log(cm["objective"])) / (2 * step),
            "params": {q.name: float(d) for q, d in zip(base.free, d_theta, strict=True)},
            "objective_plus": cp["objective"],
            "objective_minus": cm["objective"],
        }
    return out
