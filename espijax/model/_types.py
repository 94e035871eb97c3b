"""The objects of the model: the ESπ variants, plant, reference, weight, controller, rationals.

Every parameter container is a NamedTuple of scalars or arrays (a pytree), so
it passes through jit and vmap; the variant is an integer that may be traced.
"""

from __future__ import annotations

import enum
from typing import NamedTuple

import jax

Array = jax.Array


class Variant(enum.IntEnum):
    """The ESπ controller family of Table 3.3."""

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
    """Flexible joint: link inertia M [kg m²], motor inertia B [kg m²], spring K [N m/rad]."""

    M: Array = 1.0
    B: Array = 0.598
    K: Array = 374.0


class Reference(NamedTuple):
    """ESπV reference (3.3): stiffness Kv [N m/rad], damping ratio zeta; D_V = 2 ζ √(K_V M)."""

    Kv: Array = 200.0
    zeta: Array = 0.7


class Weight(NamedTuple):
    """Noise weight (3.32) ``w_N = K_N / (s + ω_c*)³``."""

    KN: Array = 150.0
    wc: Array = 100.0


class Controller(NamedTuple):
    """Physical virtual parameters: Kq, Km [N m/rad], Dq, Deta [N m s/rad], m [kg m²].

    Entries a variant does not use (Km and m for ESπ0, m for ESπ1/3) are ignored.
    """

    Kq: Array
    Km: Array
    Dq: Array
    Deta: Array
    m: Array


class Rational(NamedTuple):
    """``num(s)/den(s)``; num (..., L) or a row (..., r, L), den (..., L), ascending."""

    num: Array
    den: Array
