"""Elasticities of a design problem's certified optimum to the numbers of its problem file.

For a datum p of the file (a number named by its path, `data_path`: the plant's, the goals', a parameter's
fixed value or bounds, a block's constants such as an ESπ block's model (M, B, K) and K_V), the elasticity
of the optimum objective J* and of each tuned parameter θ_i, ``ε_J = d log J*/d log p``,
``ε_θ = d log |θ_i|/d log p``, by one of two methods:

- ``kkt``: the implicit derivative of the epigraph form's KKT system at the optimum (`espijax.design._kkt`:
  soft peaks at their ω*, ω = 0 or ω → ∞, hard peaks, band grid points and parameter bounds as
  constraints, multipliers' signs checked), refused with the reason where it does not apply;
- ``reoptimise``: central differences ``(log J*(p e^h) − log J*(p e^−h)) / (2h)``, each J*(p e^±h) the exact
  re-optimisation of the changed problem (the exact polish `polish_design` from the optimum, certified;
  followed by the active-set polish `polish_active_set` where the file's ``[tune]`` asks for it, as `tune`
  does: the poll alone stalls on the thesis's ESπ2 band wedge);
  it holds for any goal structure, and needs the optimum to move smoothly with p. A perturbed problem
  whose polished point is not certified, or where the polish stopped at its poll limit, gives no
  elasticity and says why.

``auto`` (the default) takes ``kkt`` where it applies and ``reoptimise`` where it is refused (the reason
kept in ``kkt_refused``).
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping, Sequence

import jax
import numpy as np

from .._errors import InputError
from ._active import polish_active_set
from ._certify import certify_design
from ._file import problem_from_dict, tune_options
from ._kkt import (
    KKT_DATA,
    NUMBER_STEP,
    TIGHT,
    NotSmooth,
    active_set,
    kkt_derivatives,
    kkt_solve,
    problem_numbers,
    refine,
    soft_rows,
)
from ._polish import polish_design

__all__ = ["SENSITIVITY_METHODS", "SENSITIVITY_STEP", "data_path", "design_sensitivity"]

#: the methods of `design_sensitivity`
SENSITIVITY_METHODS = ("auto", "kkt", "reoptimise")

#: the relative step h of the central differences (in log p)
SENSITIVITY_STEP = 1e-3

#: the keys of a ``[[controller]]`` table that are data (per ``block``): an ESπ block's model of the joint,
#: K_V (the 3-DoF law's thesis rules), filter corners and observer gain; a rational block's numeric
#: coefficients. Its other keys (``variant``, ``order``, ...) are structure, not data.
BLOCK_DATA = {
    "espi": ("model", "Kv", "velocity_corner", "derivative_corner", "observer_gain"),
    "rational": ("num", "den"),
}


def data_path(tables: dict, path: str) -> tuple[list | dict, str | int]:
    """The container and key of the number at ``path`` in the problem file's tables.

    ``path`` is dotted: table keys, list indices (``plant_set.0.K``, ``controller.0.model.0``), and a goal
    by its ``name`` (``goal.impedance_band.upper``, ``goal.noise_disturbance.weights.0.num.0``). A block's
    data are the keys of `BLOCK_DATA` (``controller.0.model.0`` an ESπ block's M, ``controller.0.Kv``).
    `InputError` names the path where it does not lead to a finite, positive number (an elasticity is in
    log p), or leads to a number that is not data of the problem: a block's structure (``variant``,
    ``order``), a parameter's start ``box``, the ``[tune]`` options.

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
    _check_datum(tables, path, parts)
    value = node[key]
    if isinstance(value, bool) or not isinstance(value, int | float) or not (math.isfinite(value) and value > 0):
        raise InputError(
            f"sensitivity: {path} must name a positive finite number, got {value!r} (an elasticity "
            "∂ log J*/∂ log p is defined for p > 0 only)"
        )
    return node, key


