"""Sensitivity of a certified optimum to the problem's data, by implicit differentiation.

At a certified optimum the objective J = max_ω g(ω, z, p), g = |[w_N N, D](jω)|, peaks
either at ω → ∞ (the exact limit, smooth in z and p) or at one finite ω*, a stationary
point of g in ω. There the envelope theorem gives the derivatives of J at fixed ω*,
``∂J/∂x = ∂g/∂x (ω*)``, and the second ones with the peak's move,
``∇²J = g_xx - g_xu g_uu⁻¹ g_ux`` (u = log ω). Two peaks of (nearly) the same height
make J non-differentiable: refused, with the frequencies. With active grid constraints
at fixed frequencies ω_i, the KKT system

    ∇_z log J + Σ λ_i ∇_z r_i(z, p) = 0,   r_i(z, p) = |20 log10|Z/Z_V|(ω_i)| - band = 0

(one row per active grid constraint; with as many active constraints as
parameters the optimum is a vertex) is differentiated in p:
[[H, Aᵀ], [A, 0]] [dz/dp; dλ/dp] = -[∂²L/∂z∂p; ∂r/∂p], A = ∂r/∂z, H = ∇²_zz L.
Then ``d log J*/dp = ∂ log J/∂p + ∂ log J/∂z · dz/dp``. The check is exact
re-optimisation (`reoptimised`, `_reoptimise.py`) of perturbed problems.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from .._aot import kernel
from .._errors import InputError
from ..model import Plant, Reference, Weight, check_positive, objective_row, poly
from ..response import THESIS_GRID, peak_gain, stationary_points
from ._exact import impedance_db
from ._polish import active_grid_points
from ._problem import Problem, active_mask, controller_from_z

#: the problem data the sensitivity is taken in (log-parameter derivatives: elasticities)
SENSITIVITY_PARAMS = ("M", "B", "K", "Kv", "band", "KN", "wc")
#: the default problem in those parameters (the `Plant`, `Reference` and `Weight` defaults, band 6 dB)
SENSITIVITY_BASE = {
    "M": Plant().M,
    "B": Plant().B,
    "K": Plant().K,
    "Kv": Reference().Kv,
    "band": 6.0,
    "KN": Weight().KN,
    "wc": Weight().wc,
}
#: two peaks of the objective closer than this (relative) are both active: J is not smooth there
PEAK_TIE_RTOL = 1e-6


def checked_data(name: str, p: dict | None, base: dict | None = None) -> dict:
    """``base`` (default `SENSITIVITY_BASE`) updated by ``p``; an unknown key or a value that is not a
    positive finite number is an `InputError` naming ``name`` and the key."""
    p = {} if p is None else p
    if not isinstance(p, dict):
        raise InputError(f"{name} must be a dict of {', '.join(SENSITIVITY_PARAMS)}, got {p!r}")
    unknown = sorted(set(p) - set(SENSITIVITY_PARAMS), key=str)
    if unknown:
        raise InputError(f"{name}: unknown key {unknown[0]!r} (known: {', '.join(SENSITIVITY_PARAMS)})")
    for k, v in p.items():
        check_positive(f"{name}[{k!r}]", v, scalar=True)
    return (SENSITIVITY_BASE if base is None else base) | {k: float(v) for k, v in p.items()}


def sensitivity_problem(variant: int, p: dict) -> Problem:
    """The thesis-set problem of ESπ``variant`` with the data ``p`` (keys `SENSITIVITY_PARAMS`)."""
    return Problem(
        jnp.asarray(variant, dtype=jnp.int64),
        Plant(p["M"], p["B"], p["K"]),
        Reference(p["Kv"], Reference().zeta),
        Weight(p["KN"], p["wc"]),
        p["band"],
    )


@kernel(static_argnums=(0, 1))  # one program for the host's questions: run eagerly they were ~100 small compiles
def _grid_state(variant: int, free: bool, z0, lp0):
    """At ``z0`` and log p0: the `active_grid_points` of the problem, grid indices and active mask (dim,),
    the grid values ``r_k = 20 log10|Z/Z_V|(ω_k)`` on `THESIS_GRID` (len(THESIS_GRID),), and the
    objective's peaks: the global one (value, frequency; inf: the limit), the limit at ω → ∞, and
    the interior local maxima (frequencies, values, valid)."""
    prob = _problem_at(variant, lp0)
    _, idx, _, active = active_grid_points(prob, z0, free)
    c = controller_from_z(prob, z0, free)
    row = objective_row(prob.variant, c, prob.plant, prob.weight)
    pk = peak_gain(row.num, row.den)
    lim = jnp.sqrt(jnp.sum(jax.vmap(lambda n: poly.limit_at_infinity(n, row.den))(row.num) ** 2))
    st = stationary_points(row.num, row.den)
    maxima = st.valid & (st.curvature < 0)
    r = impedance_db(prob, c, jnp.asarray(THESIS_GRID))
    return idx, active, r, pk.value, pk.frequency, lim, st.frequency, st.value, maxima


def _problem_at(variant: int, lp: jax.Array) -> Problem:
    return sensitivity_problem(variant, dict(zip(SENSITIVITY_PARAMS, jnp.exp(lp), strict=True)))


def _log_j(variant: int, free: bool, z: jax.Array, lp: jax.Array) -> jax.Array:
    """``log J`` at the certified peak location ω → ∞ (exact limit), as a function of z and log p."""
    prob = _problem_at(variant, lp)
    row = objective_row(prob.variant, controller_from_z(prob, z, free), prob.plant, prob.weight)
    lim = jax.vmap(lambda n: poly.limit_at_infinity(n, row.den))(row.num)
    return 0.5 * jnp.log(jnp.sum(lim**2))


def _log_g(variant: int, free: bool, z: jax.Array, lp: jax.Array, u: jax.Array) -> jax.Array:
    """``log |[w_N N, D](jω)|`` at ω = e^u, as a function of z, log p and u."""
    prob = _problem_at(variant, lp)
    row = objective_row(prob.variant, controller_from_z(prob, z, free), prob.plant, prob.weight)
    vals = poly.ratios(row.num, row.den, 1j * jnp.exp(u))
    return 0.5 * jnp.log(jnp.sum(jnp.abs(vals) ** 2))


def _constraints(
    variant: int, free: bool, z: jax.Array, lp: jax.Array, w_act: jax.Array, signs: jax.Array
) -> jax.Array:
    """The active constraints ``r_i(z, p) = |20 log10|Z/Z_V|(ω_i)| - band``."""
    prob = _problem_at(variant, lp)
    return signs * impedance_db(prob, controller_from_z(prob, z, free), w_act) - prob.band


@kernel(static_argnums=(0, 1, 2, 3))  # shared between processes: its trace alone takes about 2 s
def _kkt_solve(variant: int, free: bool, dims: tuple[int, ...], finite_peak: bool, z0, lp0, w_act, signs, u_peak):
    """``(d log J*/dp, dz/dp, λ)`` of the KKT system (module docstring), derivatives in x = (y, log p) at once.

    ``finite_peak``: J peaks at ω* = e^``u_peak``; u joins x as the last variable and is eliminated
    by the envelope theorem (module docstring). Else the peak is the limit ω → ∞."""
    d = len(dims)
    idx = jnp.asarray(dims)
    x0 = jnp.concatenate([z0[idx], lp0] + ([u_peak[None]] if finite_peak else []))
    full_z = lambda y: z0.at[idx].set(y)  # noqa: E731
    n = d + lp0.size  # x without u

    def f(x):  # (1 + m,): log J and the active constraints
        z, lp = full_z(x[:d]), x[d:n]
        log_j = _log_g(variant, free, z, lp, x[n]) if finite_peak else _log_j(variant, free, z, lp)
        return jnp.concatenate([log_j[None], _constraints(variant, free, z, lp, w_act, signs)])

    # one forward-over-reverse pass gives the first derivatives (its primal) and every Hessian (its
    # tangents): a trace of f's derivatives once, where grad, jacfwd and hessian of L traced them thrice
    basis = jnp.eye(x0.size)
    jac, second = jax.vmap(lambda t: jax.jvp(jax.jacrev(f), (x0,), (t,)), out_axes=(None, 2))(basis)
    if finite_peak:  # the envelope: ∂J/∂x at fixed ω*, ∇²J = g_xx - g_xu g_uu⁻¹ g_ux; r does not see u
        g2 = second[0]
        envelope = g2[:n, :n] - jnp.outer(g2[:n, n], g2[n, :n]) / g2[n, n]
        jac = jac[:, :n]
        second = jnp.concatenate([envelope[None], second[1:, :n, :n]])
    g_full, C_full = jac[0], jac[1:]  # (d + n_p,), (m, d + n_p)
    gJ, A, cp = g_full[:d], C_full[:, :d], C_full[:, d:]
    lam = -jnp.linalg.lstsq(A.T, gJ)[0]  # ∇J + Aᵀλ = 0
    H_full = second[0] + jnp.einsum("i,ijk->jk", lam, second[1:])  # ∇²L, L = log J + λ·r
    H, Lzp = H_full[:d, :d], H_full[:d, d:]
    m = A.shape[0]
    kkt = jnp.block([[H, A.T], [A, jnp.zeros((m, m))]])
    sol = jnp.linalg.solve(kkt, -jnp.concatenate([Lzp, cp], axis=0))
    dz = sol[:d]
    return g_full[d:] + gJ @ dz, dz, lam


def optimum_sensitivity(
    variant: int, z_opt: np.ndarray, base: dict | None = None, free: bool = False, sensors=None, plants=None
) -> dict[str, np.ndarray]:
    """Derivatives of the optimal value and parameters (module docstring).

    ``base`` changes the default problem (`SENSITIVITY_BASE`; keys `SENSITIVITY_PARAMS`, an unknown
    one is an `InputError`). The objective's peak is located first: at ω → ∞ or at one finite ω*
    (the envelope term); two peaks within `PEAK_TIE_RTOL` of each other are an `InputError` that
    names them (J is not differentiable there).

    Returns ``dlogJ`` (n_p,), ``dz`` (d, n_p) with d the active dimension, the multipliers
    ``lambda``, the ``active_frequencies`` and the ``peak_frequency`` (inf: the limit), for p in
    `SENSITIVITY_PARAMS`. A negative multiplier (the active set is wrong) is an `InputError`.

    The nominal SISO problem (3.19) only, in the thesis or the free set: the MISO loop (``sensors``)
    and plant sets (``plants``) are refused with the way to pose them, a design problem
    (`espijax.design_sensitivity`: its KKT method has the epigraph of every plant's peaks; the
    MISO free-set problem is ``experiments/problems/thesis_miso_espi2.toml``).

    Parameters
    ----------
    variant : int
        The ESπ variant 1..4 (nominal SISO problem).
    z_opt : numpy.ndarray (2,) or (5,)
        The certified optimum's log-parameters (thesis set, or the free set with ``free``).
    base : dict or None
        Changes of the default problem (None: the thesis's).
    free : bool
        ``z_opt`` is of the free set Kq, Km, Dq, Deta, m (default False: the thesis set).
    sensors, plants : None
        Refused where given (above).

    Returns
    -------
    dict of str to numpy.ndarray
        ``dlogJ``, ``dz``, ``lambda``, ``active_frequencies``, ``peak_frequency``: d log J*/d log p and
        d z*/d log p for p in `SENSITIVITY_PARAMS`.

    Raises
    ------
    InputError
        An unknown key or bad value in ``base``; tied peaks (J not differentiable); a negative multiplier;
        ``sensors`` or ``plants`` given.
    """
    _refuse_unsupported(sensors, plants)
    base = checked_data("base", base)
    mask = np.asarray(active_mask(np.int64(variant), free))
    if np.shape(z_opt) != mask.shape:
        raise InputError(
            f"z_opt must have shape {mask.shape} ({'free' if free else 'thesis'} set), got {np.shape(z_opt)}"
        )
    dims = tuple(int(i) for i in np.flatnonzero(mask))
    z0 = jnp.asarray(z_opt)
    lp0 = jnp.log(jnp.asarray([base[k] for k in SENSITIVITY_PARAMS]))
    idx, is_active, r0, peak, w_peak, lim, w_st, v_st, maxima = (
        np.asarray(a) for a in _grid_state(variant, free, z0, lp0)
    )
    w_peak = _the_peak(float(peak), float(w_peak), float(lim), w_st[maxima], v_st[maxima])
    active = np.sort(idx[is_active][: len(dims)])  # at most one active grid constraint per free dimension
    w_act = THESIS_GRID[active]
    signs = np.sign(r0[active])
    finite = bool(np.isfinite(w_peak))
    u_peak = np.float64(np.log(w_peak) if finite else 0.0)
    dlogJ, dz, lam = _kkt_solve(variant, free, dims, finite, z0, lp0, w_act, signs, u_peak)
    lam = np.asarray(lam)
    if lam.size and lam.min() < -1e-8 * max(1.0, float(np.abs(lam).max())):
        at = ", ".join(f"{w:g}" for w in w_act)
        raise InputError(
            f"z_opt: a negative multiplier {lam.min():.3g} of the grid constraints at {at} rad/s: "
            "the active set is wrong"
        )
    return {
        "dlogJ": np.asarray(dlogJ),
        "dz": np.asarray(dz),
        "lambda": np.asarray(lam),
        "active_frequencies": np.asarray(w_act),
        "peak_frequency": w_peak,
    }


def _refuse_unsupported(sensors, plants) -> None:
    """`InputError` for the problems the thesis pipeline's sensitivity does not differentiate, and how to pose them."""
    if sensors is not None:
        raise InputError(
            "sensors: the sensitivity of the MISO loop is a design problem's (espijax.design_sensitivity of "
            "experiments/problems/thesis_miso_espi2.toml, the MISO free-set problem); here the SISO loop (3.19) only"
        )
    if plants is not None:
        raise InputError(
            "plants: a plant set's optimum minimises a smoothed worst case here (ROBUST_TAU), not differentiable as "
            "the worst case; pose it as a design problem with [[plant_set]] (espijax.design_sensitivity: every "
            "plant's peaks in the epigraph)"
        )


def _the_peak(peak: float, w_peak: float, lim: float, w_max: np.ndarray, v_max: np.ndarray) -> float:
    """The one active peak's frequency (inf: the limit ω → ∞), or `InputError` where several peaks
    of the objective are within `PEAK_TIE_RTOL` of the maximum (J is not smooth there)."""
    if not (np.isfinite(peak) and peak > 0):
        raise InputError(f"z_opt: the objective is {peak!r} there (no finite peak to differentiate)")
    top = peak * (1 - PEAK_TIE_RTOL)
    tied = [float(w) for w, v in zip(w_max, v_max, strict=True) if v >= top]
    if lim >= top:
        tied.append(math.inf)
    tied = sorted({round(w, 6) if math.isfinite(w) else w for w in tied})
    if len(tied) > 1:
        at = ", ".join("∞" if math.isinf(w) else f"{w:.6g}" for w in tied)
        raise InputError(
            f"z_opt: the objective has {len(tied)} active peaks (ω = {at} rad/s, within {PEAK_TIE_RTOL:g}); "
            "the optimal value is not differentiable there (an epigraph form is not implemented)"
        )
    return tied[0] if tied else w_peak
