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


def _concrete(name: str, x, scalar: bool = False) -> np.ndarray | None:
    """``x`` as a float array, or None for a traced value (not checked); ``scalar``: one real number.

    A string, a bool, a complex number or a nested sequence is not a number: `InputError` naming ``name``.
    """
    if isinstance(x, jax.core.Tracer):
        return None
    arr = None
    if not isinstance(x, str | bytes | bool | np.bool_):
        try:
            arr = np.asarray(x)
        except (TypeError, ValueError):
            arr = None
    if arr is None or arr.dtype.kind not in "iuf" or (scalar and arr.ndim != 0):
        what = "a real number (a float)" if scalar else "real numbers"
        shown = f"an array of shape {arr.shape}" if arr is not None and arr.ndim else repr(x)
        raise InputError(f"{name} must be {what}, got {shown}")
    return arr.astype(np.float64)


def check_number(name: str, value) -> float:
    """A concrete real scalar (an int or float, a numpy scalar or 0-d array) as a float, else
    `InputError` naming ``name`` (a list, an array, a str or a bool is refused); traced: unchanged.

    Parameters
    ----------
    name : str
        How the error names the value.
    value : object
        The value.

    Returns
    -------
    float or traced value
        The number as a float.

    Raises
    ------
    InputError
        Not one real number.
    """
    arr = _concrete(name, value, scalar=True)
    return value if arr is None else float(arr)


def check_positive(name: str, value, scalar: bool = False) -> None:
    """`InputError` naming ``name`` unless every entry of a concrete ``value`` is positive and finite
    (``scalar``: and ``value`` is one real number, `check_number`).

    Parameters
    ----------
    name : str
        How the error names the value.
    value : number or array
        The value (traced: not checked).
    scalar : bool
        It must be one real number (default False).

    Raises
    ------
    InputError
        An entry that is not positive and finite, or (``scalar``) not one real number.
    """
    arr = _concrete(name, value, scalar)
    if arr is not None and not np.all(np.isfinite(arr) & (arr > 0)):
        shown = value if arr.ndim == 0 else arr.tolist()
        raise InputError(f"{name} must be positive and finite, got {shown!r}")


#: the largest seed (`jax.random.PRNGKey` and numpy's generator take 64-bit integers)
MAX_SEED = 2**63 - 1


def check_nonnegative(name: str, value, scalar: bool = False) -> None:
    """`InputError` naming ``name`` unless every entry of a concrete ``value`` is non-negative and finite.

    Parameters
    ----------
    name : str
        How the error names the value.
    value : number or array
        The value (traced: not checked).
    scalar : bool
        It must be one real number (default False).

    Raises
    ------
    InputError
        A negative or non-finite entry, or (``scalar``) not one real number.
    """
    arr = _concrete(name, value, scalar)
    if arr is not None and not np.all(np.isfinite(arr) & (arr >= 0)):
        shown = value if arr.ndim == 0 else arr.tolist()
        raise InputError(f"{name} must be non-negative and finite, got {shown!r}")


def check_seed(seed, name: str = "seed") -> int:
    """``seed`` a whole number in [0, `MAX_SEED`], else `InputError` naming ``name``.

    Parameters
    ----------
    seed : object
        The seed.
    name : str
        How the error names it (default "seed").

    Returns
    -------
    int
        The seed.

    Raises
    ------
    InputError
        Not a whole number in [0, `MAX_SEED`].
    """
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or not 0 <= seed <= MAX_SEED:
        raise InputError(f"{name} must be a whole number in [0, {MAX_SEED}], got {seed!r}")
    return int(seed)


def check_fields(owner: str, values, names: tuple[str, ...], scalar: bool = False) -> None:
    """`check_positive` of the named fields of a NamedTuple, named ``owner.field``.

    Parameters
    ----------
    owner : str
        How errors name the tuple (``plant``).
    values : NamedTuple
        The tuple.
    names : tuple of str
        The fields checked.
    scalar : bool
        Each field one real number (default False: arrays allowed).

    Raises
    ------
    InputError
        A field that is not positive and finite, named ``owner.field``.
    """
    for name in names:
        check_positive(f"{owner}.{name}", getattr(values, name), scalar)


def check_problem(plant: Plant, ref: Reference | None = None, weight: Weight | None = None, band=None) -> None:
    """The plant, and the reference, weight and band where given: each one real number (a plant
    set is a `Plant` of arrays, passed as ``plants`` and checked by `check_fields`).

    Parameters
    ----------
    plant : Plant
        M, B, K positive and finite, the dampers non-negative and finite.
    ref : Reference or None
        Kv, zeta positive and finite (None: not checked).
    weight : Weight or None
        KN, wc positive and finite (None: not checked).
    band : float or None
        Positive and finite (None: not checked).

    Raises
    ------
    InputError
        The first value that fails, named (``plant.M``, ``band``).
    """
    check_fields("plant", plant, ("M", "B", "K"), scalar=True)
    for name in DAMPERS:
        check_nonnegative(f"plant.{name}", getattr(plant, name), scalar=True)
    if ref is not None:
        check_fields("ref", ref, ("Kv", "zeta"), scalar=True)
    if weight is not None:
        check_fields("weight", weight, ("KN", "wc"), scalar=True)
    if band is not None:
        check_positive("band", band, scalar=True)


def check_variant(variant) -> int:
    """A concrete variant 0..4 as an int (a traced one is passed through).

    Parameters
    ----------
    variant : object
        The variant (an int, `Variant`, numpy integer, or traced).

    Returns
    -------
    int or traced value
        The variant.

    Raises
    ------
    InputError
        A concrete value that is not 0..4.
    """
    if isinstance(variant, jax.core.Tracer):
        return variant
    try:
        return int(Variant(int(variant)))
    except (TypeError, ValueError):
        raise InputError(f"variant must be 0, 1, 2, 3 or 4, got {variant!r}") from None


def check_controller(variant, c: Controller) -> None:
    """The controller's elements that ESπ``variant`` uses (K_m not for ESπ0, m only for ESπ2/4).

    Parameters
    ----------
    variant : int
        The ESπ variant 0..4.
    c : Controller
        The physical parameters.

    Raises
    ------
    InputError
        A used element (concrete) that is not positive and finite, naming it (``controller.Kq``).
    """
    if isinstance(variant, jax.core.Tracer):
        check_fields("controller", c, ("Kq", "Dq", "Deta"), scalar=True)
        return
    v = Variant(int(variant))
    names = ("Kq", "Dq", "Deta") + (("Km",) if v.has_km else ()) + (("m",) if v.has_virtual_mass else ())
    check_fields("controller", c, names, scalar=True)