def _check_datum(tables: dict, path: str, parts: list[str]) -> None:
    """`InputError` for a path (that exists) to a number that is not data of the problem (`data_path`)."""
    head = parts[0]
    if head == "tune":
        raise InputError(f"sensitivity: {path}: the [tune] options are how the optimum is searched for, not data")
    if head == "params" and len(parts) > 2 and parts[2] == "box":
        raise InputError(f"sensitivity: {path}: a start box is where the starts are drawn, not data of the optimum")
    if head == "goal" and parts[2:] == ["grid", "points"]:
        raise InputError(f"sensitivity: {path}: a grid's number of points is structure, not data")
    if head == "controller" and len(parts) > 2:
        blocks = tables["controller"]
        table = next((b for b in blocks if isinstance(b, dict) and b.get("name") == parts[1]), None)
        kind = (blocks[int(parts[1])] if table is None else table).get("block")
        keys = BLOCK_DATA.get(kind, ())
        if parts[2] not in keys:
            have = f"its data are {', '.join(keys)}" if keys else "it has none"
            what = f"{parts[2]!r} is the structure of the {kind} block"
            raise InputError(f"sensitivity: {path}: {what}, not data ({have})")


def _changed(tables: dict, path: str, factor: float) -> dict:
    doc = copy.deepcopy(tables)
    node, key = data_path(doc, path)
    node[key] = float(node[key]) * factor
    return doc


def design_sensitivity(
    tables: dict, values: Mapping[str, float], paths: Sequence[str], step: float = SENSITIVITY_STEP,
    max_polls: int = 400, method: str = "auto",
) -> dict:  # fmt: skip
    """Elasticities (module docstring) of the certified point ``values`` of the problem ``tables`` (the
    file's dict) to each datum in ``paths``.

    Returns ``{path: {"objective": ε_J, "params": {name: ε_θ}, "method": ...}}``: with ``kkt`` also the
    ``active`` constraints and their ``multipliers``; with ``reoptimise`` ``objective_minus``,
    ``objective_plus`` (and ``kkt_refused``, the reason, where ``auto`` fell back to it); for a datum where
    neither applies ``{path: {"objective": None, "error": reason, "method": ...}}``. `InputError` for a bad
    path (before any work), an uncertified ``values``, a bad ``step`` or ``method``.

    Parameters
    ----------
    tables : dict
        The problem file's tables.
    values : mapping of str to float
        The certified point (parameters by name).
    paths : sequence of str
        The data, as dotted paths (`data_path`): the plant's and the goals' numbers, a parameter's fixed value
        or bounds (``params.NAME.fixed``), a block's constants (`BLOCK_DATA`: ``controller.0.model.0`` an
        ``espi`` block's model mass M, ``controller.0.Kv`` the 3-DoF law's K_V). KKT differentiates in all
        of them but a rational block's numeric coefficient (re-optimised).
    step : float
        The relative step h in log p of the re-optimisation, in [1e-8, 0.1] (default `SENSITIVITY_STEP`).
    max_polls : int
        The polish's poll limit per re-optimisation (default 400).
    method : str
        ``auto`` (default), ``kkt`` or ``reoptimise`` (`SENSITIVITY_METHODS`).

    Returns
    -------
    dict
        Per path: ``objective`` (ε_J), ``params`` (name → ε_θ), ``method`` and the method's figures; or
        ``objective`` None and ``error``.

    Raises
    ------
    InputError
        A bad path, step, method or ``values``, or a point that is not certified.
    """
    if not (isinstance(step, float) and 1e-8 <= step <= 0.1):
        raise InputError(f"sensitivity: step must be a float in [1e-8, 0.1], got {step!r}")
    if method not in SENSITIVITY_METHODS:
        raise InputError(f"sensitivity: method must be one of {', '.join(SENSITIVITY_METHODS)}, got {method!r}")
    if not paths:
        raise InputError("sensitivity: name at least one datum (a dotted path of the problem file)")
    for p in paths:
        data_path(tables, p)
    base = problem_from_dict(tables)
    z0 = base.decision(values)
    cert0 = certify_design(base, z0)
    if not cert0["certified"]:
        raise InputError("sensitivity: the point is not certified on its problem: no optimum to differentiate")
    out = {}
    kkt = _kkt_all(tables, base, z0, cert0, paths) if method != "reoptimise" else {}
    for p in paths:
        if method == "kkt" or (method == "auto" and "error" not in kkt[p]):
            out[p] = kkt[p]
            continue
        out[p] = _reoptimised(tables, base, z0, p, step, max_polls)
        if method == "auto":
            out[p]["kkt_refused"] = kkt[p]["error"]
    return out


