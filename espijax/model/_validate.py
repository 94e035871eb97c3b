"""Checks of concrete input at the public entry points: one `InputError` naming the argument.

Only concrete values are checked: a traced value (inside jit, vmap or grad) is
passed through unchecked, so validation never enters a compiled kernel and costs
nothing there. Every physical quantity must be positive and finite: masses and
inertias (M, B, m), stiffnesses (K, K_q, K_m, K_V), dampings (D_q, D_η, ζ), the
band and the weight (K_N, ω_c). The plant's dampers (dK, dtheta, dq) may also be 0.
"""

from __future__ import annotations

import jax
import numpy as np

from .._errors import InputError
from ._types import Controller, Plant, Reference, Variant, Weight

#: the plant's dampers: 0 (the thesis's plant) or positive
DAMPERS = ("dK", "dtheta", "dq")


def _concrete(x) -> np.ndarray | None:
    """``x`` as a float array, or None for a traced value (not checked)."""
    if isinstance(x, jax.core.Tracer):
        return None
    try:
        return np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(f"expected a number, got {x!r}") from None


def check_positive(name: str, value) -> None:
    """`InputError` naming ``name`` unless every entry of a concrete ``value`` is positive and finite."""
    arr = _concrete(value)
    if arr is not None and not np.all(np.isfinite(arr) & (arr > 0)):
        shown = value if arr.ndim == 0 else arr.tolist()
        raise InputError(f"{name} must be positive and finite, got {shown!r}")


#: the largest seed (`jax.random.PRNGKey` and numpy's generator take 64-bit integers)
MAX_SEED = 2**63 - 1


def check_nonnegative(name: str, value) -> None:
    """`InputError` naming ``name`` unless every entry of a concrete ``value`` is non-negative and finite."""
    arr = _concrete(value)
    if arr is not None and not np.all(np.isfinite(arr) & (arr >= 0)):
        shown = value if arr.ndim == 0 else arr.tolist()
        raise InputError(f"{name} must be non-negative and finite, got {shown!r}")


def check_seed(seed, name: str = "seed") -> int:
    """``seed`` a whole number in [0, `MAX_SEED`], else `InputError` naming ``name``."""
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or not 0 <= seed <= MAX_SEED:
        raise InputError(f"{name} must be a whole number in [0, {MAX_SEED}], got {seed!r}")
    return int(seed)


def check_fields(owner: str, values, names: tuple[str, ...]) -> None:
    """`check_positive` of the named fields of a NamedTuple, named ``owner.field``."""
    for name in names:
        check_positive(f"{owner}.{name}", getattr(values, name))


def check_problem(plant: Plant, ref: Reference | None = None, weight: Weight | None = None, band=None) -> None:
    """The plant, and the reference, weight and band where given."""
    check_fields("plant", plant, ("M", "B", "K"))
    for name in DAMPERS:
        check_nonnegative(f"plant.{name}", getattr(plant, name))
    if ref is not None:
        check_fields("ref", ref, ("Kv", "zeta"))
    if weight is not None:
        check_fields("weight", weight, ("KN", "wc"))
    if band is not None:
        check_positive("band", band)


def check_variant(variant) -> int:
    """A concrete variant 0..4 as an int (a traced one is passed through)."""
    if isinstance(variant, jax.core.Tracer):
        return variant
    try:
        return int(Variant(int(variant)))
    except (TypeError, ValueError):
        raise InputError(f"variant must be 0, 1, 2, 3 or 4, got {variant!r}") from None


def check_controller(variant, c: Controller) -> None:
    """The controller's elements that ESπ``variant`` uses (K_m not for ESπ0, m only for ESπ2/4)."""
    if isinstance(variant, jax.core.Tracer):
        check_fields("controller", c, ("Kq", "Dq", "Deta"))
        return
    v = Variant(int(variant))
    names = ("Kq", "Dq", "Deta") + (("Km",) if v.has_km else ()) + (("m",) if v.has_virtual_mass else ())
    check_fields("controller", c, names)
