"""A design problem (plant, controller of blocks, parameters, goals) and its exact certificate.

The decision vector z holds the free parameters, ``θ = exp(z)`` for log-scaled ones and
``θ = z`` for linear ones; fixed parameters keep their value. The certificate of a point is
computed by the exact machinery only: Routh–Hurwitz on the full characteristic polynomial,
the exact peak search (`espijax.hinf_norm`, `espijax.peak_gain`) for every peak and for the
continuous band, exact evaluation (`espijax.freqresp`) on the band's grid, and the roots of χ
for the pole goals. ``certified = stable & every hard goal met & the objective finite``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from .._aot import outside_trace
from .._errors import InputError
from .._limits import MAX_PLANTS
from ..model import Rational, poly
from ..response import freqresp, hinf_norm, is_hurwitz, peak_gain
from ._blocks import Feedback, Param
from ._goals import (
    Band,
    ComplementaryPeak,
    DecayRate,
    GainMargin,
    PeakGain,
    PhaseMargin,
    PoleDamping,
    SensitivityPeak,
    peak_goal,
)
from ._loop import (
    DesignLoop,
    PlantPolynomials,
    check_channel,
    interconnect,
    loop_structure,
    plant_data,
)
from ._lti import LTI, as_lti

Array = jax.Array

__all__ = ["DesignCertificate", "DesignProblem", "certify_design", "certify_design_batch", "design_loop", "goal_row"]


@dataclass(frozen=True, eq=False)
class DesignProblem:
    """Plant, controller (a tuple of `Feedback`), parameters (`Param`, one per block parameter)
    and goals; ``actuator`` names the plant input the controller drives.

    ``plants``: further plants of the same signals (robust tuning): every goal is then evaluated on
    the plant and each of them, a soft goal by its worst case, a hard goal on every plant.

    Parameters
    ----------
    plant : LTI
        The plant with named inputs and outputs (`flexible_joint`, `state_space`, `as_lti`, ...).
    controller : tuple of Feedback
        The controller's blocks and the signals each reads.
    params : tuple of Param
        One per block parameter: its start box, scale, or fixed value.
    goals : tuple
        `PeakGain` (at least one soft: the objective), `Band`, `SensitivityPeak`, `ComplementaryPeak`,
        `GainMargin`, `PhaseMargin`, `DecayRate`, `PoleDamping`, each with a unique name.
    actuator : str
        The plant input the controller drives (default "u").
    plants : tuple of LTI
        Further plants of the same signals for robust tuning (default: none).

    Raises
    ------
    InputError
        A controller that is not a tuple of `Feedback`, more than `MAX_PLANTS` plants or one with other
        signals, parameter names that are not unique, declared but unused or used but undeclared, a goal's
        channel that the loop does not have, no soft `PeakGain`, goal names that are not unique.
    """

    plant: LTI
    controller: tuple[Feedback, ...]
    params: tuple[Param, ...]
    goals: tuple
    actuator: str = "u"
    plants: tuple = ()

    def __post_init__(self):
        object.__setattr__(self, "plant", as_lti(self.plant))
        object.__setattr__(self, "controller", tuple(self.controller))
        object.__setattr__(self, "params", tuple(self.params))
        object.__setattr__(self, "goals", tuple(self.goals))
        for f in self.controller:
            if not isinstance(f, Feedback):
                raise InputError(f"design: the controller is a tuple of Feedback(block, measure, reference), got {f!r}")
        plants = tuple(as_lti(p) for p in self.plants)
        if len(plants) + 1 > MAX_PLANTS:
            raise InputError(f"design: a plant set of at most {MAX_PLANTS} plants, got {len(plants) + 1}")
        for i, p in enumerate(plants):
            if (p.inputs, p.outputs) != (self.plant.inputs, self.plant.outputs):
                raise InputError(f"design: plants[{i}] must have the plant's inputs and outputs, in its order")
        object.__setattr__(self, "plants", plants)
        every = (self.plant, *plants)
        structure = loop_structure(self.plant, self.controller, self.actuator, max(p.order for p in every))
        object.__setattr__(self, "structure", structure)
        used = [x for f in self.controller for x in f.block.params]
        names = [p.name for p in self.params]
        if len(set(names)) != len(names):
            raise InputError(f"design: parameter names must be unique, got {', '.join(names)}")
        missing, unused = sorted(set(used) - set(names)), sorted(set(names) - set(used))
        if missing or unused:
            raise InputError(f"design: parameters {missing or unused} are {'not declared' if missing else 'not used'}")
        for g in self.goals:
            pk = peak_goal(g)
            for inp, sig in pk.channels if pk else (g.channel,) if isinstance(g, Band) else ():
                check_channel(structure, inp, sig)
        if not any(isinstance(g, PeakGain) and not g.hard for g in self.goals):
            raise InputError("design: at least one soft PeakGain goal (the objective) is needed")
        if len({g.name for g in self.goals}) != len(self.goals):
            raise InputError("design: goal names must be unique (give each goal its own name=...)")
        length = max(p.order for p in every) + 1
        data = [plant_data(p, structure, length) for p in every]
        object.__setattr__(self, "plant_polynomials", PlantPolynomials(*(np.stack(x) for x in zip(*data, strict=True))))

    @property
    def free(self) -> tuple[Param, ...]:
        """The tuned parameters, in the order of z."""
        return tuple(p for p in self.params if p.fixed is None)

    def z_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """The free parameters' bounds in decision units: ``(lower, upper)``, each (free,), ±inf where unbounded."""
        lim = np.array([p.z_limits() for p in self.free], dtype=np.float64).reshape(-1, 2)
        return lim[:, 0], lim[:, 1]

    def values(self, z) -> dict:
        """Parameter values θ (a dict name → scalar, traced or not) of the decision vector z."""
        out, k = {}, 0
        for p in self.params:
            if p.fixed is not None:
                out[p.name] = float(p.fixed)
            else:
                out[p.name] = jnp.exp(z[k]) if p.log else z[k]
                k += 1
        return out

    def theta(self, values: Mapping[str, float]) -> dict:
        """Checked parameter values (floats) by name, the fixed ones included (`InputError` for a
        missing, unknown, non-finite, or non-positive log-scaled value)."""
        self.decision(values)
        return {p.name: float(p.fixed) if p.fixed is not None else float(values[p.name]) for p in self.params}

    def description(self) -> dict:
        """The problem as plain data (floats, names, and each block's operator-only ``realise``):
        what the exact proof (`espijax.prove_design`) reads, never the float arithmetic."""
        s = self.structure
        plain = lambda p: (
            {k: getattr(p, k).tolist() for k in "ABCD"}
            | {  # noqa: E731
                "inputs": list(p.inputs),
                "outputs": list(p.outputs),
            }
        )
        return {
            "plant": plain(self.plant),
            "plants": [plain(p) for p in self.plants],
            "actuator": self.actuator,
            "measured": list(s.measured),
            "inputs": list(s.inputs),
            "signals": list(s.signals),
            "controller": [{"realise": f.block.realise, "reads": [list(r) for r in f.reads]} for f in self.controller],
            "goals": [_goal_description(g) for g in self.goals],
            "bounds": {p.name: list(p.bounds) for p in self.params if p.bounds is not None},
        }

    def decision(self, values: Mapping[str, float]) -> np.ndarray:
        """z of parameter values (`InputError` for a missing, unknown or non-positive log-scaled one)."""
        unknown = sorted(set(values) - {p.name for p in self.params})
        if unknown:
            raise InputError(f"design: unknown parameter(s) {', '.join(unknown)}")
        z = []
        for p in self.free:
            if p.name not in values:
                raise InputError(f"design: parameter {p.name} is missing")
            v = float(values[p.name])
            if not np.isfinite(v) or (p.log and v <= 0):
                raise InputError(f"design: parameter {p.name} must be {'positive and ' if p.log else ''}finite")
            z.append(np.log(v) if p.log else v)
        return np.asarray(z, dtype=np.float64)