def _kkt_all(tables: dict, base, z0: np.ndarray, cert: dict, paths: Sequence[str]) -> dict:
    """The KKT elasticity (`espijax.design._kkt`) to each datum, or its refusal ``{"objective": None, "error"}``."""
    try:
        specs, z, u, labels, prog = _kkt_point(base, z0, cert)
    except NotSmooth as e:
        return {p: {"objective": None, "error": f"KKT: {e}", "method": "kkt"} for p in paths}
    n0, soft = problem_numbers(base), soft_rows(base, specs)
    out = {}
    for p in paths:
        try:
            dn = _number_derivative(tables, p, n0)
            jac, hess, dc, djac = (np.asarray(a) for a in prog(n0, dn, z, u)[1:])
            dlogj, dz, lam = kkt_solve(jac, hess, dc, djac, specs, soft, labels, z.size)
        except NotSmooth as e:
            out[p] = {"objective": None, "error": f"KKT: {e}", "method": "kkt"}
            continue
        theta = [base.values(z)[q.name] for q in base.free]
        eps = [float(d) if q.log else float(d / t) for q, d, t in zip(base.free, dz, theta, strict=True)]
        out[p] = {
            "objective": dlogj,
            "params": {q.name: e for q, e in zip(base.free, eps, strict=True)},
            "method": "kkt",
            "active": labels,
            "multipliers": [float(x) for x in lam],
        }
    return out


def _kkt_point(base, z0: np.ndarray, cert: dict):
    """The active set and the KKT point near z0: the candidates (`active_set`), Newton onto their KKT point
    (`refine`), a candidate with a negative multiplier dropped where it was only near (not within 1e-6 of
    its bound at z0); where the candidates have no KKT point, again with the tight tolerances (`TIGHT`).
    Returns ``(specs, z, u, labels, program)``."""
    try:
        return _kkt_point_of(base, z0, active_set(base, z0, cert))
    except NotSmooth as first:
        try:
            return _kkt_point_of(base, z0, active_set(base, z0, cert, *TIGHT))
        except NotSmooth as e:
            raise NotSmooth(f"{first}; with the tight tolerances: {e}" if str(e) != str(first) else str(e)) from None


def _kkt_point_of(base, z0: np.ndarray, candidates):
    specs, u0, labels = candidates
    n0 = problem_numbers(base)
    zero = jax.tree.map(np.zeros_like, n0)
    while True:
        soft, prog = soft_rows(base, specs), kkt_derivatives(base, specs)
        c0 = np.asarray(prog(n0, zero, z0, u0)[0])
        top = float(np.max(c0[soft > 0])) if soft.any() else 0.0
        tight = np.where(
            soft > 0, c0 >= top - 1e-6, c0 >= -np.array([1e-4 if k == "band" else 1e-6 for k, *_ in specs])
        )
        z, u, lam = refine(prog, n0, z0, u0, specs, soft)
        worst = int(np.argmin(lam))
        if lam[worst] >= -1e-8 * np.abs(lam).max() or tight[worst]:
            return specs, z, u, labels, prog
        keep = [i for i in range(len(specs)) if i != worst]
        specs, labels = tuple(specs[i] for i in keep), [labels[i] for i in keep]


def _number_derivative(tables: dict, path: str, n0: dict):
    """``d numbers/d log p`` (`problem_numbers`) by central differences of the problem rebuilt exactly at
    p·e^(±`NUMBER_STEP`); `NotSmooth` for a datum outside them or one that changes the problem's shape."""
    head = path.split(".")
    block = head[0] == "controller" and len(head) > 2 and head[2] in n0["blocks"].get(int(head[1]), {})
    if (
        head[0] not in KKT_DATA
        and not block
        and not (head[0] == "params" and len(head) > 2 and head[2] in ("fixed", "bounds"))
    ):
        raise NotSmooth(f"{path} is not one of the numbers the KKT method differentiates (plant, goals, fixed "
                        "values and bounds of parameters, the ESπ blocks' constants)")  # fmt: skip
    if head[0] == "goal" and len(head) > 2 and head[2] == "grid":  # the band's active points would move
        raise NotSmooth(f"{path}: a band's grid frequencies are not among the numbers the KKT method differentiates")
    band = _band_bound(tables, path, n0)
    if band is not None:
        return band
    h = NUMBER_STEP
    try:
        plus, minus = (problem_numbers(problem_from_dict(_changed(tables, path, math.exp(s * h)))) for s in (1, -1))
    except InputError as e:
        raise NotSmooth(f"the problem changed at {path}·e^(±{h:g}) is refused: {e}") from None
    same = lambda a, b: (
        jax.tree.structure(a) == jax.tree.structure(b)
        and all(  # noqa: E731
            np.shape(x) == np.shape(y) for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True)
        )
    )
    if not (same(plus, n0) and same(minus, n0)):
        raise NotSmooth(f"changing {path} changes the problem's structure (a polynomial's degree)")
    with np.errstate(invalid="ignore"):  # an unbounded parameter's ±inf bound: its derivative is 0
        d = jax.tree.map(lambda a, b: np.nan_to_num((np.asarray(a) - np.asarray(b)) / (2 * h), posinf=0, neginf=0),
                         plus, minus)  # fmt: skip
    return d


