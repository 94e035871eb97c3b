"""A design problem (plant, controller of blocks, parameters, goals): its loops and its description.

The decision vector z holds the free parameters, ``θ = exp(z)`` for log-scaled ones and
``θ = z`` for linear ones; fixed parameters keep their value. `design_loop` closes the loop at a
point (one compiled program per problem content for a concrete one, `_programs.py`), `goal_row` and `band_ratio` give a
goal's rational, `DesignProblem.description` the plain data the exact proof reads; the exact
certificate is `espijax.certify_design` (`_certify.py`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from .._aot import outside_trace
from .._errors import InputError
from .._limits import MAX_PLANTS
from ..model import Rational, poly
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
from ._improper import check_goal_channels_proper, check_well_posed, exact_degrees
from ._loop import (
    DesignLoop,
    PlantPolynomials,
    check_channel,
    interconnect,
    loop_structure,
    plant_data,
)
from ._lti import LTI, as_lti
from ._programs import content_key, problem_program

Array = jax.Array

__all__ = ["DesignProblem", "design_loop", "goal_row"]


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
        if structure.excess:  # an improper block: refused where ill-posed; the channels' exact degrees
            check_well_posed(self)
            object.__setattr__(self, "structure", structure._replace(degrees=exact_degrees(self)))
            check_goal_channels_proper(self)

    @property
    def content_key(self) -> str | None:
        """A digest of everything the problem holds (plant, blocks, parameters, goals), exactly: problems of
        equal keys share their compiled programs, in memory and as artefacts on disk. None where a block is an
        opaque Python function (a `RationalBlock` without ``source``): its programs are this object's own."""
        return content_key(self)

    @property
    def free(self) -> tuple[Param, ...]:
        """The tuned parameters, in the order of z."""
        return tuple(p for p in self.params if p.fixed is None)

    def z_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """The free parameters' bounds in decision units: ``(lower, upper)``, each (free,), ±inf where unbounded."""
        lim = np.array([p.z_limits() for p in self.free], dtype=np.float64).reshape(-1, 2)
        return lim[:, 0], lim[:, 1]

    def values(self, z) -> dict:
        """Parameter values θ (a dict name → scalar, traced or not) of the decision vector z; a numpy z
        is mapped by numpy (host work: no eager JAX operation per point), anything else by JAX."""
        exp = np.exp if isinstance(z, np.ndarray) else jnp.exp
        out, k = {}, 0
        for p in self.params:
            if p.fixed is not None:
                out[p.name] = float(p.fixed)
            else:
                out[p.name] = exp(z[k]) if p.log else z[k]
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
            "controller": [_block_description(f) for f in self.controller],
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


def _block_description(f: Feedback) -> dict:
    """A block as the proof reads it: its exact state space (``realise``) or, for an improper block, its
    exact row (``row``: the polynomial path), what it reads, and a ``note`` of what the proof proves where
    the block's exact law is not that of the parameters (the thesis rules' square roots)."""
    b = f.block
    return {"realise": b.realise, "row": lambda p: b.row(p, exact=True), "improper": b.excess > 0,
            "note": getattr(b, "proof_note", None), "reads": [list(r) for r in f.reads]}  # fmt: skip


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
    if isinstance(z, Mapping) or outside_trace(z):  # concrete: one compiled program per problem content
        theta = problem.theta(z) if isinstance(z, Mapping) else {k: float(v) for k, v in problem.values(z).items()}
        vec = np.array([theta[p.name] for p in problem.params], dtype=np.float64)
        loops = problem_program(problem, _loops_at)(vec)
    else:
        loops = plant_loops(problem, problem.values(z))
    return loops if every_plant else jax.tree.map(lambda x: x[0], loops)


def _named(problem: DesignProblem, theta: Array) -> dict:
    return dict(zip((p.name for p in problem.params), theta, strict=True))


def _loops_at(problem: DesignProblem, theta: Array) -> DesignLoop:
    """`plant_loops` at the parameter vector θ (every parameter, in ``problem.params``' order)."""
    return plant_loops(problem, _named(problem, theta))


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
