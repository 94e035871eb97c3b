"""Plant sets for robust tuning, and the price of robustness.

A plant set is a `Plant` whose leaves have shape (P,). It is given as

- a grid: the Cartesian product of per-parameter value lists (``M``, ``B``,
  ``K`` and the dampers ``dK``, ``dtheta``, ``dq``, which may be 0; a parameter not
  listed keeps its nominal value), each list either
  explicit values or ``min``/``max``/``count`` (linearly spaced, ends included);
- or explicit samples ``[{M = .., B = .., K = ..}, ...]``.

TOML form (``--plant-set FILE.toml``, or the ``[plants]`` table of a sweep config)::

    [grid]
    K = {min = 350.0, max = 400.0, count = 3}
    M = [0.76, 1.0]

    # or instead of [grid]:
    samples = [{M = 1.0, B = 0.598, K = 374.0}, {M = 0.76, B = 0.598, K = 400.0}]

The robust problem (`Problem.plants`) is ``min_z max_p ‖[w_N N, D]‖∞(z, plant_p)``
subject to ``|20 log10 |Z_p/Z_V,p|(ω_k)| <= band`` for every plant p and grid
point ω_k, where ``Z_V,p`` is the ESπV reference on plant p (its inertia M_p).
The controller is one controller: the thesis rules (3.26), (3.27) and
m = (m/M)·M read the nominal (design) plant.
"""

from __future__ import annotations

import itertools
import math

import jax.numpy as jnp
import numpy as np

from ._config import config_number, read_toml
from ._errors import ConfigError
from .model import DAMPERS, PLANT_KEYS, Plant, Reference, Sampling, Sensors, Weight
from .tuning import Optimum, certify_controller

#: the largest plant set a command accepts (every stage is vmapped over it)
MAX_PLANTS = 4096

__all__ = [
    "MAX_PLANTS",
    "load_plant_set",
    "parse_plant_range",
    "plant_grid",
    "plant_rows",
    "plant_set_from_table",
    "price_of_robustness",
    "robustness_price",
]


def _values(where: str, spec, positive: bool = True) -> list[float]:
    """An explicit list, a single number, or ``{min, max, count}`` (non-negative for a damper)."""
    if isinstance(spec, list):
        if not spec:
            raise ConfigError(f"{where}: empty list")
        return [config_number(f"{where}[{i}]", v, positive=positive) for i, v in enumerate(spec)]
    if isinstance(spec, dict):
        unknown = set(spec) - {"min", "max", "count"}
        if unknown:
            raise ConfigError(f"{where}.{sorted(unknown)[0]}: unknown key (use min, max, count)")
        for k in ("min", "max", "count"):
            if k not in spec:
                raise ConfigError(f"{where}.{k}: missing")
        lo = config_number(f"{where}.min", spec["min"], positive=positive)
        hi = config_number(f"{where}.max", spec["max"], positive=positive)
        count = config_number(f"{where}.count", spec["count"], int)
        if count > MAX_PLANTS:
            raise ConfigError(f"{where}.count: {count} values, more than the {MAX_PLANTS} plants a set may hold")
        if hi < lo:
            raise ConfigError(f"{where}: max {hi:g} is below min {lo:g}")
        if count == 1 and hi != lo:
            raise ConfigError(f"{where}.count: 1 point cannot span {lo:g}..{hi:g}")
        return [float(v) for v in np.linspace(lo, hi, count)]
    return [config_number(where, spec, positive=positive)]


def plant_grid(nominal: Plant, values: dict[str, list[float]]) -> Plant:
    """Cartesian product of ``values`` (name -> list); unlisted names keep ``nominal``'s value.

    Parameters
    ----------
    nominal : Plant
        The design plant (its values fill the names not listed).
    values : dict of str to list of float
        Plant parameter name -> its values.

    Returns
    -------
    Plant
        A plant set: every leaf of shape (P,), P the product of the list lengths.

    Raises
    ------
    ConfigError
        More than `MAX_PLANTS` plants (refused before the product is built).
    """
    axes = [values.get(k, [float(getattr(nominal, k))]) for k in PLANT_KEYS]
    size = math.prod(len(a) for a in axes)
    if size > MAX_PLANTS:  # refused before the product is built
        raise ConfigError(f"plant set: {size} plants, more than {MAX_PLANTS}")
    rows = np.array(list(itertools.product(*axes)), dtype=np.float64)
    return Plant(*(jnp.asarray(rows[:, i]) for i in range(len(PLANT_KEYS))))


