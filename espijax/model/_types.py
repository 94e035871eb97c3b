"""The objects of the model: the ESπ variants, plant, reference, weight, controller, rationals.

Every parameter container is a NamedTuple of scalars or arrays (a pytree), so
it passes through jit and vmap; the variant is an integer that may be traced.
"""

from __future__ import annotations

import enum
from typing import NamedTuple

import jax
import numpy as np

from .._errors import InputError

Array = jax.Array


class Variant(enum.IntEnum):
    """The ESπ controller family of Table 3.3: ESπ0 the ESπ controller, ESπ1-4 its enhanced variants with a
    virtual spring K_m to a virtual coordinate q_m (ESπ1, 3) and a virtual mass m (ESπ2, 4).

    Parameters
    ----------
    value : int
        0..4.

    Raises
    ------
    ValueError
        A value outside 0..4.
    """

    ESPI0 = 0
    ESPI1 = 1
    ESPI2 = 2
    ESPI3 = 3
    ESPI4 = 4

    @property
    def label(self) -> str:
        return f"ESπ{int(self)}"

    @property
    def has_virtual_mass(self) -> bool:
        return self in (Variant.ESPI2, Variant.ESPI4)

    @property
    def has_km(self) -> bool:
        return self != Variant.ESPI0


class Plant(NamedTuple):
    """Flexible joint: link inertia M [kg m²], motor inertia B [kg m²], spring K [N m/rad], and
    dampers [N m s/rad]: dK in parallel with the spring, dtheta (motor) and dq (link) viscous
    friction. The dampers default to 0, the thesis's plant::

        M q'' = K (θ - q) + dK (θ' - q') - dq q' + τ_ext
        B θ'' + K (θ - q) + dK (θ' - q') + dtheta θ' = u

    Parameters
    ----------
    M, B : float or array
        Link and motor inertia [kg m²] (default 1 and 0.598, the thesis's); arrays of shape (P,) make a
        plant set (`espijax.optimize`'s ``plants``).
    K : float or array
        Joint stiffness [N m/rad] (default 374).
    dK, dtheta, dq : float or array
        Dampers [N m s/rad]: parallel to the spring, motor friction, link friction (default 0).

    Raises
    ------
    Nothing on construction: the values are checked where they are used (`check_problem`: positive and
    finite M, B, K; non-negative dampers), so a traced plant passes.
    """

    M: Array = 1.0
    B: Array = 0.598
    K: Array = 374.0
    dK: Array = 0.0
    dtheta: Array = 0.0
    dq: Array = 0.0

    @property
    def damped(self) -> bool:
        """Whether a damper is non-zero (concrete plants only)."""
        return any(bool(np.any(np.asarray(x) != 0)) for x in (self.dK, self.dtheta, self.dq))


#: the plant's parameters, as the CLI, plant sets and result files name them
PLANT_KEYS = ("M", "B", "K", "dK", "dtheta", "dq")


class Reference(NamedTuple):
    """ESπV reference (3.3): the impedance Z_V of a spring-mass-damper that the link impedance follows,
    stiffness Kv, damping D_V = 2 ζ √(K_V M).

    Parameters
    ----------
    Kv : float or array
        The reference stiffness K_V [N m/rad] (default 200).
    zeta : float or array
        Its damping ratio ζ (default 0.7).

    Raises
    ------
    Nothing on construction: checked where used (`check_problem`).
    """

    Kv: Array = 200.0
    zeta: Array = 0.7


class Weight(NamedTuple):
    """Noise weight (3.32) ``w_N = K_N / (s + ω_c*)³`` on the sensor noise N in the objective ‖[w_N N, D]‖∞.

    Parameters
    ----------
    KN : float or array
        The gain K_N (default 150).
    wc : float or array
        The corner ω_c* [rad/s] (default 100).

    Raises
    ------
    Nothing on construction: checked where used (`check_problem`).
    """

    KN: Array = 150.0
    wc: Array = 100.0


class Controller(NamedTuple):
    """Physical virtual parameters: Kq, Km [N m/rad], Dq, Deta [N m s/rad], m [kg m²].

    Entries a variant does not use (Km and m for ESπ0, m for ESπ1/3) are ignored.

    Parameters
    ----------
    Kq, Km : float or array
        The virtual stiffnesses K_q (to the set point) and K_m (to the virtual coordinate q_m) [N m/rad].
    Dq, Deta : float or array
        The dampings D_q and D_η [N m s/rad].
    m : float or array
        The virtual mass [kg m²] (ESπ2/4).

    Raises
    ------
    Nothing on construction: checked where used (`check_controller`).
    """

    Kq: Array
    Km: Array
    Dq: Array
    Deta: Array
    m: Array


class Rational(NamedTuple):
    """``num(s)/den(s)``; num (..., L) or a row (..., r, L), den (..., L), ascending and zero-padded.

    `coefficients` gives numpy's form (descending, trimmed) of one concrete function, as
    scipy.signal and python-control take it.

    Parameters
    ----------
    num : array (..., L) or (..., r, L)
        Numerator coefficients, ascending powers of s, zero-padded to one length L (a row: r numerators).
    den : array (..., L)
        Denominator coefficients, ascending.

    Raises
    ------
    Nothing on construction; `to_scipy` and `to_control` raise `InputError` (a row, python-control missing).
    """

    num: Array
    den: Array

    def coefficients(self) -> tuple[np.ndarray, np.ndarray] | tuple[list[np.ndarray], np.ndarray]:
        """``(num, den)`` in descending powers, leading zeros trimmed; for a row, a list of numerators."""
        den = _descending(self.den)
        num = np.asarray(self.num, dtype=np.float64)
        if num.ndim == 1:
            return _descending(num), den
        return [_descending(n) for n in num], den

    def to_scipy(self) -> tuple[np.ndarray, np.ndarray]:
        """``(num, den)`` for `scipy.signal` (``freqresp``, ``lti``, ``TransferFunction``) of a SISO function."""
        num, den = self.coefficients()
        if isinstance(num, list):
            raise InputError("to_scipy takes one function: this Rational is a row; use coefficients() per entry")
        return num, den

    def to_control(self):
        """A ``control.TransferFunction`` (python-control, never a dependency: install it to use this)."""
        try:
            import control  # an optional package, only where it is asked for
        except ImportError:
            raise InputError("to_control needs python-control: pip install control") from None
        return control.TransferFunction(*self.to_scipy())


def _descending(c) -> np.ndarray:
    """Ascending padded coefficients -> numpy's descending form without leading zeros (at least one entry)."""
    c = np.asarray(c, dtype=np.float64)
    if c.ndim != 1:
        raise InputError(f"coefficients: expected one polynomial, got an array of shape {c.shape}")
    nz = np.flatnonzero(c)
    return c[: nz[-1] + 1][::-1].copy() if nz.size else np.zeros(1)
