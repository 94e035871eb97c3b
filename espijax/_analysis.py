"""Frequency responses, the impedance constraint and robustness figures.

Impedance margin (Section 3.6.1): with ``r(ω) = |Z(jω)| / |Z_V(jω)|``

    margin = max_ω |20 log10 r(ω)| - band        (band = 6 dB)

on the thesis grid ω = 0.1:0.1:10 ∪ 11:1:1000 rad/s, or exactly over the
continuous interval [0.1, 1000] through the peak search on ``Z/Z_V`` and
``Z_V/Z``. ``margin <= 0`` means feasible.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from . import _poly as poly
from ._model import (
    Controller,
    Plant,
    Rational,
    Reference,
    Weight,
    closed_loop,
    objective_row,
    transfer_functions,
)
from ._peak import Peak, hinf_norm, is_hurwitz, peak_gain, reference_frequency

Array = jax.Array

#: ω = 0.1:0.1:10 ∪ 11:1:1000 rad/s (the thesis's MATLAB grid, 1090 points)
THESIS_GRID = np.concatenate([np.arange(1, 101) * 0.1, np.arange(11.0, 1001.0)])
#: the continuous constraint interval [rad/s]
CONSTRAINT_INTERVAL = (0.1, 1000.0)


@jax.jit  # also when called eagerly: one compilation per shape, not one per primitive
def freqresp(tf: Rational, omega: Array) -> Array:
    """``H(jω)`` for ω (...,) [rad/s]; num (L,) -> (...,) complex, or (r, L) -> (r, ...).

    Evaluated in the scaled variable ``s/ω_ref`` with `_poly.ratio` (no overflow
    from 1e-3 to 1e7 rad/s and beyond).
    """
    w_ref = reference_frequency(tf.den)
    den = poly.scale_variable(tf.den, w_ref)
    t = 1j * jnp.asarray(omega) / w_ref
    if tf.num.ndim == 1:
        return poly.ratio(poly.scale_variable(tf.num, w_ref), den, t)
    return jax.vmap(lambda n: poly.ratio(poly.scale_variable(n, w_ref), den, t))(tf.num)


def impedance_ratio_db(variant, c: Controller, plant: Plant, ref: Reference, omega: Array) -> Array:
    """``20 log10(|Z|/|Z_V|)`` at ω [dB]."""
    zr = transfer_functions(variant, c, plant, ref)["Z_over_ZV"]
    return 20.0 * jnp.log10(jnp.abs(freqresp(zr, omega)))


def impedance_margin_grid(
    variant,
    c: Controller,
    plant: Plant = Plant(),
    ref: Reference = Reference(),
    band: float | Array = 6.0,
    omega: Array | None = None,
) -> Array:
    """``max |20 log10(|Z|/|Z_V|)| - band`` on the thesis grid (or ``omega``) [dB]."""
    omega = THESIS_GRID if omega is None else omega
    return jnp.max(jnp.abs(impedance_ratio_db(variant, c, plant, ref, omega))) - band


def impedance_margin_continuous(
    variant,
    c: Controller,
    plant: Plant = Plant(),
    ref: Reference = Reference(),
    band: float | Array = 6.0,
    interval: tuple[float, float] = CONSTRAINT_INTERVAL,
) -> tuple[Array, Array]:
    """Exact ``max_{ω∈interval} |20 log10(|Z|/|Z_V|)| - band`` and its frequency."""
    zr = transfer_functions(variant, c, plant, ref)["Z_over_ZV"]
    lo, hi = interval
    up = peak_gain(zr.num, zr.den, lo, hi)
    down = peak_gain(zr.den, zr.num, lo, hi)
    worst = jnp.maximum(up.value, down.value)
    freq = jnp.where(up.value >= down.value, up.frequency, down.frequency)
    return 20.0 * jnp.log10(worst) - band, freq


@jax.jit  # the variant is traced: one compilation serves ESπ0-4
def _poles_kernel(variant, c: Controller, plant: Plant):
    P = closed_loop(variant, c, plant).P
    w_ref = reference_frequency(P)
    r, valid = poly.roots(poly.scale_variable(P, w_ref))
    return P, r, valid, w_ref


class Poles(NamedTuple):
    """Closed-loop poles (roots of P), their largest real part, damping ratios."""

    poles: np.ndarray
    max_real: float
    damping: np.ndarray
    stable: bool


def closed_loop_poles(variant, c: Controller, plant: Plant = Plant()) -> Poles:
    """Roots of the characteristic polynomial P; ``stable`` = Routh–Hurwitz and max Re < 0."""
    P, r, valid, w_ref = _poles_kernel(variant, c, plant)
    r = np.asarray(r)[np.asarray(valid)] * float(w_ref)
    r = r[np.argsort(-r.real)]
    max_real = float(np.max(r.real)) if r.size else -np.inf
    damping = -r.real / np.abs(r)
    stable = bool(is_hurwitz(P)) and max_real < 0
    return Poles(poles=r, max_real=max_real, damping=damping, stable=stable)


def sensitivity_peaks(variant, c: Controller, plant: Plant = Plant()) -> dict[str, Peak]:
    """``M_S = ‖S‖∞`` and ``M_T = ‖T‖∞`` (absolute, with their frequencies)."""
    tfs = transfer_functions(variant, c, plant)
    return {k: hinf_norm(tfs[k].num, tfs[k].den) for k in ("S", "T")}


def objective(variant, c: Controller, plant: Plant = Plant(), weight: Weight = Weight()) -> Peak:
    """Exact thesis objective ``‖[w_N N, D]‖∞`` (3.33)."""
    row = objective_row(variant, c, plant, weight)
    return hinf_norm(row.num, row.den)


def db(x):
    return 20.0 * np.log10(x)


@jax.jit  # the variant is traced: one compilation serves ESπ0-4
def frequency_responses(
    variant, c: Controller, omega: Array, plant: Plant = Plant(), ref: Reference = Reference()
) -> dict[str, Array]:
    """Every function of `transfer_functions` at ω (...,) rad/s (jitted; the variant may be traced)."""
    return {k: freqresp(tf, omega) for k, tf in transfer_functions(variant, c, plant, ref).items()}


def substitution_states(variant, c: Controller, omega, plant: Plant = Plant()) -> dict[str, np.ndarray]:
    """Responses of the mechanical substitution model to τ_ext (q_d = 0) at s = jω.

    From (3.6)-(3.8) and their ESπ1/3/4 analogues (Section 3.3):

        q/τ_ext   = 1 / (s Z(s))                        (Z from the 3-DoF loop)
        η/q       = K / (B s² + D_η s + K)               (motor, 3.7)
        q_m/q     = K_m / (m s² + D_q s + K_m + K_q)     (ESπ1/2: K_q ties q_m to q_d = 0)
        q_m/q     = K_m / (m s² + D_q s + K_m)           (ESπ3/4: D_q damps q_m to ground)

    omega (n,) rad/s; returns complex arrays (n,) for "q", "eta", "qm" [rad per N m]
    (``qm`` is absent for ESπ0, which has no virtual mass coordinate).
    """
    v = int(variant)
    w = np.asarray(omega, dtype=float)
    s = 1j * w
    z = np.asarray(freqresp(transfer_functions(v, c, plant)["Z"], jnp.asarray(w)))
    q = 1.0 / (s * z)
    B, K = float(plant.B), float(plant.K)
    out = {"q": q, "eta": q * K / (B * s**2 + float(c.Deta) * s + K)}
    if v != 0:
        m = float(c.m) if v in (2, 4) else 0.0
        Km, Kq, Dq = float(c.Km), float(c.Kq), float(c.Dq)
        tie = Kq if v in (1, 2) else 0.0
        out["qm"] = q * Km / (m * s**2 + Dq * s + Km + tie)
    return out