def _goal_description(g) -> dict:
    if isinstance(g, PeakGain):
        weights = [None if w is None else [list(w.num), list(w.den)] for w in g.weights]
        return {"kind": "peak", "name": g.name, "channels": [list(c) for c in g.channels], "weights": weights,
                "bound": g.bound}  # fmt: skip
    if isinstance(g, SensitivityPeak | ComplementaryPeak):
        sig = "u_plant" if isinstance(g, SensitivityPeak) else "u"
        return {"kind": "peak", "name": g.name, "channels": [["d_u", sig]], "weights": None, "bound_db": g.max_db}
    if isinstance(g, Band):
        reference = [list(g.reference.num), list(g.reference.den)]
        return {"kind": "band", "name": g.name, "channel": list(g.channel), "reference": reference,
                "grid": g.grid.tolist(), "lower": g.lower.tolist(), "upper": g.upper.tolist(),
                "interval": g.interval, "inverse": g.inverse}  # fmt: skip
    if isinstance(g, DecayRate):
        return {"kind": "decay", "name": g.name, "min_rate": g.min_rate}
    if isinstance(g, PoleDamping):
        return {"kind": "damping", "name": g.name, "min_zeta": g.min_zeta}
    if isinstance(g, GainMargin | PhaseMargin):
        bound = ("gain", g.min_db) if isinstance(g, GainMargin) else ("phase", g.min_deg)
        return {"kind": "margin", "name": g.name, "margin": bound[0], "min": bound[1]}
    raise InputError(f"design: unknown goal {g!r}")


