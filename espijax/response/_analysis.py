"""Exact analysis of one closed loop: the impedance constraint, poles, robustness figures,
resonances, and the step response.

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

from .._aot import strong_jit
from ..model import Controller, Plant, Rational, Reference, Weight, closed_loop, objective_row, poly, transfer_functions
from ._freq import CONSTRAINT_INTERVAL, THESIS_GRID, freqresp
from ._peak import Peak, hinf_norm, is_hurwitz, peak_gain, reference_frequency, stationary_points

Array = jax.Array


def impedance_ratio_db(variant, c: Controller, plant: Plant, ref: Reference, omega: Array) -> Array:
    """``20 log10(|Z|/|Z_V|)`` at ω [dB].

    Parameters
    ----------
    variant : int or traced int
        The ESπ variant 0..4.
    c : Controller
        The physical parameters.
    plant : Plant
        The plant.
    ref : Reference
        The ESπV reference.
    omega : array (...,)
        Frequencies [rad/s].

    Returns
    -------
    array (...,)
        20 log10 |Z/Z_V| [dB].

    Raises
    ------
    Nothing: the input is not checked here (`evaluate` checks it).
    """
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
    """``max |20 log10(|Z|/|Z_V|)| - band`` on the thesis grid (or ``omega``) [dB].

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
    band : float or array
        The band [dB] (default 6).
    omega : array or None
        The grid [rad/s] (None: the thesis grid 0.1:0.1:10 ∪ 11:1:1000).

    Returns
    -------
    array
        The band excess [dB] on the grid (≤ 0 inside).

    Raises
    ------
    Nothing: the input is not checked here (`evaluate` checks it).
    """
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
    """Exact ``max_{ω∈interval} |20 log10(|Z|/|Z_V|)| - band`` and its frequency.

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
    band : float or array
        The band [dB] (default 6).
    interval : tuple of float
        [lo, hi] [rad/s] (default (0.1, 1000)).

    Returns
    -------
    tuple of array, array
        The band excess [dB] (≤ 0 inside) and its frequency [rad/s].

    Raises
    ------
    Nothing: the input is not checked here (`evaluate` checks it).
    """
    return continuous_margin(transfer_functions(variant, c, plant, ref)["Z_over_ZV"], band, interval)


def continuous_margin(
    z_over_zv: Rational, band: float | Array, interval: tuple[float, float] = CONSTRAINT_INTERVAL
) -> tuple[Array, Array]:
    """``max_{ω∈interval} |20 log10 |Z/Z_V|(jω)| - band`` [dB] by the exact peak search of
    ``Z/Z_V`` and of ``Z_V/Z``, and the frequency where it is attained.

    Parameters
    ----------
    z_over_zv : Rational
        Z/Z_V of one loop.
    band : float or array
        The band [dB].
    interval : tuple of float
        [lo, hi] [rad/s] (default (0.1, 1000)).

    Returns
    -------
    tuple of array, array
        The band excess [dB] (≤ 0 inside) and its frequency [rad/s].

    Raises
    ------
    Nothing: the input is not checked here (`evaluate` checks it).
    """
    lo, hi = interval
    # both directions as one loop: one copy of the peak search in the compiled program
    num, den = z_over_zv.num, z_over_zv.den
    pk = jax.lax.map(lambda nd: peak_gain(nd[0], nd[1], lo, hi), (jnp.stack([num, den]), jnp.stack([den, num])))
    return band_excess(Peak(pk.value[0], pk.frequency[0]), Peak(pk.value[1], pk.frequency[1]), band)


def band_excess(up: Peak, down: Peak, band: float | Array) -> tuple[Array, Array]:
    """``(20 log10 max(up, down) - band, its frequency)`` [dB] from the peaks of ``Z/Z_V`` (up) and
    ``Z_V/Z`` (down) over one interval: `continuous_margin`'s figure from its two peaks."""
    worst = jnp.maximum(up.value, down.value)
    freq = jnp.where(up.value >= down.value, up.frequency, down.frequency)
    return 20.0 * jnp.log10(worst) - band, freq


def poles_kernel(variant, c: Controller, plant: Plant):
    """``(P, roots, valid, ω_ref)``: the characteristic polynomial and its roots in ``s/ω_ref`` (traceable)."""
    P = closed_loop(variant, c, plant).P
    w_ref = reference_frequency(P)
    r, valid = poly.roots(poly.scale_variable(P, w_ref))
    return P, r, valid, w_ref


_poles_jit = strong_jit(poles_kernel)  # the variant is traced: one compilation serves ESπ0-4