def plant_set_from_table(table: dict, nominal: Plant, where: str = "plants") -> Plant:
    """A plant set from a parsed TOML table (module docstring); `ConfigError` names the bad key.

    Parameters
    ----------
    table : dict
        A parsed ``[grid]`` or ``samples`` table (module docstring).
    nominal : Plant
        The design plant.
    where : str
        How errors name the table (a file, or ``plants``).

    Returns
    -------
    Plant
        The plant set (leaves (P,)).

    Raises
    ------
    ConfigError
        A table that is not one of the forms, an unknown or bad key, a value out of its range, more than
        `MAX_PLANTS` plants.
    """
    if not isinstance(table, dict):
        raise ConfigError(f"{where}: expected a table")
    unknown = set(table) - {"grid", "samples"}
    if unknown:
        raise ConfigError(f"{where}.{sorted(unknown)[0]}: unknown key (use grid or samples)")
    if ("grid" in table) == ("samples" in table):
        raise ConfigError(f"{where}: give exactly one of grid or samples")
    if "grid" in table:
        grid = table["grid"]
        if not isinstance(grid, dict) or not grid:
            raise ConfigError(f"{where}.grid: expected a non-empty table of {', '.join(PLANT_KEYS)}")
        bad = set(grid) - set(PLANT_KEYS)
        if bad:
            raise ConfigError(f"{where}.grid.{sorted(bad)[0]}: unknown plant parameter (use {', '.join(PLANT_KEYS)})")
        values = {k: _values(f"{where}.grid.{k}", v, positive=k not in DAMPERS) for k, v in grid.items()}
        return plant_grid(nominal, values)
    samples = table["samples"]
    if not isinstance(samples, list) or not samples:
        raise ConfigError(f"{where}.samples: expected a non-empty list of {{M, B, K}} tables")
    if len(samples) > MAX_PLANTS:
        raise ConfigError(f"{where}.samples: {len(samples)} plants, more than {MAX_PLANTS}")
    rows = []
    for i, s in enumerate(samples):
        if not isinstance(s, dict):
            raise ConfigError(f"{where}.samples[{i}]: expected a table {{M, B, K}}")
        bad = set(s) - set(PLANT_KEYS)
        if bad:
            raise ConfigError(
                f"{where}.samples[{i}].{sorted(bad)[0]}: unknown plant parameter (use {', '.join(PLANT_KEYS)})"
            )
        rows.append(
            [
                config_number(
                    f"{where}.samples[{i}].{k}", s.get(k, float(getattr(nominal, k))), positive=k not in DAMPERS
                )
                for k in PLANT_KEYS
            ]
        )
    rows = np.asarray(rows, dtype=np.float64)
    return Plant(*(jnp.asarray(rows[:, i]) for i in range(len(PLANT_KEYS))))


def load_plant_set(path: str, nominal: Plant) -> Plant:
    """`plant_set_from_table` of a TOML file.

    Parameters
    ----------
    path : str
        The TOML file (``--plant-set``).
    nominal : Plant
        The design plant.

    Returns
    -------
    Plant
        The plant set.

    Raises
    ------
    ConfigError
        An unreadable or malformed file, or a table `plant_set_from_table` refuses (file and key named).
    """
    return plant_set_from_table(read_toml(path), nominal, where=path)


def parse_plant_range(text: str) -> tuple[str, list[float]]:
    """``NAME=LO:HI[:COUNT]`` (COUNT default 3) or ``NAME=V1,V2,...``.

    Parameters
    ----------
    text : str
        The ``--plant-range`` value: LO:HI[:COUNT] linearly spaced with the ends, or explicit values.

    Returns
    -------
    tuple of str, list of float
        The parameter's name and its values.

    Raises
    ------
    ConfigError
        No ``=``, an unknown name, a malformed or out-of-range spec (naming ``--plant-range``).
    """
    if "=" not in text:
        raise ConfigError(f"--plant-range: expected NAME=LO:HI[:COUNT], got {text!r}")
    name, spec = (t.strip() for t in text.split("=", 1))
    if name not in PLANT_KEYS:
        raise ConfigError(f"--plant-range: unknown plant parameter {name!r} (use {', '.join(PLANT_KEYS)})")
    where = f"--plant-range {name}"
    positive = name not in DAMPERS
    try:
        if ":" in spec:
            parts = spec.split(":")
            if len(parts) not in (2, 3):
                raise ValueError
            count = int(parts[2]) if len(parts) == 3 else 3
            return name, _values(where, {"min": float(parts[0]), "max": float(parts[1]), "count": count}, positive)
        return name, _values(where, [float(v) for v in spec.split(",")], positive)
    except ValueError as e:
        if isinstance(e, ConfigError):
            raise
        raise ConfigError(f"{where}: expected LO:HI[:COUNT] or V1,V2,..., got {spec!r}") from None


