"""Parameter sets: the thesis's reduced parameters and the free physical set.

Thesis rules (Section 3.6.2):

    D_η = 0.3 · 2 √(K B)            (3.26)
    D_q = 0.7 · 2 √(K_q M)          (3.27)
    ESπ1/2:  K_m = K_V (X + 1),  K_q = K_V (X + 1) / X     (3.30, 3.31)
    ESπ3/4:  K_q = K_V,  K_m free
    ESπ2/4:  m = (m/M) · M
    ESπ0:    K_q = K_V

The thesis vector is ``theta = (p1, p2)`` with p1 = X (ESπ1/2) or K_m
(ESπ3/4) and p2 = m/M (ESπ2/4); unused entries are ignored, so every variant
shares one shape and a vmap over variants is one kernel.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from .._errors import InputError
from ._types import Controller, Plant, Reference, Variant
from ._validate import check_number, check_positive, check_problem, check_variant

Array = jax.Array

ETA_DAMPING = 0.3  # ζ of D_η, (3.26)
LINK_DAMPING = 0.7  # ζ of D_q, (3.27)

#: thesis parameter names per variant (CLI spelling)
THESIS_NAMES: dict[int, tuple[str, ...]] = {
    0: (),
    1: ("X",),
    2: ("X", "m"),
    3: ("Km",),
    4: ("Km", "m"),
}
FREE_NAMES = ("Kq", "Km", "Dq", "Deta", "m")

#: Table 3.4 start parameters (m as m/M)
START: dict[int, dict[str, float]] = {
    0: {},
    1: {"X": 10.0},
    2: {"X": 10.0, "m": 0.1},
    3: {"Km": 2000.0},
    4: {"Km": 2000.0, "m": 0.1},
}

#: Table 4.1 optimised parameters published by the thesis (m as m/M)
TABLE_4_1: dict[int, dict[str, float]] = {
    1: {"X": 5.3980},
    2: {"X": 2.7273, "m": 0.3898},
    3: {"Km": 1154.6},
    4: {"Km": 1000.6, "m": 0.0754},
}


def default_deta(plant: Plant, xp=jnp) -> Array:
    """D_η = 0.3 · 2 √(K B) (3.26): the motor-side damping of the thesis rules.

    Parameters
    ----------
    plant : Plant
        The plant; its spring K [N m/rad] and motor inertia B [kg m²] are read.
    xp : module
        The array module, ``jax.numpy`` (default, traceable) or ``numpy`` (concrete input: no compilation).

    Returns
    -------
    array
        D_η [N m s/rad], of the broadcast shape of K and B.

    Raises
    ------
    Nothing of its own: the input is not checked (`from_thesis` checks it).
    """
    return ETA_DAMPING * 2.0 * xp.sqrt(plant.K * plant.B)


def default_dq(Kq: Array, plant: Plant, xp=jnp) -> Array:
    """D_q = 0.7 · 2 √(K_q M) (3.27): the damping of the virtual spring K_q.

    Parameters
    ----------
    Kq : array
        The virtual stiffness K_q [N m/rad].
    plant : Plant
        The plant; its link inertia M [kg m²] is read.
    xp : module
        The array module, ``jax.numpy`` (default, traceable) or ``numpy``.

    Returns
    -------
    array
        D_q [N m s/rad], of the broadcast shape of K_q and M.

    Raises
    ------
    Nothing of its own: the input is not checked.
    """
    return LINK_DAMPING * 2.0 * xp.sqrt(Kq * plant.M)


def from_thesis(variant, theta: Array, plant: Plant = Plant(), ref: Reference = Reference()) -> Controller:
    """Physical `Controller` from the thesis vector ``theta = (p1, p2)`` by the rules (3.26)-(3.31).

    ESπ1/2: K_m = K_V (X + 1), K_q = K_V (X + 1)/X with p1 = X; ESπ3/4: K_q = K_V, K_m = p1; ESπ0:
    K_q = K_V; ESπ2/4: m = p2 · M (p2 = m/M); D_q = 0.7 · 2 √(K_q M), D_η = 0.3 · 2 √(K B).

    Parameters
    ----------
    variant : int or traced int
        The ESπ variant 0..4 (may be traced: one kernel for every variant).
    theta : array (2,)
        (p1, p2): X or K_m [N m/rad], and m/M; entries the variant does not use are ignored.
    plant : Plant
        The plant whose M, B, K the rules read (default: the thesis's).
    ref : Reference
        The ESπV reference whose Kv the rules read (default Kv = 200 N m/rad).

    Returns
    -------
    Controller
        Kq, Km [N m/rad], Dq, Deta [N m s/rad], m [kg m²] (Km = 0 for ESπ0, m = 0 without a virtual mass).

    Raises
    ------
    InputError
        Concrete input only: a variant outside 0..4, a ``theta`` that is not two numbers, a used entry, plant
        or reference value that is not positive and finite. Traced values are not checked.
    """
    variant = check_variant(variant)
    check_problem(plant, ref)
    if isinstance(variant, int) and not isinstance(theta, jax.core.Tracer):
        th = np.asarray([check_number(f"theta[{i}]", x) for i, x in enumerate(_entries(theta))])
        if variant != 0:
            check_positive("theta[0] (X or Km)", th[0])
        if variant in (2, 4):
            check_positive("theta[1] (m/M)", th[1])
        if all(not isinstance(x, jax.core.Tracer) for x in (*plant, *ref)):
            # concrete input: the same formulas in numpy (IEEE, so the same numbers) cost no compilation
            return _thesis_controller(np, variant, th, plant, ref)
    return thesis_controller(variant, theta, plant, ref)


def _entries(theta) -> list:
    """The two entries of a concrete ``theta`` (p1, p2), else `InputError` naming ``theta``."""
    try:
        entries = list(theta)
    except TypeError:
        entries = None
    if isinstance(theta, str | bytes) or entries is None or len(entries) != 2:
        raise InputError(f"theta must be 2 numbers (p1, p2), got {theta!r}")
    return entries


def thesis_controller(
    variant, theta: Array, plant: Plant = Plant(), ref: Reference = Reference(), xp=jnp
) -> Controller:
    """`from_thesis` without the input checks: the kernel that the optimiser and the certificate trace,
    where a non-physical value is a point to reject (never certified), not bad input.

    Parameters
    ----------
    variant : int or traced int
        The ESπ variant 0..4.
    theta : array (2,)
        (p1, p2): X or K_m [N m/rad], and m/M.
    plant : Plant
        The plant (default: the thesis's).
    ref : Reference
        The ESπV reference (default Kv = 200 N m/rad).
    xp : module
        The array module, ``jax.numpy`` (default) or ``numpy`` (concrete host input: no compilation).

    Returns
    -------
    Controller
        The physical parameters of (3.26)-(3.31), as `from_thesis`.

    Raises
    ------
    Nothing: a non-physical input gives non-finite or negative entries, never an exception.
    """
    return _thesis_controller(xp, variant, theta, plant, ref)


def _thesis_controller(xp, variant, theta, plant: Plant, ref: Reference) -> Controller:
    """(3.26)-(3.31) in the array module ``xp`` (jax.numpy when traced, numpy for concrete input)."""
    theta = xp.asarray(theta, dtype=xp.float64)
    p1, p2 = theta[0], theta[1]
    v = xp.asarray(variant)
    uses_x = (v == 1) | (v == 2)
    x = xp.where(uses_x, p1, 1.0)
    Kq = xp.where(uses_x, ref.Kv * (x + 1.0) / x, ref.Kv * xp.ones_like(p1))
    Km = xp.where(uses_x, ref.Kv * (x + 1.0), xp.where(v == 0, 0.0, p1))
    has_mass = (v == 2) | (v == 4)
    m = xp.where(has_mass, p2 * plant.M, 0.0)
    return Controller(Kq=Kq, Km=Km, Dq=default_dq(Kq, plant, xp), Deta=default_deta(plant, xp), m=m)


def thesis_vector(variant: int, named: dict[str, float]) -> np.ndarray:
    """The thesis vector ``theta = (p1, p2)`` of named thesis parameters, the Table 3.4 start point filling
    the names not given (X = 10, K_m = 2000 N m/rad, m/M = 0.1) and 1.0 the entries the variant does not use.

    Parameters
    ----------
    variant : int
        The ESπ variant 0..4.
    named : dict of str to float
        Thesis parameters by name: ``X`` (ESπ1/2) or ``Km`` [N m/rad] (ESπ3/4), ``m`` (= m/M, ESπ2/4).

    Returns
    -------
    numpy.ndarray (2,)
        float64 (p1, p2), built on the host (no compilation).

    Raises
    ------
    InputError
        An unknown variant, a name not in the variant's thesis set, a value that is not positive and finite.
    """
    names = THESIS_NAMES[check_variant(variant)]
    unknown = set(named) - set(names)
    if unknown:
        raise InputError(
            f"unknown parameter(s) {', '.join(sorted(unknown))} for ESπ{int(variant)}"
            f" (thesis set: {', '.join(names) or 'none'})"
        )
    for k, v in named.items():
        check_positive(k, v, scalar=True)
    full = dict(START[int(variant)])
    full.update(named)
    p1 = full.get("X", full.get("Km", 1.0))
    p2 = full.get("m", 1.0)
    return np.array([p1, p2], dtype=np.float64)


def free_controller(
    variant: int,
    named: dict[str, float],
    plant: Plant = Plant(),
    ref: Reference = Reference(),
) -> Controller:
    """`Controller` from the free set: Kq, Km [N m/rad], Dq, Deta [N m s/rad], m [kg m²].

    Dq and Deta not given follow the rules (3.27) (with the given Kq) and (3.26);
    Kq, Km and m not given keep their values at the variant's Table 3.4 start point.

    Parameters
    ----------
    variant : int
        The ESπ variant 0..4.
    named : dict of str to float
        Free parameters by name (a subset of `FREE_NAMES`), each positive and finite.
    plant : Plant
        The plant of the rules for the names not given (default: the thesis's).
    ref : Reference
        The ESπV reference of the start point (default Kv = 200 N m/rad).

    Returns
    -------
    Controller
        The physical parameters, float64 arrays.

    Raises
    ------
    InputError
        An unknown name, a value that is not positive and finite, a bad variant, plant or reference.
    """
    unknown = set(named) - set(FREE_NAMES)
    if unknown:
        raise InputError(f"unknown free parameter(s) {', '.join(sorted(unknown))}; free set: {', '.join(FREE_NAMES)}")
    for k, v in named.items():
        check_positive(k, v, scalar=True)
    base = from_thesis(variant, thesis_vector(variant, {}), plant, ref)
    values = {k: named.get(k, getattr(base, k)) for k in ("Kq", "Km", "m")}
    values["Dq"] = named.get("Dq", default_dq(jnp.asarray(values["Kq"]), plant))
    values["Deta"] = named.get("Deta", default_deta(plant))
    return Controller(**{k: jnp.asarray(v, dtype=jnp.float64) for k, v in values.items()})


def physical_dict(variant: int, c: Controller) -> dict[str, float | None]:
    """Physical parameters as floats; None where the variant has no such element.

    Parameters
    ----------
    variant : int
        The ESπ variant 0..4 (Km is None for ESπ0, m for ESπ0, 1, 3).
    c : Controller
        Concrete physical parameters.

    Returns
    -------
    dict of str to float or None
        ``Kq``, ``Km`` [N m/rad], ``Dq``, ``Deta`` [N m s/rad], ``m`` [kg m²].

    Raises
    ------
    ValueError
        A variant outside 0..4 (`Variant`).
    """
    v = Variant(int(variant))
    return {
        "Kq": float(c.Kq),
        "Km": float(c.Km) if v.has_km else None,
        "Dq": float(c.Dq),
        "Deta": float(c.Deta),
        "m": float(c.m) if v.has_virtual_mass else None,
    }


def thesis_named(variant: int, theta) -> dict[str, float]:
    """Named thesis parameters of ``theta = (p1, p2)``: p1 as X or Km, p2 as m (= m/M).

    Parameters
    ----------
    variant : int
        The ESπ variant 0..4 (its names: `THESIS_NAMES`).
    theta : array (2,)
        (p1, p2), concrete.

    Returns
    -------
    dict of str to float
        The variant's thesis names and values (empty for ESπ0).

    Raises
    ------
    KeyError
        A variant outside 0..4.
    """
    theta = np.asarray(theta)  # one host copy, not one device slice per entry
    return {name: float(theta[1] if name == "m" else theta[0]) for name in THESIS_NAMES[int(variant)]}


def merged_params(named: dict, physical: dict) -> dict:
    """Named thesis parameters (m as ``m/M``) followed by the physical ones (m in kg m²): the ``params``
    object of every result the CLI writes.

    Parameters
    ----------
    named : dict of str to float
        Thesis parameters (``X`` or ``Km``, ``m`` = m/M); empty for the free set.
    physical : dict of str to float or None
        Physical parameters (`physical_dict`).

    Returns
    -------
    dict
        ``named`` with ``m`` renamed ``m/M``, then ``physical``.

    Raises
    ------
    Nothing.
    """
    return {("m/M" if k == "m" else k): v for k, v in named.items()} | physical
