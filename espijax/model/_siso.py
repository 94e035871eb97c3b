"""The single flexible joint, the ESπ controller family and its closed loop.

Plant (thesis eqs. 2.12, 2.13, 3.1, 3.2, with the dampers of `Plant`, k = K + dK s)::

    M q'' = K (θ - q) + τ_ext,      B θ'' + K (θ - q) = u          (undamped)
    G   = q/u     = k / d_G,        d_G = (M s² + dq s + k)(B s² + dθ s + k) - k²
    G_d = q/τ_ext = (B s² + dθ s + k) / d_G

undamped ``d_G = B M s⁴ + (B K + K M) s²``. Every polynomial is written as its undamped
form plus the damper terms, so with the dampers 0 the arithmetic, and every bit, is the
thesis plant's.

Controller (Sections 3.4-3.5, Table 3.3): ``ū1 = K1 q_d - K2 q`` with
``K2 = n2/d2``, ``K1 = n1/d2`` and the ESπ transformation (2.19) give the
3-DoF law (3.19) ``u = K_v q_d - K_y q + K_τ τ_ext`` with

    K_y = n_Ky / (K d2),   n_Ky = D_η s (M s² + K) d2 + (B s² + D_η s + K) n2
    K_v = n1 (B s² + D_η s + K) / (K d2),   K_τ = D_η s / K.

Closed loop (eqs. 2.2-2.5, 3.24, 3.25) over one characteristic polynomial
``P = K (d_G d2 + n_Ky)``, with every cancellation done by hand:

    S = K d2 d_G / P               T = K n_Ky / P            (S + T = 1)
    N = -n_Ky d_G / P              R = K n1 (B s² + D_η s + K) / P
    D = (-K² D_η s d2 - (B s² + K)(B s² + D_η s + K) n2) / P
    1/Z = s K d2 (B s² + D_η s + K) / P

The numerator of D follows from ``D_η s d_G d2 - n_Ky n_Gd`` with the identity
``d_G - (M s² + K)(B s² + K) = -K²``: the s⁷ terms of ESπ2/ESπ4 that MATLAB's
minreal had to cancel numerically never appear, so properness is exact.

A damped plant: the law (3.19) is the controller's and reads M, B and K only (as the
D_η rule (3.26) does); the dampers enter through G and G_d. The factor K that the
controller's denominator ``K d2`` shared with G's numerator is now ``k = K + dK s``,
so that cancellation no longer holds and the polynomials are formed without it::

    P = K (d_G d2 + n_Ky) + dK s n_Ky                     T = (K + dK s) n_Ky / P
    R = (K + dK s) n1 (B s² + D_η s + K) / P
    D = (D_η s d2 ((dq + dK) s n_Gd - k²) - n_Gd (B s² + D_η s + K) n2) / P
    1/Z = s d2 (K (B s² + D_η s + K) + K (dθ + dK) s + dK D_η s²) / P

(the identity is now ``d_G - (M s² + K) n_Gd = (dq + dK) s n_Gd - k²``); S and N keep
their form. With dK = dθ = dq = 0 each is the undamped formula above.

All polynomials are ascending coefficient arrays padded to `LENGTH`.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from .._aot import strong_jit
from . import _poly as poly
from ._types import Controller, Plant, Rational, Reference, Weight

Array = jax.Array

#: padded length of every closed-loop polynomial (degree <= 9: w_N N and D (s+ω_c)³).
LENGTH = 10
#: padded length of the controller terms n1, n2, d2 (degree <= 2).
TERM_LENGTH = 3


def controller_terms(variant, c: Controller) -> tuple[Array, Array, Array]:
    """``(n1, n2, d2)`` with ``K1 = n1/d2`` and ``K2 = n2/d2`` (Table 3.3), length 3.

    ``variant`` may be a Python int or a traced integer (then all five rows are
    built and one is selected, so a vmap over variants is one kernel).

    Parameters
    ----------
    variant : int or traced int
        The ESπ variant 0..4.
    c : Controller
        The physical parameters.

    Returns
    -------
    tuple of array
        (n1, n2, d2), ascending.

    Raises
    ------
    Nothing: the input is not checked here (traceable).
    """
    z = jnp.zeros_like(jnp.asarray(c.Kq, dtype=jnp.float64))
    Kq, Km, Dq, m = c.Kq, c.Km, c.Dq, c.m
    rows = [
        # ESπ0: K1 = Kq, K2 = Dq s + Kq
        (poly.stack(Kq, z, z), poly.stack(Kq, Dq, z), poly.stack(1.0 + z, z, z)),
        # ESπ1: series Km with (Kq || Dq)
        (poly.stack(Km * Kq, z, z), poly.stack(Km * Kq, Km * Dq, z), poly.stack(Km + Kq, Dq, z)),
        # ESπ2: ESπ1 with a virtual mass m at q_m
        (poly.stack(Km * Kq, z, z), poly.stack(Km * Kq, Km * Dq, Km * m), poly.stack(Km + Kq, Dq, m)),
        # ESπ3: Kq in parallel with (Km series Dq); K1 = Kq = Kq d2 / d2
        (poly.stack(Kq * Km, Kq * Dq, z), poly.stack(Km * Kq, (Km + Kq) * Dq, z), poly.stack(Km, Dq, z)),
        # ESπ4: ESπ3 with a virtual mass m
        (
            poly.stack(Kq * Km, Kq * Dq, Kq * m),
            poly.stack(Km * Kq, (Km + Kq) * Dq, (Km + Kq) * m),
            poly.stack(Km, Dq, m),
        ),
    ]
    if isinstance(variant, int):
        return rows[int(variant)]
    stacked = [jnp.stack([r[i] for r in rows]) for i in range(3)]
    return tuple(s[variant] for s in stacked)


class ClosedLoop(NamedTuple):
    """Closed-loop numerators over the characteristic polynomial ``P`` (all length LENGTH).

    See the module docstring for the formulas. ``L = n_Ky / (d2 d_G)`` is kept as
    ``loop_num``/``loop_den``.

    Parameters
    ----------
    P : array (LENGTH,)
        The characteristic polynomial.
    S_num, T_num, N_num, D_num, R_num, Zinv_num : array (LENGTH,)
        The numerators of S, T, N, D, R and 1/Z over P.
    loop_num, loop_den : array (LENGTH,)
        The loop gain L.
    d2 : array
        The controller's denominator.
    motor : array
        The motor polynomial B s² + D_η s + K.

    Raises
    ------
    Nothing.
    """

    P: Array
    S_num: Array
    T_num: Array
    N_num: Array
    D_num: Array
    R_num: Array
    Zinv_num: Array
    loop_num: Array
    loop_den: Array
    d2: Array
    motor: Array  # B s² + D_η s + K


def plant_polys(plant: Plant) -> tuple[Array, Array]:
    """``(d_G, n_Gd)`` (module docstring); undamped ``d_G = B M s⁴ + (B+M) K s²``, ``n_Gd = B s² + K``.

    Damped, ``d_G = B M s⁴ + (M dθ + B dq + (B+M) dK) s³ + ((B+M) K + dq dθ + (dq+dθ) dK) s²
    + (dq+dθ) K s`` and ``n_Gd = B s² + (dθ + dK) s + K``, each the undamped coefficient plus
    the damper terms (exact zeros when undamped).
    """
    M, B, K, dK, dth, dq = plant
    d_G = poly.stack(
        0.0 * K,
        (dq + dth) * K,
        (B + M) * K + (dq * dth + (dq + dth) * dK),
        M * dth + B * dq + (B + M) * dK,
        B * M,
    )
    return d_G, poly.stack(K, dth + dK, B)


@strong_jit  # eager callers compile once; inside jit it is inlined (the variant may be traced)
def closed_loop(variant, c: Controller, plant: Plant = Plant()) -> ClosedLoop:
    """Closed-loop polynomials of ESπ``variant`` on ``plant`` (module docstring).

    Parameters
    ----------
    variant : int or traced int
        The ESπ variant 0..4.
    c : Controller
        The physical parameters.
    plant : Plant
        The plant (default: the thesis's).

    Returns
    -------
    ClosedLoop
        The polynomials, ascending.

    Raises
    ------
    Nothing: the input is not checked here (traceable).
    """
    M, B, K, dK, dth, dq = plant
    n1, n2, d2 = controller_terms(variant, c)
    z = jnp.zeros_like(jnp.asarray(K, dtype=jnp.float64))
    d_G, n_Gd = plant_polys(plant)
    motor = poly.stack(K, c.Deta, B)  # B s² + D_η s + K, the controller's
    link = poly.stack(z, K, z, M)  # s (M s² + K), the controller's
    n_Ky = poly.add(c.Deta * poly.mul(link, d2), poly.mul(motor, n2))
    L = LENGTH
    s1 = poly.stack(z, 1.0 + z)
    s_nKy = poly.mul(s1, n_Ky)  # the damper terms: exact zeros when undamped
    P = poly.add(K * poly.add(poly.mul(d_G, d2), n_Ky, length=L), dK * s_nKy, length=L)
    S_num = K * poly.mul(d2, d_G, length=L)
    T_num = poly.add(K * poly.fit(n_Ky, L), dK * s_nKy, length=L)
    N_num = -poly.mul(n_Ky, d_G, length=L)
    s_d2 = poly.mul(s1, d2)
    damped_identity = poly.add(
        (dq + dK) * poly.mul(s1, n_Gd), poly.stack(z, -2.0 * K * dK, -(dK**2))
    )  # (dq + dK) s n_Gd - k² + K²
    D_num = poly.add(
        -(K**2) * c.Deta * s_d2,
        -poly.mul_all(n_Gd, motor, n2),
        c.Deta * poly.mul(s_d2, damped_identity),
        length=L,
    )
    n1_motor = poly.mul(n1, motor)
    R_num = poly.add(K * poly.fit(n1_motor, L), dK * poly.mul(s1, n1_motor), length=L)
    Zinv_num = poly.add(
        K * poly.mul_all(s1, d2, motor, length=L),
        poly.mul_all(s1, d2, poly.stack(z, K * (dth + dK), dK * c.Deta), length=L),
        length=L,
    )
    return ClosedLoop(
        P=P,
        S_num=S_num,
        T_num=T_num,
        N_num=N_num,
        D_num=D_num,
        R_num=R_num,
        Zinv_num=Zinv_num,
        loop_num=poly.add(poly.fit(n_Ky, L), (dK / K) * s_nKy, length=L),
        loop_den=poly.mul(d2, d_G, length=L),
        d2=d2,
        motor=motor,
    )


def reference_polys(plant: Plant, ref: Reference) -> Array:
    """``M s² + D_V s + K_V`` with ``D_V = 2 ζ √(K_V M)`` (Table 3.2)."""
    Dv = 2.0 * ref.zeta * jnp.sqrt(ref.Kv * plant.M)
    return poly.stack(ref.Kv, Dv, plant.M)


def weight_den(weight: Weight) -> Array:
    """``(s + ω_c)³`` ascending."""
    w = jnp.asarray(weight.wc, dtype=jnp.float64)
    return poly.stack(w**3, 3 * w**2, 3 * w, 1.0 + 0 * w)


@strong_jit  # eager callers compile once; inside jit it is inlined (the variant may be traced)
def transfer_functions(
    variant, c: Controller, plant: Plant = Plant(), ref: Reference = Reference()
) -> dict[str, Rational]:
    """All closed-loop functions as `Rational`s of length LENGTH.

    Keys: S, T, N, D, R, Z, L, G, Gd, Z_V, R_V, Z_over_ZV.

    Parameters
    ----------
    variant : int or traced int
        The ESπ variant 0..4.
    c : Controller
        The physical parameters.
    plant : Plant
        The plant (default: the thesis's).
    ref : Reference
        The ESπV reference (default Kv = 200 N m/rad, ζ = 0.7).

    Returns
    -------
    dict of str to Rational
        The functions by name.

    Raises
    ------
    Nothing: the input is not checked here (traceable).
    """
    cl = closed_loop(variant, c, plant)
    L = LENGTH
    d_G, n_Gd = plant_polys(plant)
    refp = reference_polys(plant, ref)
    z = jnp.zeros_like(jnp.asarray(plant.K, dtype=jnp.float64))
    s = poly.stack(z, 1.0 + z)
    P = cl.P
    return {
        "S": Rational(cl.S_num, P),
        "T": Rational(cl.T_num, P),
        "N": Rational(cl.N_num, P),
        "D": Rational(cl.D_num, P),
        "R": Rational(cl.R_num, P),
        "Z": Rational(P, cl.Zinv_num),
        "L": Rational(cl.loop_num, cl.loop_den),
        "G": Rational(poly.pad(poly.stack(plant.K, plant.dK), L), poly.pad(d_G, L)),
        "Gd": Rational(poly.pad(n_Gd, L), poly.pad(d_G, L)),
        "Z_V": Rational(poly.pad(refp, L), poly.pad(s, L)),
        "R_V": Rational(poly.pad(poly.stack(ref.Kv), L), poly.pad(refp, L)),
        "Z_over_ZV": siso_z_over_zv(cl, plant, ref),
    }


def siso_z_over_zv(cl: ClosedLoop, plant: Plant, ref: Reference) -> Rational:
    """``Z/Z_V`` with the factor s cancelled by hand: ``P / (K d2 (B s²+D_η s+K)(M s²+D_V s+K_V))``
    (damped: ``K (B s²+D_η s+K)`` gains ``K (dθ + dK) s + dK D_η s²``, module docstring)."""
    refp = reference_polys(plant, ref)
    deta = cl.motor[1]
    extra = poly.stack(0.0 * plant.K, plant.K * (plant.dtheta + plant.dK), plant.dK * deta)
    return Rational(
        cl.P,
        poly.add(
            plant.K * poly.mul_all(cl.d2, cl.motor, refp, length=LENGTH),
            poly.mul_all(cl.d2, extra, refp, length=LENGTH),
            length=LENGTH,
        ),
    )


@strong_jit  # eager callers compile once; inside jit it is inlined (the variant may be traced)
def objective_row(variant, c: Controller, plant: Plant = Plant(), weight: Weight = Weight()) -> Rational:
    """The thesis objective row ``[w_N N, D]`` (3.33) over one common denominator.

    ``num`` (2, LENGTH): ``K_N N_num`` and ``D_num (s+ω_c)³``; ``den = P (s+ω_c)³``,
    so ``σ̄²(jω) = (|num_0|² + |num_1|²) / |den|²``.

    Parameters
    ----------
    variant : int or traced int
        The ESπ variant 0..4.
    c : Controller
        The physical parameters.
    plant : Plant
        The plant (default: the thesis's).
    weight : Weight
        The noise weight (default KN = 150, wc = 100 rad/s).

    Returns
    -------
    Rational
        The row.

    Raises
    ------
    Nothing: the input is not checked here (traceable).
    """
    return siso_row(closed_loop(variant, c, plant), weight)


def siso_row(cl: ClosedLoop, weight: Weight) -> Rational:
    """`objective_row` of an already built closed loop."""
    cube = weight_den(weight)
    L = LENGTH
    num = jnp.stack([weight.KN * cl.N_num, poly.mul(cl.D_num, cube, length=L)], axis=0)
    den = poly.mul(cl.P, cube, length=L)
    return Rational(num, den)


@strong_jit  # eager callers compile once; inside jit it is inlined (the variant may be traced)
def controller_transfer_functions(variant, c: Controller, plant: Plant = Plant()) -> dict[str, Rational]:
    """The 3-DoF controller (3.19) ``u = K_v q_d - K_y q + K_τ τ_ext`` as `Rational`s of length LENGTH.

    ``K_y = n_Ky/(K d2)``, ``K_v = n1 (B s² + D_η s + K)/(K d2)``, ``K_τ = D_η s/K``
    (module docstring); K_τ is improper by one degree, as the thesis's law is.

    Parameters
    ----------
    variant : int or traced int
        The ESπ variant 0..4.
    c : Controller
        The physical parameters.
    plant : Plant
        The plant (default: the thesis's).

    Returns
    -------
    dict of str to Rational
        ``K_v``, ``K_y``, ``K_tau``.

    Raises
    ------
    Nothing: the input is not checked here (traceable).
    """
    n1, n2, d2 = controller_terms(variant, c)
    M, B, K = plant.M, plant.B, plant.K
    z = jnp.zeros_like(jnp.asarray(K, dtype=jnp.float64))
    motor = poly.stack(K, c.Deta, B)
    link = poly.stack(z, K, z, M)
    n_Ky = poly.add(c.Deta * poly.mul(link, d2), poly.mul(motor, n2))
    den = poly.pad(K * d2, LENGTH)
    return {
        "K_v": Rational(poly.mul(n1, motor, length=LENGTH), den),
        "K_y": Rational(poly.fit(n_Ky, LENGTH), den),
        "K_tau": Rational(poly.pad(poly.stack(z, c.Deta), LENGTH), poly.pad(poly.stack(K + z), LENGTH)),
    }
