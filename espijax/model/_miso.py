"""The implementation-faithful MISO loop: q and θ measured separately (Sections 3.4, 5).

The SISO model (3.19) feeds every derivative of q from the one signal q; the
implementation of Section 3.4 measures q and θ (q_n = q + n_q, θ_n = θ + n_θ),
differentiates them once numerically, ``V(s) = s`` or the filtered derivative
``ω_v s/(s + ω_v)``, and takes q̈ and the jerk from the link equation fed by an
external-torque estimate τ̂:

    q̈ ≈ (K(θ_n - q_n) + τ̂) / M                            (3.14)
    q⃛ ≈ (K V(θ_n - q_n) + F τ̂) / M,  F = s or ω_f s/(s + ω_f)   (3.15, Fig 4.18)

τ̂ comes from a torque sensor (τ̂ = τ_ext) or a first-order momentum observer of
gain K_O (De Luca et al.), ``(s + K_O) τ̂ = K_O (M s V q_n - K(θ_n - q_n))``, which is
``K_O/(s + K_O) τ_ext`` for exact signals. The controller is (2.16)-(2.19) for all
variants at once:

    ū1 = -K_q' q_n - D_q' V q_n - K_m (q_n - q_m)
    u  = ū1 - D_η (V θ_n - ū̇1/K) + (B/K) ü1

with (K_q', D_q') = (K_q, D_q) for ESπ0 (K_m = 0, no q_m), (0, 0) for ESπ1/2 and
(K_q, 0) for ESπ3/4; q_m follows ``g(s) q_m = K_m q_n``, g = m s² + D_q s + K_m + K_q
(ESπ1/2) or m s² + D_q s + K_m (ESπ3/4), m = 0 for ESπ1/3; ū̇1, ü1 use V on q_n,
the model (3.14), (3.15) for q̈, q⃛ and the controller state for q̇_m, q̈_m (without a
virtual mass q̈_m = (K_m V q_n - g(0) q̇_m)/D_q, the derivative of the q_m equation).

Polynomial form. Multiplying the law by ``L = v_d f_d`` (the filter denominators),
the q_m row by g and the observer row by ``o = (s + K_O) v_d`` clears every
fraction; eliminating q_m and τ̂ leaves ``u = (r_q q_n + r_θ θ_n + c τ_ext)/d``
(d = L g or L g o) and with the plant (2.12), (2.13), d_G = B M s⁴ + (B+M)K s² (undamped; with the dampers of
`Plant`, k = K + dK s, n_Gd = B s² + dθ s + k and d_G as in `plant_polys`):

    χ     = d_G d - k r_q - (M s² + dq s + k) r_θ     (the characteristic polynomial)
    u/n_q = d_G r_q / χ,   u/n_θ = d_G r_θ / χ
    u/τ   = (r_q n_Gd + k r_θ + d_G c) / χ            (the MISO D)
    q/τ   = (n_Gd d - r_θ + k c) / χ                  (Z = χ / (s · numerator))

The law and the observer read M, B and K only: the dampers are the plant's.

χ is the determinant of the cleared 5×5 system in (q, θ, q_m, τ̂, u), so its roots
are every closed-loop mode, observer and filters included. With exact signals
(V = F = s, τ̂ = τ_ext) (3.14), (3.15) are exact and the loop is the SISO loop
(tested against the SISO polynomials and an independent 5×5 linear solve).

All polynomials are ascending, padded to `MISO_LENGTH`; the variant may be traced.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from .._aot import strong_jit
from . import _poly as poly
from ._siso import plant_polys, reference_polys, weight_den
from ._types import Controller, Plant, Rational, Reference, Weight

Array = jax.Array

#: padded length of the MISO polynomials (degree <= 13: d_G r (s+ω_c)³ with every filter on)
MISO_LENGTH = 14
_FORM = 5  # padded length of one coefficient of the cleared law (degree <= 4)


class Sensors(NamedTuple):
    """How the implementation obtains its signals; a None field is static structure.

    ``observer_gain`` K_O [1/s] (None: a torque sensor, τ̂ = τ_ext);
    ``derivative_corner`` ω_f [rad/s] of the τ̇̂ filter (None: ideal; only ESπ0 uses τ̇̂);
    ``velocity_corner`` ω_v [rad/s] of the filtered derivative of q and θ (None: ideal).

    Parameters
    ----------
    observer_gain : float or None
        K_O [1/s] of the momentum observer τ̂_ext; None (default): a torque sensor measures τ_ext.
    derivative_corner : float or None
        ω_f [rad/s] of the first-order filter of τ̇_ext (ESπ0 only); None (default): ideal.
    velocity_corner : float or None
        ω_v [rad/s] of the first-order filter that differentiates q and θ; None (default): ideal. The
        testbed and the export need one (`espijax.TESTBED_SENSORS`: 500 rad/s, the CLI's default).

    Raises
    ------
    Nothing on construction: the values are checked where used (positive and finite).
    """

    observer_gain: Array | None = None
    derivative_corner: Array | None = None
    velocity_corner: Array | None = None


class SensorArrays(NamedTuple):
    """`Sensors` as arrays only (flags 0/1 and values), so one compiled kernel serves every
    sensor configuration: an absent filter or observer is flag 0, and its polynomials are
    then selected as the exact ideal ones (s, 1), so the arithmetic is unchanged.

    Parameters
    ----------
    observer, jerk_filter, velocity_filter : array
        Flags 0/1.
    observer_gain, derivative_corner, velocity_corner : array
        The values (1 where the flag is 0).

    Raises
    ------
    Nothing.
    """

    observer: Array
    observer_gain: Array
    jerk_filter: Array
    derivative_corner: Array
    velocity_filter: Array
    velocity_corner: Array


def sensor_arrays(sensors: Sensors | SensorArrays) -> SensorArrays:
    """Normalise a `Sensors` (None fields allowed) to `SensorArrays`; idempotent.

    Parameters
    ----------
    sensors : Sensors or SensorArrays
        The sensor set.

    Returns
    -------
    SensorArrays
        The same as arrays.

    Raises
    ------
    Nothing: the input is not checked here (traceable).
    """
    if isinstance(sensors, SensorArrays):
        return sensors

    def pair(x):
        if x is None:
            return jnp.float64(0.0), jnp.float64(1.0)
        x = jnp.asarray(x, dtype=jnp.float64)
        return jnp.ones_like(x), x

    return SensorArrays(*pair(sensors.observer_gain), *pair(sensors.derivative_corner), *pair(sensors.velocity_corner))


class MisoLoop(NamedTuple):
    """Closed-loop polynomials of the MISO loop (module docstring), each (MISO_LENGTH,).

    Parameters
    ----------
    chi : array (MISO_LENGTH,)
        The characteristic polynomial χ.
    u_nq, u_ntheta, u_tau, q_tau : array (MISO_LENGTH,)
        The numerators of u/n_q, u/n_θ, u/τ_ext and q/τ_ext over χ.

    Raises
    ------
    Nothing.
    """

    chi: Array  # characteristic polynomial χ
    u_nq: Array  # numerator of u/n_q
    u_ntheta: Array  # numerator of u/n_θ
    u_tau: Array  # numerator of u/τ_ext
    q_tau: Array  # numerator of q/τ_ext


def _filter(on: Array, corner: Array) -> tuple[Array, Array]:
    """``(n, d)`` of ω s/(s + ω) (on = 1) or exactly s = s/1 (on = 0), length 2."""
    return jnp.where(on > 0, poly.stack(0.0, corner), poly.stack(0.0, 1.0)), jnp.where(
        on > 0, poly.stack(corner, 1.0), poly.stack(1.0, 0.0)
    )


def _switches(variant, c: Controller):
    """(K_q', D_q', K_m, g, massive) of the unified law (module docstring); massive: ESπ2/4."""
    v = jnp.asarray(variant)
    is0 = v == 0
    series = (v == 1) | (v == 2)
    massive = (v == 2) | (v == 4)
    mass = jnp.where(massive, c.m, 0.0)
    Km = jnp.where(is0, 0.0, c.Km)
    Kq_direct = jnp.where(series, 0.0, c.Kq)
    Dq_direct = jnp.where(is0, c.Dq, 0.0)
    g = jnp.where(is0, poly.stack(1.0, 0.0, 0.0), poly.stack(Km + jnp.where(series, c.Kq, 0.0), c.Dq, mass))
    return Kq_direct, Dq_direct, Km, g, massive


def miso_loop(variant, c: Controller, plant: Plant = Plant(), sensors: Sensors | SensorArrays = Sensors()) -> MisoLoop:
    """The MISO closed loop of ESπ``variant`` as polynomials (module docstring).

    Parameters
    ----------
    variant : int or traced int
        The ESπ variant 0..4.
    c : Controller
        The physical parameters.
    plant : Plant
        The plant (default: the thesis's).
    sensors : Sensors or SensorArrays
        The sensor set (default: a torque sensor, ideal derivatives).

    Returns
    -------
    MisoLoop
        The polynomials.

    Raises
    ------
    Nothing: the input is not checked here (traceable).
    """
    return _miso_loop(variant, c, plant, sensor_arrays(sensors))


def _miso_law(variant, c: Controller, plant: Plant, sensors: SensorArrays) -> tuple[Array, Array, Array, Array]:
    """``(r_q, r_θ, c, d)`` of the cleared law ``u = (r_q q_n + r_θ θ_n + c τ_meas) / d`` (module docstring)."""
    M, B, K = (jnp.asarray(x, dtype=jnp.float64) for x in plant[:3])  # the law's model: no dampers
    c = Controller(*(jnp.asarray(x, dtype=jnp.float64) for x in c))
    Kq_d, Dq_d, Km, g, massive = _switches(variant, c)
    v_n, v_d = _filter(sensors.velocity_filter, sensors.velocity_corner)
    f_n, f_d = _filter(sensors.jerk_filter, sensors.derivative_corner)
    s1 = poly.stack(0.0, 1.0)
    L = poly.mul(v_d, f_d)
    ops = {  # each operator times L, as a polynomial
        "1": L,
        "V": poly.mul(v_n, f_d),
        "F": poly.mul(f_n, v_d),
        "s": poly.mul(s1, L),
        "s2": poly.mul_all(s1, s1, L),
    }

    # a linear form in (q_n, θ_n, q_m, τ̂) is a (4, _FORM) array of polynomial coefficients
    def term(var: int, op: str, k) -> Array:
        return jnp.zeros((4, _FORM)).at[var].set(poly.pad(jnp.asarray(k) * ops[op], _FORM))

    QN, TH, QM, TAU = range(4)
    qdd = term(TH, "1", K / M) + term(QN, "1", -K / M) + term(TAU, "1", 1.0 / M)  # (3.14)
    qddd = term(TH, "V", K / M) + term(QN, "V", -K / M) + term(TAU, "F", 1.0 / M)  # (3.15)
    u1 = term(QN, "1", -Kq_d - Km) + term(QN, "V", -Dq_d) + term(QM, "1", Km)
    du1 = term(QN, "V", -Kq_d - Km) - Dq_d * qdd + term(QM, "s", Km)
    # q̈_m: from the state with a virtual mass; without one (ESπ1/3) the implementation
    # differentiates D_q q̇_m = K_m q_n - g(0) q_m, so q̈_m = (K_m V q_n - g(0) q̇_m)/D_q
    qm_dd = jnp.where(massive, term(QM, "s2", 1.0), term(QN, "V", Km / c.Dq) + term(QM, "s", -g[0] / c.Dq))
    ddu1 = (-Kq_d - Km) * qdd - Dq_d * qddd + Km * qm_dd
    a = u1 - c.Deta * term(TH, "V", 1.0) + (c.Deta / K) * du1 + (B / K) * ddu1  # = L u
    a_q, a_th, a_m, a_tau = a

    # eliminate q_m (g q_m = K_m q_n), then τ̂ (sensor or observer)
    p_q = poly.add(poly.mul(a_q, g), Km * a_m)
    p_th = poly.mul(a_th, g)
    p_tau = poly.mul(a_tau, g)
    # observer: o τ̂ = o_q q_n + o_θ θ_n; a torque sensor is o = 1, o_q = o_θ = 0 and τ̂ = τ_ext
    obs = sensors.observer > 0
    KO = sensors.observer_gain
    o = jnp.where(obs, poly.mul(poly.stack(KO, 1.0), v_d), poly.stack(1.0, 0.0, 0.0))
    o_q = jnp.where(obs, KO * poly.add(M * poly.mul(s1, v_n), K * v_d), 0.0)
    o_th = jnp.where(obs, -KO * K * v_d, 0.0)
    r_q = poly.add(poly.mul(o, p_q), poly.mul(p_tau, o_q))
    r_th = poly.add(poly.mul(o, p_th), poly.mul(p_tau, o_th))
    c_tau = jnp.where(obs, 0.0, p_tau)
    return r_q, r_th, c_tau, poly.mul_all(L, g, o)


@strong_jit  # eager callers compile once; inside jit it is inlined (variant and sensors may be traced)
def _miso_loop(variant, c: Controller, plant: Plant, sensors: SensorArrays) -> MisoLoop:
    r_q, r_th, c_tau, d = _miso_law(variant, c, plant, sensors)
    plant = Plant(*(jnp.asarray(x, dtype=jnp.float64) for x in plant))
    M, K, dK, dq = plant.M, plant.K, plant.dK, plant.dq
    d_G, n_Gd = plant_polys(plant)
    link = poly.stack(K, 0.0, M)  # M s² + K (damped: + (dq + dK) s, added below)
    s1 = poly.stack(0.0, 1.0)
    Ln = MISO_LENGTH
    # the plant's k = K + dK s and M s² + dq s + k; the damper terms are exact zeros when undamped
    chi = poly.add(
        poly.mul(d_G, d),
        -K * r_q,
        -poly.mul(link, r_th),
        -dK * poly.mul(s1, r_q),
        -(dq + dK) * poly.mul(s1, r_th),
        length=Ln,
    )
    return MisoLoop(
        chi=chi,
        u_nq=poly.mul(d_G, r_q, length=Ln),
        u_ntheta=poly.mul(d_G, r_th, length=Ln),
        u_tau=poly.add(poly.mul(r_q, n_Gd), K * r_th, poly.mul(d_G, c_tau), dK * poly.mul(s1, r_th), length=Ln),
        q_tau=poly.add(poly.mul(n_Gd, d), -r_th, K * c_tau, dK * poly.mul(s1, c_tau), length=Ln),
    )


def miso_transfer_functions(
    variant, c: Controller, plant: Plant = Plant(), ref: Reference = Reference(), sensors: Sensors = Sensors()
) -> dict[str, Rational]:
    """MISO closed-loop functions as `Rational`s of length MISO_LENGTH.

    Keys: ``u_nq``, ``u_ntheta``, ``D`` (u/τ_ext), ``Z`` (τ_ext/(s q)) and
    ``Z_over_ZV`` = χ / (q_tau (M s² + D_V s + K_V)), the factor s cancelled by hand.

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
    sensors : Sensors or SensorArrays
        The sensor set (default: a torque sensor, ideal derivatives).

    Returns
    -------
    dict of str to Rational
        The functions by name.

    Raises
    ------
    Nothing: the input is not checked here (traceable).
    """
    return _miso_transfer_functions(variant, c, plant, ref, sensor_arrays(sensors))


@strong_jit
def _miso_transfer_functions(variant, c, plant, ref, sensors: SensorArrays) -> dict[str, Rational]:
    lp = _miso_loop(variant, c, plant, sensors)
    s1 = poly.pad(poly.stack(0.0, 1.0), MISO_LENGTH)
    return {
        "u_nq": Rational(lp.u_nq, lp.chi),
        "u_ntheta": Rational(lp.u_ntheta, lp.chi),
        "D": Rational(lp.u_tau, lp.chi),
        "Z": Rational(lp.chi, poly.mul(s1, lp.q_tau, length=MISO_LENGTH)),
        "Z_over_ZV": miso_z_over_zv(lp, plant, ref),
    }


def miso_z_over_zv(lp: MisoLoop, plant: Plant, ref: Reference) -> Rational:
    """``Z/Z_V = χ / (q_tau (M s² + D_V s + K_V))``, the factor s cancelled by hand."""
    refp = reference_polys(Plant(*(jnp.asarray(x, dtype=jnp.float64) for x in plant)), ref)
    return Rational(lp.chi, poly.mul(lp.q_tau, refp, length=MISO_LENGTH))


def miso_objective_row(
    variant, c: Controller, plant: Plant = Plant(), weight: Weight = Weight(), sensors: Sensors = Sensors()
) -> Rational:
    """The MISO objective row ``[w_N u/n_q, w_N u/n_θ, u/τ_ext]`` over one denominator χ (s+ω_c)³.

    ``num`` (3, MISO_LENGTH), ``den`` (MISO_LENGTH,): ``σ̄² = Σ_i |num_i|² / |den|²``.
    Both sensor channels carry the thesis weight w_N (3.32).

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
    sensors : Sensors or SensorArrays
        The sensor set (default: a torque sensor, ideal derivatives).

    Returns
    -------
    Rational
        The row.

    Raises
    ------
    Nothing: the input is not checked here (traceable).
    """
    return _miso_objective_row(variant, c, plant, weight, sensor_arrays(sensors))


@strong_jit
def _miso_objective_row(variant, c, plant, weight, sensors: SensorArrays) -> Rational:
    return miso_row(_miso_loop(variant, c, plant, sensors), weight)


def miso_row(lp: MisoLoop, weight: Weight, length: int = MISO_LENGTH) -> Rational:
    """`miso_objective_row` of an already built MISO loop (or the sampled loop's, of ``length``)."""
    cube = weight_den(weight)
    Ln = length
    num = jnp.stack(
        [
            weight.KN * poly.fit(lp.u_nq, Ln),
            weight.KN * poly.fit(lp.u_ntheta, Ln),
            poly.mul(lp.u_tau, cube, length=Ln),
        ]
    )
    return Rational(num, poly.mul(lp.chi, cube, length=Ln))


def miso_controller(
    variant, c: Controller, plant: Plant = Plant(), sensors: Sensors | SensorArrays = Sensors()
) -> dict[str, Rational]:
    """The implemented controller's rows ``u = C_q q_n + C_θ θ_n + C_τ τ_meas`` as `Rational`s (MISO_LENGTH).

    Keys ``u_qn``, ``u_thetan``, ``u_tau`` over one denominator d (module docstring); with a
    momentum observer ``C_τ = 0`` (τ is estimated from q_n and θ_n).

    Parameters
    ----------
    variant : int or traced int
        The ESπ variant 0..4.
    c : Controller
        The physical parameters.
    plant : Plant
        The plant (default: the thesis's).
    sensors : Sensors or SensorArrays
        The sensor set (default: a torque sensor, ideal derivatives).

    Returns
    -------
    dict of str to Rational
        ``u_qn``, ``u_thetan``, ``u_tau``.

    Raises
    ------
    Nothing: the input is not checked here (traceable).
    """
    return _miso_controller(variant, c, plant, sensor_arrays(sensors))


@strong_jit
def _miso_controller(variant, c, plant, sensors: SensorArrays) -> dict[str, Rational]:
    r_q, r_th, c_tau, d = _miso_law(variant, c, plant, sensors)
    Ln = MISO_LENGTH
    den = poly.fit(d, Ln)
    return {key: Rational(poly.fit(n, Ln), den) for key, n in (("u_qn", r_q), ("u_thetan", r_th), ("u_tau", c_tau))}