def plant_rows(plants: Plant) -> list[dict[str, float]]:
    """The plant set as a list of ``{M, B, K}`` dicts.

    Parameters
    ----------
    plants : Plant
        A plant set (leaves (P,), or scalars).

    Returns
    -------
    list of dict
        One dict of M, B, K, dK, dtheta, dq (floats) per plant.

    Raises
    ------
    Nothing.
    """
    size = np.size(plants.K)
    columns = [np.broadcast_to(np.asarray(x, dtype=np.float64), (size,)) for x in plants]
    return [dict(zip(PLANT_KEYS, map(float, row), strict=True)) for row in np.stack(columns, axis=1)]


def price_of_robustness(
    variant: int,
    robust: Optimum | None,
    nominal: Optimum | None,
    plants: Plant,
    ref: Reference,
    weight: Weight,
    band: float,
    sensors: Sensors | None = None,
    sampling: Sampling | None = None,
) -> list[dict]:
    """Exact figures of the robust and the nominal optimum on every plant of the set.

    Each row: the plant, then for each controller ``hinf``, ``margin_db`` (thesis
    grid) and ``ok`` (stable, inside the band, finite H∞), from `certify_controller`
    on that plant alone (the loop of the problem's noise model) — the per-plant
    path, independent of the worst-case reduction the optimiser used.

    Parameters
    ----------
    variant : int
        The ESπ variant.
    robust, nominal : Optimum or None
        The robust and the nominal optimum (None: none certified; its entries are then None).
    plants : Plant
        The plant set.
    ref : Reference
        The ESπV reference.
    weight : Weight
        The noise weight.
    band : float
        The band [dB].
    sensors : Sensors or None
        The MISO sensor set (None: the SISO loop).
    sampling : Sampling or None
        With ``sensors``: the sampled loop on each plant (its own hold equivalent); None: continuous.

    Returns
    -------
    list of dict
        One row per plant: ``plant``, ``robust`` and ``nominal`` ({hinf, margin_db, ok} or None).

    Raises
    ------
    InputError
        A plant of the set that `certify_controller` refuses.
    """
    rows = []
    for p in plant_rows(plants):
        plant = Plant(**p)
        row = {"plant": p}
        for label, opt in (("robust", robust), ("nominal", nominal)):
            if opt is None:
                row[label] = None
                continue
            ct = certify_controller(variant, opt.controller, plant, ref, weight, band, sensors, sampling=sampling)
            row[label] = {"hinf": ct.hinf, "margin_db": ct.margin_db, "ok": ct.certified}
        rows.append(row)
    return rows


def robustness_price(
    variant: int,
    robust: Optimum,
    nominal: Optimum,
    plant: Plant,
    table: list[dict],
    ref: Reference,
    weight: Weight,
    band: float,
    sensors: Sensors | None = None,
    sampling: Sampling | None = None,
) -> dict:
    """The price of robustness as defined: the design (nominal) plant's objective at the robust
    optimum against the nominal optimum, ``J_nom(c_rob) / J_nom(c_nom) - 1``; beside it the worst
    case over the set at both, ``max_P J_P(c_rob)`` and ``max_P J_P(c_nom)`` (from ``table``, the rows
    of `price_of_robustness`), and how many plants the nominal optimum leaves outside the band.

    A robust controller equal to the nominal one costs exactly 0 on the design plant. Returns
    ``{"design_plant": {"robust", "nominal", "relative"}, "worst_case": {"robust", "nominal",
    "relative"}, "nominal_outside_band_on": n}`` (objectives absolute, ``relative`` a fraction).

    Parameters
    ----------
    variant : int
        The ESπ variant.
    robust, nominal : Optimum
        The robust and the nominal optimum.
    plant : Plant
        The design plant.
    table : list of dict
        `price_of_robustness`'s rows.
    ref : Reference
        The ESπV reference.
    weight : Weight
        The noise weight.
    band : float
        The band [dB].
    sensors : Sensors or None
        The MISO sensor set (None: the SISO loop).
    sampling : Sampling or None
        With ``sensors``: the sampled loop; None: continuous.

    Returns
    -------
    dict
        As above.

    Raises
    ------
    InputError
        Bad input to `certify_controller`.
    """
    # both through one path (`certify_controller` on the design plant): the same controller costs exactly 0
    j_rob, j_nom = (
        certify_controller(variant, o.controller, plant, ref, weight, band, sensors, sampling=sampling).hinf
        for o in (robust, nominal)
    )
    w_rob = max(row["robust"]["hinf"] for row in table)
    w_nom = max(row["nominal"]["hinf"] for row in table)
    return {
        "design_plant": {"robust": j_rob, "nominal": j_nom, "relative": j_rob / j_nom - 1},
        "worst_case": {"robust": w_rob, "nominal": w_nom, "relative": w_rob / w_nom - 1},
        "nominal_outside_band_on": sum(not row["nominal"]["ok"] for row in table),
    }
