"""Improper blocks in a design loop: well-posedness and the channels' exact degrees.

A block of ``excess`` e > 0 (numerators up to e degrees above its denominator: ideal derivatives,
`EspiSisoBlock`) feeds back ``k_j N_ju`` of degree up to ``order + e - r_j``, with r_j the relative
degree of the output j it reads from the actuator. The loop is formed as polynomials only where
r_j ≥ e for every such output (χ keeps its degree bound ``order``); the rest is refused.

Where a channel's exact degree is below the structural one (a cancellation between the controller's
terms through the plant, as K_τ's feedforward against K_y's ideal third derivative in u/τ_ext), the float
sums leave rounding noise above it, which the exact peak search would read as an improper channel.
`exact_degrees` finds each channel's degree once, in exact arithmetic (the proof stage's polynomial
loop) at random points of the parameters' boxes: a coefficient that vanishes at independent random
points vanishes identically (with probability 1), so the float numerators are zeroed above it, never
below; the proof never reads these degrees.
"""

from __future__ import annotations

import numpy as np

from .._errors import InputError
from ..proof import exact_design_loop
from ..proof._poly import trim
from ._goals import peak_goal

__all__: list[str] = []

#: the random points at which the exact degrees are taken
DEGREE_POINTS = 3


def check_goal_channels_proper(problem) -> None:
    """`InputError` where a peak goal reads a weighted channel that is improper in exact arithmetic (the
    channel's exact degree, `exact_degrees`, plus its weight's relative degree, above χ's degree bound):
    its gain is infinite at every parameter point, and float64 cannot even see that where the improper part
    is rounding (a plant whose state-space entries K/M, ... are not exact in binary, against the block's
    model), so the goal can be neither certified nor optimised. (The thesis's N = u/n_q is improper by
    three and its weight w_N = 150/(s + 100)³ makes it proper: allowed.)

    Parameters
    ----------
    problem : DesignProblem
        The problem, its structure's exact degrees set.

    Returns
    -------
    None

    Raises
    ------
    InputError
        The goal, the channel and both degrees named.
    """
    s = problem.structure
    for g in problem.goals:
        pk = peak_goal(g)
        for (inp, sig), w in zip(pk.channels, pk.weights, strict=True) if pk else ():
            d = s.degrees[s.signals.index(sig)][s.inputs.index(inp)]
            d += 0 if w is None else len(w.num) - len(w.den)
            if d > s.order:
                raise InputError(
                    f"design: goal {g.name!r} reads {sig}/{inp}, improper in exact arithmetic (degree {d} with its"
                    f" weight, over the closed loop's {s.order}): its gain is infinite everywhere. An improper"
                    " block's ideal derivatives cancel only on a plant equal to its model, exactly: a model that"
                    " differs from the plant, or plant values whose state-space entries (K/M, 1/B, ...) are not"
                    " exact in binary (M = 1, 0.5, 2, ... are), leave them uncancelled; or use the implemented law"
                )


def check_well_posed(problem) -> None:
    """`InputError` where an improper block reads an output of relative degree below its excess.

    Parameters
    ----------
    problem : DesignProblem
        The problem (its plant polynomials built).

    Returns
    -------
    None

    Raises
    ------
    InputError
        The block, the output, its relative degree and the excess named.
    """
    s = problem.structure
    n = s.order - sum(f.block.order for f in problem.controller)  # the plant order (a set: the largest)
    M_u = np.asarray(problem.plant_polynomials.M_u)  # (P, measured, L)
    for f in problem.controller:
        e = f.block.excess
        for y, _ in f.reads if e else ():
            if y is None:
                continue
            nz = np.nonzero(np.any(M_u[:, s.measured.index(y)] != 0, axis=0))[0]
            r = n - (int(nz[-1]) if nz.size else -1)
            if r < e:
                raise InputError(
                    f"design: {type(f.block).__name__} is improper by {e} (ideal derivatives) and reads {y!r}, whose "
                    f"relative degree from {s.actuator!r} is {r}: the loop is not well posed (it needs ≥ {e})"
                )


def exact_degrees(problem, seed: int = 0) -> tuple:
    """Each channel's exact degree (signals × inputs, -1 for a zero channel), the largest over the plants
    and `DEGREE_POINTS` random points of the free parameters' boxes (log-uniform on a log scale).

    Parameters
    ----------
    problem : DesignProblem
        The problem.
    seed : int
        The random points' seed (default 0).

    Returns
    -------
    tuple of tuple of int
        The degrees.

    Raises
    ------
    Nothing of its own.
    """
    rng = np.random.default_rng(seed)
    desc = problem.description()
    s = problem.structure
    deg = np.full((len(s.signals), len(s.inputs)), -1)
    for _ in range(DEGREE_POINTS):
        values = {}
        for p in problem.params:
            lo, hi = np.log(p.box) if p.log else p.box
            x = float(rng.uniform(lo, hi))
            values[p.name] = float(p.fixed) if p.fixed is not None else float(np.exp(x)) if p.log else x
        for plant in [desc["plant"], *desc["plants"]]:
            loop = exact_design_loop(dict(desc, plant=plant), values)
            for i, sig in enumerate(s.signals):
                for j, inp in enumerate(s.inputs):
                    deg[i, j] = max(deg[i, j], len(trim(loop.channel(inp, sig))) - 1)
    return tuple(tuple(int(x) for x in row) for row in deg)