class Poles(NamedTuple):
    """Closed-loop poles (roots of P), their largest real part, damping ratios.

    Parameters
    ----------
    poles : numpy.ndarray
        The closed-loop poles [1/s].
    max_real : float
        Their largest real part [1/s].
    damping : numpy.ndarray
        Each pole's damping ratio −Re p/|p|.
    stable : bool
        Routh–Hurwitz stable and max Re < 0.

    Raises
    ------
    Nothing.
    """

    poles: np.ndarray
    max_real: float
    damping: np.ndarray
    stable: bool


def poles_from_roots(roots, valid, w_ref, hurwitz: bool) -> Poles:
    """`Poles` from the scaled roots of `poles_kernel` (numpy): sorted by real part, largest first;
    ``stable`` = Routh–Hurwitz and max Re < 0."""
    r = np.asarray(roots)[np.asarray(valid)] * float(w_ref)
    r = r[np.argsort(-r.real)]
    max_real = float(np.max(r.real)) if r.size else -np.inf
    with np.errstate(invalid="ignore", divide="ignore"):  # a root at 0 (float64 lost it): NaN damping
        damping = -r.real / np.abs(r)
    return Poles(poles=r, max_real=max_real, damping=damping, stable=bool(hurwitz) and max_real < 0)


def closed_loop_poles(variant, c: Controller, plant: Plant = Plant()) -> Poles:
    """Roots of the characteristic polynomial P; ``stable`` = Routh–Hurwitz and max Re < 0.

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
    Poles
        The roots [1/s], the largest real part, each damping ratio −Re p/|p|, and ``stable``.

    Raises
    ------
    Nothing: the input is not checked here (`evaluate` checks it).
    """
    P, r, valid, w_ref = _poles_jit(variant, c, plant)
    return poles_from_roots(r, valid, w_ref, bool(is_hurwitz(P)))


def sensitivity_peaks(variant, c: Controller, plant: Plant = Plant()) -> dict[str, Peak]:
    """``M_S = ‖S‖∞`` and ``M_T = ‖T‖∞`` (absolute, with their frequencies).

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
    dict of str to Peak
        ``"S"`` (M_S = ‖S‖∞) and ``"T"`` (M_T = ‖T‖∞), absolute gains and their frequencies [rad/s].

    Raises
    ------
    Nothing: the input is not checked here (`evaluate` checks it).
    """
    tfs = transfer_functions(variant, c, plant)
    return {k: hinf_norm(tfs[k].num, tfs[k].den) for k in ("S", "T")}


def objective(variant, c: Controller, plant: Plant = Plant(), weight: Weight = Weight()) -> Peak:
    """Exact thesis objective ``‖[w_N N, D]‖∞`` (3.33).

    Parameters
    ----------
    variant : int or traced int
        The ESπ variant 0..4.
    c : Controller
        The physical parameters.
    plant : Plant
        The plant (default: the thesis's).
    weight : Weight
        The noise weight w_N (default KN = 150, wc = 100 rad/s).

    Returns
    -------
    Peak
        J = ‖[w_N N, D]‖∞ and its frequency [rad/s] (inf where unstable or improper).

    Raises
    ------
    Nothing: the input is not checked here (`evaluate` checks it).
    """
    row = objective_row(variant, c, plant, weight)
    return hinf_norm(row.num, row.den)