def _band_bound(tables: dict, path: str, n0: dict):
    """``d numbers/d log p`` of a band's bound ``goal.NAME.upper|lower[.k]`` (the bound itself, on its grid
    points), or None for another path: a band's bounds have at most 3 decimals, so its changed problem is
    not one to rebuild."""
    parts = path.split(".")
    if len(parts) not in (3, 4) or parts[0] != "goal" or parts[2] not in ("lower", "upper"):
        return None
    goals = tables["goal"]
    gi = next((i for i, g in enumerate(goals) if g.get("name") == parts[1]), None)
    gi = int(parts[1]) if gi is None and parts[1].isdigit() else gi
    if gi not in n0["bands"]:
        return None
    node, key = data_path(tables, path)
    d = jax.tree.map(np.zeros_like, n0)
    end = d["bands"][gi][0 if parts[2] == "lower" else 1]
    if len(parts) == 3:
        end[:] = float(node[key])
    else:
        end[int(parts[3])] = float(node[key])
    return d


def _new_value(tables: dict, path: str, factor: float) -> tuple[float, float | None]:
    """``(p, p·factor)``; for a band's bound (at most 3 decimals, `Band`) the nearest such bound instead
    (None where that is p itself)."""
    node, key = data_path(tables, path)
    v = float(node[key])
    parts = path.split(".")
    if not (len(parts) in (3, 4) and parts[0] == "goal" and parts[2] in ("lower", "upper")):
        return v, v * factor
    new = round(v * factor, 3)
    return v, (None if new == v else new)


def _reoptimised(tables: dict, base, z0: np.ndarray, p: str, step: float, max_polls: int) -> dict:
    """The elasticity to ``p`` by central differences of exact re-optimisations (module docstring)."""
    ends, logs = [], []
    active = tune_options(tables).get("active_set", False)
    for sign in (1.0, -1.0):
        old, new = _new_value(tables, p, math.exp(sign * step))
        if new is None:
            return {"objective": None, "method": "reoptimise",
                    "error": f"{p}: a band's bound of 3 decimals has no change of about e^(±{step:g})"}  # fmt: skip
        logs.append(math.log(new / old))
        doc = copy.deepcopy(tables)
        node, key = data_path(doc, p)
        node[key] = new
        try:
            prob = problem_from_dict(doc)
        except InputError as e:
            return {"objective": None, "error": f"the problem changed at p·e^(±{step:g}) is refused: {e}",
                    "method": "reoptimise"}  # fmt: skip
        # a first poll step of 10 h (the optimum moves by about its elasticity times h), the last 1e-10:
        # the difference quotient divides the polish's error by 2h
        start = certify_design(prob, z0)
        z, cert, polls = polish_design(prob, z0, start, step=10 * step, min_step=1e-10, max_polls=max_polls)
        if active and cert["certified"] and polls < max_polls:  # the poll stalls in a thin wedge of band points
            z, cert, _ = polish_active_set(prob, z, cert, min_step=1e-10)
        ends.append((z, cert, polls))
    failed = [c for c in ends if not c[1]["certified"] or c[2] >= max_polls]
    if failed:
        why = "not certified" if not failed[0][1]["certified"] else f"the polish reached its {max_polls} polls"
        return {
            "objective": None,
            "error": f"the re-optimised point at p·e^(±{step:g}) is {why}",
            "method": "reoptimise",
        }
    (zp, cp, _), (zm, cm, _) = ends
    theta = lambda c: np.array([c["values"][q.name] for q in base.free])  # noqa: E731
    span = logs[0] - logs[1]  # 2h, or a band bound's rounded steps
    d_theta = (np.log(np.abs(theta(cp))) - np.log(np.abs(theta(cm)))) / span
    return {
        "objective": (math.log(cp["objective"]) - math.log(cm["objective"])) / span,
        "params": {q.name: float(d) for q, d in zip(base.free, d_theta, strict=True)},
        "method": "reoptimise",
        "objective_plus": cp["objective"],
        "objective_minus": cm["objective"],
    }