def design_loop(problem: DesignProblem, z: Array | Mapping, every_plant: bool = False) -> DesignLoop:
    """The closed loop at decision vector z (traced or not), or at parameter values by name: on the
    plant, or with ``every_plant`` stacked over the plant and ``problem.plants`` (leading axis P).

    Parameters
    ----------
    problem : DesignProblem
        The problem.
    z : array or mapping
        The decision vector (in `DesignProblem.free`'s order) or parameter values by name.
    every_plant : bool
        Stack over the plant set (default False).

    Returns
    -------
    DesignLoop
        The loop.

    Raises
    ------
    InputError
        Concrete values by name: unknown, missing or out-of-domain names.
    """
    if isinstance(z, Mapping) or outside_trace(z):  # concrete: one compiled program per problem
        theta = problem.theta(z) if isinstance(z, Mapping) else {k: float(v) for k, v in problem.values(z).items()}
        vec = np.array([theta[p.name] for p in problem.params], dtype=np.float64)
        loops = _compiled(problem, "_loops", lambda t: plant_loops(problem, _named(problem, t)))(vec)
    else:
        loops = plant_loops(problem, problem.values(z))
    return loops if every_plant else jax.tree.map(lambda x: x[0], loops)


def _named(problem: DesignProblem, theta: Array) -> dict:
    return dict(zip((p.name for p in problem.params), theta, strict=True))


def _compiled(problem: DesignProblem, slot: str, fun):
    """``jax.jit(fun)``, made once per problem and kept on it (a problem is static structure)."""
    fn = problem.__dict__.get(slot)
    if fn is None:
        fn = jax.jit(fun)
        object.__setattr__(problem, slot, fn)
    return fn


def plant_loops(problem: DesignProblem, theta: dict) -> DesignLoop:
    """The loop on every plant (leading axis P) at parameter values θ (traced or not)."""
    one = lambda pp: interconnect(pp, problem.controller, theta, problem.structure)  # noqa: E731
    return jax.vmap(one)(PlantPolynomials(*(jnp.asarray(x) for x in problem.plant_polynomials)))