def substitution_states(variant, c: Controller, omega, plant: Plant = Plant()) -> dict[str, np.ndarray]:
    """Responses of the mechanical substitution model to τ_ext (q_d = 0) at s = jω.

    From (3.6)-(3.8) and their ESπ1/3/4 analogues (Section 3.3):

        q/τ_ext   = 1 / (s Z(s))                        (Z from the 3-DoF loop)
        η/q       = K / (B s² + D_η s + K)               (motor, 3.7)
        q_m/q     = K_m / (m s² + D_q s + K_m + K_q)     (ESπ1/2: K_q ties q_m to q_d = 0)
        q_m/q     = K_m / (m s² + D_q s + K_m)           (ESπ3/4: D_q damps q_m to ground)

    omega (n,) rad/s; returns complex arrays (n,) for "q", "eta", "qm" [rad per N m]
    (``qm`` is absent for ESπ0, which has no virtual mass coordinate).

    A damped plant (`Plant` dampers): q comes from the damped loop's Z and q_m/q is the
    controller's own, both exact; η/q is (3.7), the substitution model of the undamped
    plant, which the dampers perturb (the thesis's substitution model has none).

    Parameters
    ----------
    variant : int or traced int
        The ESπ variant 0..4.
    c : Controller
        The physical parameters.
    omega : array (n,)
        Frequencies [rad/s].
    plant : Plant
        The plant (default: the thesis's).

    Returns
    -------
    dict of str to numpy.ndarray
        As above.

    Raises
    ------
    Nothing: the input is not checked here (`evaluate` checks it).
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


def resonance_modes(variant: int, c: Controller, plant: Plant = Plant()) -> list[dict]:
    """Oscillatory closed-loop modes (roots λ of P with Im λ > 0), lowest first.

    Each: natural frequency |λ|, damping ratio -Re λ/|λ|, the forced frequency
    ω_d = Im λ, and the substitution-model responses q, η, q_m to τ_ext there.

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
    list of dict
        One per mode: ``omega_n`` = |λ| and ``omega_d`` = Im λ [rad/s], ``zeta`` = −Re λ/|λ|, and the
        substitution-model responses ``q``, ``eta``[, ``qm``] to τ_ext at ω_d (complex).

    Raises
    ------
    Nothing: the input is not checked here (`evaluate` checks it).
    """
    poles = closed_loop_poles(variant, c, plant).poles
    modes = []
    for lam in sorted((p for p in poles if p.imag > 1e-9), key=lambda p: p.imag):
        st = substitution_states(variant, c, [lam.imag], plant)
        modes.append(
            {
                "omega_n": float(abs(lam)),
                "zeta": float(-lam.real / abs(lam)),
                "omega_d": float(lam.imag),
                **{k: complex(v[0]) for k, v in st.items()},
            }
        )
    return modes


def impedance_extrema(variant: int, c: Controller, plant: Plant = Plant(), lo=0.1, hi=1000.0) -> list[dict]:
    """Stationary points of |Z(jω)| in [lo, hi]: dips (resonances) and peaks (anti-resonances).

    Parameters
    ----------
    variant : int or traced int
        The ESπ variant 0..4.
    c : Controller
        The physical parameters.
    plant : Plant
        The plant (default: the thesis's).
    lo, hi : float
        The interval [rad/s] (default 0.1, 1000).

    Returns
    -------
    list of dict
        Each stationary point as ``{"omega": ω [rad/s], "Z_db": 20 log10 |Z|, "kind": "peak" or "dip"}``,
        lowest ω first.

    Raises
    ------
    Nothing: the input is not checked here (`evaluate` checks it).
    """
    tf = transfer_functions(variant, c, plant)["Z"]
    st = stationary_points(tf.num, tf.den)
    out = []
    for w, val, curv, ok in zip(*(np.asarray(a) for a in st), strict=True):
        if ok and lo <= w <= hi:
            out.append(
                {"omega": float(w), "Z_db": float(20.0 * np.log10(np.abs(val))), "kind": "peak" if curv < 0 else "dip"}
            )
    return sorted(out, key=lambda e: e["omega"])


def step_response(tf: Rational, t: np.ndarray) -> np.ndarray:
    """Exact step response of a proper ``tf`` at times t (uniform, t[0] = 0).

    Controllable canonical realisation in the scaled time ``ω_ref t`` and the
    zero-order-hold discretisation ``expm([[A, B], [0, 0]] h)``, exact for a step.

    Parameters
    ----------
    tf : Rational
        A proper SISO function.
    t : numpy.ndarray (n,)
        Uniform times [s], t[0] = 0.

    Returns
    -------
    numpy.ndarray (n,)
        The response to a unit step.

    Raises
    ------
    Nothing: the input is not checked here (`evaluate` checks it).
    """
    w = float(reference_frequency(tf.den))
    num = np.asarray(poly.scale_variable(tf.num, w))
    den = np.asarray(poly.scale_variable(tf.den, w))
    n = int(poly.degree(jnp.asarray(den)))
    a = den[: n + 1] / den[n]
    b = num[: n + 1] / den[n]
    d = b[n]
    c = b[:n] - d * a[:n]
    A = np.zeros((n, n))
    A[:-1, 1:] = np.eye(n - 1)
    A[-1, :] = -a[:n]
    B = np.zeros(n)
    B[-1] = 1.0
    h = (t[1] - t[0]) * w
    # padded to one size (zero rows and columns add identity blocks), so expm compiles once
    aug = np.zeros((tf.den.shape[-1] + 1, tf.den.shape[-1] + 1))
    aug[:n, :n], aug[:n, n] = A, B
    E = np.asarray(jax.scipy.linalg.expm(jnp.asarray(aug * h)))
    Ad, Bd = E[:n, :n], E[:n, n]
    x = np.zeros(n)
    y = np.empty_like(t)
    for k in range(t.size):
        y[k] = c @ x + d
        x = Ad @ x + Bd
    return y
