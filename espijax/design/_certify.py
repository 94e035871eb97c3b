"""A design problem's exact certificate: every goal's figure at a point, by the exact machinery only.

Routh–Hurwitz on the full characteristic polynomial, the exact peak search (`espijax.hinf_norm`,
`espijax.peak_gain`) for every peak and for the continuous band, exact evaluation (`espijax.freqresp`)
on the band's grid, the roots of χ for the pole goals and the crossover polynomials for the margins.
``certified = stable & every hard goal met & every parameter in its bounds & the objective finite``.
One compiled program per problem (`certify_design`), and one per (problem, batch size) for many points
(`certify_design_batch`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from .._errors import InputError
from ..model import Rational, poly
from ..response import Peak, freqresp, guarded_peak, is_hurwitz, peak_gain
from ._goals import Band, DecayRate, GainMargin, PeakGain, PhaseMargin, PoleDamping, peak_goal
from ._loop import DesignLoop, PlantPolynomials, interconnect
from ._problem import DesignProblem, _named, band_ratio, goal_row
from ._programs import problem_program

Array = jax.Array

__all__ = ["DesignCertificate", "certify_design", "certify_design_batch"]


class DesignCertificate(dict):
    """Exact figures of one point (a dict): ``stable``, ``objective`` (largest soft peak),
    ``goals`` (name → {value, bound, met[, frequency]}), ``certified``, ``values`` (θ),
    ``outside_bounds`` (names of parameters outside their `Param.bounds`: never certified).

    Parameters
    ----------
    mapping : dict
        The figures, as a dict's constructor takes them.

    Raises
    ------
    Nothing.
    """


def _raw_figures(problem: DesignProblem, theta: Array) -> dict:
    """Every exact figure's arrays at θ (params order) on every plant (leading axis P), traced: one
    compiled program per problem."""
    named = _named(problem, theta)

    def one(pp):
        loop = interconnect(pp, problem.controller, named, problem.structure)
        out = {"chi": loop.chi, "hurwitz": is_hurwitz(loop.chi)}
        searches, roots = [], None  # (where, num, den, lo, hi, guarded): every peak search, run as one loop below
        for g in problem.goals:
            pk = peak_goal(g)
            if pk is not None:
                row = goal_row(problem, loop, pk)
                searches.append(((g.name,), row.num, row.den, 0.0, jnp.inf, True))
            elif isinstance(g, Band):
                ratio = band_ratio(problem, loop, g)
                out[g.name] = {"grid": freqresp(ratio, jnp.asarray(g.grid))}
                if g.interval is not None:
                    searches.append(((g.name, "up"), ratio.num, ratio.den, *g.interval, False))
                    searches.append(((g.name, "down"), ratio.den, ratio.num, *g.interval, False))
            elif isinstance(g, DecayRate | PoleDamping):
                roots = poly.roots(loop.chi) if roots is None else roots  # once, for every pole goal
                out[g.name] = roots
            elif isinstance(g, GainMargin | PhaseMargin):
                out[g.name] = _crossovers(problem, loop, isinstance(g, GainMargin))
            else:
                raise InputError(f"design: unknown goal {g!r}")
        for ((name, *part), *_), peak in zip(searches, _peaks(searches), strict=True):
            if part:
                out[name][part[0]] = peak.value
            else:
                out[name] = peak
        return out

    return jax.vmap(one)(PlantPolynomials(*(jnp.asarray(x) for x in problem.plant_polynomials)))


def _peaks(searches: list) -> list:
    """Every search ``(where, num, den, lo, hi, guarded)``'s peak on [lo, hi] (`peak_gain`; guarded: `hinf_norm`'s
    stability and properness guard), the searches padded to one shape (zero rows and exact zero
    coefficients) and run as one ``lax.map``: one copy of the peak search in the compiled program, whose
    compile is most of a problem's cold start (measured on a motor PID problem with four searches: 4.9 s
    cold against 9.5 s for one copy per search; the figures are bit for bit those of separate searches)."""
    if not searches:
        return []
    rows = lambda p: p[None, :] if p.ndim == 1 else p  # noqa: E731
    R = max(rows(s[1]).shape[0] for s in searches)
    L = max(max(s[1].shape[-1], s[2].shape[-1]) for s in searches)
    nums = jnp.stack([poly.pad(jnp.concatenate([rows(s[1]), jnp.zeros((R - rows(s[1]).shape[0], s[1].shape[-1]))]), L)
                      for s in searches])  # fmt: skip
    dens = jnp.stack([poly.pad(s[2], L) for s in searches])
    bounds = jnp.array([[s[3], s[4]] for s in searches], dtype=jnp.float64)
    found = jax.lax.map(lambda a: peak_gain(a[0], a[1], a[2][0], a[2][1]), (nums, dens, bounds))
    out = []
    for i, s in enumerate(searches):
        pk = Peak(found.value[i], found.frequency[i])
        out.append(guarded_peak(nums[i], dens[i], pk) if s[5] else pk)
    return out


def _crossovers(problem: DesignProblem, loop: DesignLoop, phase: bool) -> dict:
    """The loop gain at the actuator ``L = N_L/D_L`` (``N_L = -num(u/d_u)``, ``D_L = num(u_plant/d_u)``) at
    its phase crossovers (``Im N_L D_L* = 0``) or gain crossovers (``|N_L|² = |D_L|²``): the positive
    real roots x = ω² of that polynomial (`poly.roots`), their ω and L(jω)."""
    n_l = -loop.channel(problem.structure, "d_u", "u").num
    d_l = loop.channel(problem.structure, "d_u", "u_plant").num
    en, on = poly.even_odd_parts(n_l)
    ed, od = poly.even_odd_parts(d_l)
    h = en.shape[-1]
    x = poly.pad(jnp.array([0.0, 1.0]), 2 * h)
    if phase:  # Im(N D*) = ω (O_N E_D - E_N O_D)
        p = poly.add(poly.mul(on, ed, 2 * h), -poly.mul(en, od, 2 * h))
    else:  # |N|² - |D|² = E_N² + x O_N² - E_D² - x O_D²
        sq = lambda e, o: poly.add(poly.mul(e, e, 2 * h), poly.mul(x, poly.mul(o, o, 2 * h), 2 * h))  # noqa: E731
        p = poly.add(sq(en, on), -sq(ed, od))
    r, valid = poly.roots(p)
    real = valid & (r.real > 0) & (jnp.abs(r.imag) <= 1e-9 * jnp.abs(r))
    w = jnp.sqrt(jnp.where(real, r.real, 1.0))
    return {"omega": w, "ok": real, "L": freqresp(Rational(n_l, d_l), w)}


def _margin_figure(goal, raw: dict) -> dict:
    ok = np.asarray(raw["ok"]).reshape(-1)
    L = np.asarray(raw["L"]).reshape(-1)[ok]
    w = np.asarray(raw["omega"]).reshape(-1)[ok]
    if isinstance(goal, GainMargin):
        neg = L.real < 0
        values = -20 * np.log10(np.abs(L[neg])) if neg.any() else np.array([np.inf])
        where = w[neg] if neg.any() else np.array([np.nan])
        bound = goal.min_db
    else:
        # the angle from -1 to L(jω_c) on the unit circle, either way round: 180° - |∠L|, ∠L in (-180°, 180°]
        values = 180.0 - np.abs(np.degrees(np.angle(L))) if L.size else np.array([np.inf])
        where = w if L.size else np.array([np.nan])
        bound = goal.min_deg
    k = int(np.argmin(values))
    at = float(where[k]) if np.isfinite(where[k]) else None  # None: no crossover (the margin is infinite)
    return {"value": float(values[k]), "frequency": at, "bound": bound, "met": bool(values[k] >= bound)}


def _peak_figure(goal: PeakGain, pk) -> dict:
    values = np.asarray(pk.value).reshape(-1)
    worst = int(np.argmax(np.where(np.isnan(values), np.inf, values)))  # the worst plant (NaN: never better)
    value = float(values[worst])
    met = None if goal.bound is None else bool(value <= goal.bound)
    out = {"value": value, "frequency": float(np.asarray(pk.frequency).reshape(-1)[worst]), "bound": goal.bound}
    return out | {"met": met} | ({"per_plant": values.tolist()} if values.size > 1 else {})


def _band_figure(goal: Band, raw: dict) -> dict:
    r = 20 * np.log10(np.abs(np.asarray(raw["grid"])))  # (P, n)
    excess = float(np.max(np.maximum(r - goal.upper, goal.lower - r)))
    out = {"grid_excess_db": excess, "met": bool(excess <= 0)}
    if goal.interval is not None:
        up, down = float(np.max(raw["up"])), float(np.max(raw["down"]))
        cont = max(20 * np.log10(up) - goal.upper[0], goal.lower[0] + 20 * np.log10(down))
        out["interval_excess_db"] = float(cont)
        out["met"] = out["met"] and bool(cont <= 0)
    return out


def _pole_figure(goal, roots) -> dict:
    r, valid = roots
    p = np.asarray(r)[np.asarray(valid)]
    if isinstance(goal, DecayRate):
        value = float(-np.max(p.real)) if p.size else np.inf
        return {"value": value, "bound": goal.min_rate, "met": bool(value >= goal.min_rate)}
    cplx = p[np.abs(p.imag) > 0]
    value = float(np.min(-cplx.real / np.abs(cplx))) if cplx.size else 1.0
    return {"value": value, "bound": goal.min_zeta, "met": bool(value >= goal.min_zeta)}


def certify_design(problem: DesignProblem, values: Mapping[str, float] | Sequence[float]) -> DesignCertificate:
    """The exact figures of a point (module docstring): parameter values by name, or z.

    Returns a `DesignCertificate`; ``certified`` is True only where the loop is stable, every
    hard goal is met, every parameter lies in its bounds, and the objective is finite. One
    compiled program per problem computes every figure. `InputError` for unknown, missing or
    out-of-domain names and values.

    Parameters
    ----------
    problem : DesignProblem
        The problem.
    values : mapping of str to float, or sequence of float
        The tuned parameters by name, or z (their log or linear coordinates, in `DesignProblem.free`'s order).

    Returns
    -------
    DesignCertificate
        ``stable``, ``objective`` (the largest soft peak), ``goals`` (name -> value, bound, met[, frequency]),
        ``certified``, ``values``, ``outside_bounds``.

    Raises
    ------
    InputError
        Unknown, missing or out-of-domain names and values.
    """
    if isinstance(values, Mapping):
        theta = problem.theta(values)
    else:
        theta = {k: float(v) for k, v in problem.values(np.asarray(values, dtype=np.float64)).items()}
    fig = problem_program(problem, _raw_figures)
    return _certificate(problem, theta, fig(np.array([theta[p.name] for p in problem.params], dtype=np.float64)))


def certify_design_batch(problem: DesignProblem, z: np.ndarray) -> list[DesignCertificate]:
    """`certify_design` of every row of z (n, free): one compiled program per (problem, n), every
    point's figures in one call (the polish's and the local check's probes).

    Parameters
    ----------
    problem : DesignProblem
        The problem.
    z : numpy.ndarray (n, free)
        Decision vectors (log or linear coordinates, in `DesignProblem.free`'s order).

    Returns
    -------
    list of DesignCertificate
        One certificate per row, as `certify_design` gives it.

    Raises
    ------
    InputError
        A z whose parameters are out of their domain.
    """
    z = np.asarray(z, dtype=np.float64)
    thetas = [{k: float(v) for k, v in problem.values(zi).items()} for zi in z]
    vec = np.array([[t[p.name] for p in problem.params] for t in thetas], dtype=np.float64)
    raw = problem_program(problem, _raw_figures_batch)(vec)
    raw = jax.tree.map(np.asarray, raw)
    return [_certificate(problem, t, jax.tree.map(lambda x, i=i: x[i], raw)) for i, t in enumerate(thetas)]


def _raw_figures_batch(problem: DesignProblem, thetas: Array) -> dict:
    """`_raw_figures` of every row of ``thetas`` (n, params)."""
    return jax.vmap(lambda t: _raw_figures(problem, t))(thetas)


def _certificate(problem: DesignProblem, theta: dict, raw: dict) -> DesignCertificate:
    """The certificate of one point from its raw exact figures (`_raw_figures`)."""
    chi = np.asarray(raw["chi"])
    # a leading coefficient of 0 is an ill-posed loop (1 + D_K D_yu = 0): never certified
    top = chi[..., problem.structure.order]  # deg χ's bound (below the arrays' end with an improper block)
    stable = bool(np.all(raw["hurwitz"])) and bool(np.all(np.isfinite(chi))) and bool(np.all(top != 0))
    outside = [p.name for p in problem.params if not p.within(theta[p.name])]
    goals, objective, hard_ok = {}, 0.0, not outside
    for g in problem.goals:
        pk = peak_goal(g)
        if pk is not None:
            fig = _peak_figure(pk, raw[g.name])
            if isinstance(g, PeakGain) and not g.hard:
                objective = max(objective, fig["value"])
        elif isinstance(g, Band):
            fig = _band_figure(g, raw[g.name])
        elif isinstance(g, GainMargin | PhaseMargin):
            fig = _margin_figure(g, raw[g.name])
        else:
            fig = _pole_figure(g, raw[g.name])
        goals[g.name] = fig
        hard_ok &= fig["met"] is not False
    if not stable:
        objective = np.inf
    cert = DesignCertificate(
        stable=stable,
        objective=float(objective),
        goals=goals,
        certified=bool(stable and hard_ok and np.isfinite(objective)),
        values=theta,
        outside_bounds=outside,
    )
    # each band's signed excess at every (plant, grid point), upper then lower side [dB]: what the
    # active-set polish linearises (an attribute, not a figure: never written to a result)
    cert.band_excesses = np.concatenate([_band_excesses(g, raw[g.name]) for g in problem.goals
                                         if isinstance(g, Band)] or [np.zeros(0)])  # fmt: skip
    return cert


def _band_excesses(goal: Band, raw: dict) -> np.ndarray:
    r = 20 * np.log10(np.abs(np.asarray(raw["grid"])))  # (P, n)
    return np.concatenate([(r - goal.upper).reshape(-1), (goal.lower - r).reshape(-1)])