def goal_row(problem: DesignProblem, loop: DesignLoop, goal: PeakGain) -> Rational:
    """The weighted stack ``[W_1 T_1, ...]`` over one denominator ``χ Π den(W_i)``: num (k, L), den (L,).

    Parameters
    ----------
    problem : DesignProblem
        The problem.
    loop : DesignLoop
        Its closed loop (`design_loop`).
    goal : PeakGain
        The peak goal.

    Returns
    -------
    Rational
        The weighted row.

    Raises
    ------
    Nothing: traceable, not checked.
    """
    chans = [loop.channel(problem.structure, i, s) for i, s in goal.channels]
    dens = [jnp.ones(1) if w is None else jnp.asarray(w.ascending[1]) for w in goal.weights]
    nums = [jnp.ones(1) if w is None else jnp.asarray(w.ascending[0]) for w in goal.weights]
    length = loop.chi.shape[-1] + sum(d.shape[0] - 1 for d in dens)
    den = poly.mul_all(loop.chi, *dens, length=length)
    rows = []
    for k, ch in enumerate(chans):
        others = [d for j, d in enumerate(dens) if j != k]
        rows.append(poly.mul_all(ch.num, nums[k], *others, length=length))
    return Rational(jnp.stack(rows), den)


def band_ratio(problem: DesignProblem, loop: DesignLoop, goal: Band) -> Rational:
    """``T/T_ref`` (or ``T_ref/T`` with ``inverse``) as one ratio of polynomials.

    Parameters
    ----------
    problem : DesignProblem
        The problem.
    loop : DesignLoop
        Its closed loop (`design_loop`).
    goal : Band
        The band goal.

    Returns
    -------
    Rational
        The ratio.

    Raises
    ------
    Nothing: traceable, not checked.
    """
    ch = loop.channel(problem.structure, *goal.channel)
    rn, rd = (jnp.asarray(x) for x in goal.reference.ascending)
    L = ch.num.shape[-1] + max(rn.shape[0], rd.shape[0]) - 1
    num, den = poly.mul(ch.num, rd, L), poly.mul(ch.den, rn, L)
    return Rational(den, num) if goal.inverse else Rational(num, den)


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
        for g in problem.goals:
            pk = peak_goal(g)
            if pk is not None:
                row = goal_row(problem, loop, pk)
                out[g.name] = hinf_norm(row.num, row.den)
            elif isinstance(g, Band):
                ratio = band_ratio(problem, loop, g)
                fig = {"grid": freqresp(ratio, jnp.asarray(g.grid))}
                if g.interval is not None:
                    fig["up"] = peak_gain(ratio.num, ratio.den, *g.interval).value
                    fig["down"] = peak_gain(ratio.den, ratio.num, *g.interval).value
                out[g.name] = fig
            elif isinstance(g, DecayRate | PoleDamping):
                out[g.name] = poly.roots(loop.chi)
            elif isinstance(g, GainMargin | PhaseMargin):
                out[g.name] = _crossovers(problem, loop, isinstance(g, GainMargin))
            else:
                raise InputError(f"design: unknown goal {g!r}")
        return out

    return jax.vmap(one)(PlantPolynomials(*(jnp.asarray(x) for x in problem.plant_polynomials)))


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
    fig = _compiled(problem, "_figures", lambda t: _raw_figures(problem, t))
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
    raw = _compiled(problem, "_figures_batch", jax.vmap(lambda t: _raw_figures(problem, t)))(vec)
    raw = jax.tree.map(np.asarray, raw)
    return [_certificate(problem, t, jax.tree.map(lambda x, i=i: x[i], raw)) for i, t in enumerate(thetas)]


def _certificate(problem: DesignProblem, theta: dict, raw: dict) -> DesignCertificate:
    """The certificate of one point from its raw exact figures (`_raw_figures`)."""
    chi = np.asarray(raw["chi"])
    # a leading coefficient of 0 is an ill-posed loop (1 + D_K D_yu = 0): never certified
    stable = bool(np.all(raw["hurwitz"])) and bool(np.all(np.isfinite(chi))) and bool(np.all(chi[..., -1] != 0))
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
    return DesignCertificate(
        stable=stable,
        objective=float(objective),
        goals=goals,
        certified=bool(stable and hard_ok and np.isfinite(objective)),
        values=theta,
        outside_bounds=outside,
    )
