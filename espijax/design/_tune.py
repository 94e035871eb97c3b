"""Tuning a design problem: a smooth surrogate minimised by optax from many starts, then certified.

Surrogate of z (temperatures τ in log-gain units, τ_c in dB)::

    J(z) = τ log Σ exp(log σ̄_soft(ω_k)/τ)                         (soft peaks on the grid and at ω → ∞)
         + ρ Σ_hard max(0, C_τc(excess) + δ)²                       (hard peaks, bands, M_S, M_T [dB])
         - β Σ log(Routh first column of χ)                          (stability)
         + ρ max(0, C_τc(Re p + σ) ...)², ρ max(0, C_τc(ζ_min - ζ) ...)²  (decay rate, damping: roots of χ)

The grid proposes; the exact machinery decides: every end point is certified
(`certify_design`); the certified point with the least objective is polished on the exact
certificate alone and then checked for local optimality (`polish_design`, `local_check_design`).
Where none is certified, the result is reported as infeasible with the point closest to
feasibility, never polished.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from .._errors import InputError
from ..model import poly
from ..response import routh_first_column
from ._certify import DesignCertificate, certify_design
from ._goals import Band, DecayRate, GainMargin, PeakGain, PhaseMargin, PoleDamping, peak_goal
from ._grid import grid_table, log_gain
from ._polish import DesignLocalCheck, polish_and_check
from ._problem import DesignProblem, band_ratio, design_loop, goal_row
from ._programs import problem_program

Array = jax.Array

__all__ = ["DesignResult", "design_surrogate", "tune"]

#: default surrogate grid [rad/s]: the certificate's exact peak search covers every frequency
DESIGN_GRID = np.logspace(-1, 4, 240)
_DB = 20.0 / math.log(10.0)
#: the factor by which the surrogate's temperatures fall over a run
ANNEAL = 10.0


def _log_gains(row, omega: np.ndarray) -> Array:
    """``log σ̄`` of a row on the grid (`log_gain`: the table of powers of jω) and at ω → ∞: (n + 1,)."""
    lg = log_gain(row, grid_table(omega, row.den.shape[-1]))
    lim = jax.vmap(lambda n: poly.limit_at_infinity(n, row.den))(row.num)
    return jnp.concatenate([lg, 0.5 * jnp.log(jnp.sum(lim**2))[None]])


def _soft_max(x: Array, tau) -> Array:
    return tau * jax.nn.logsumexp(x.reshape(-1) / tau)


def _barrier(chi: Array, omega_ref: float) -> Array:
    """``-Σ log`` of χ's normalised Routh first column; 1e3 (flat) outside the stable region.
    ``omega_ref`` is a fixed frequency scale [rad/s], so the gradient is the barrier's own."""
    first, valid = routh_first_column(chi, omega_ref)
    inside = jnp.all(jnp.where(valid, first > 0, True))
    logs = jnp.where(valid, jnp.log(jnp.where(valid & (first > 0), first, 1.0)), 0.0)
    return jnp.where(inside, -jnp.sum(logs), 1e3)


def _plant_terms(problem: DesignProblem, loop, omega: np.ndarray, omega_ref: float) -> tuple[Array, list, Array]:
    """One plant's surrogate terms: the soft goals' log gains, each hard goal's excesses, the barrier."""
    soft, excesses = [], []
    for g in problem.goals:
        pk = peak_goal(g)
        if pk is not None:
            lg = _log_gains(goal_row(problem, loop, pk), omega)
            if not pk.hard:
                soft.append(lg)
                continue
            excesses.append(_DB * (lg - math.log(pk.bound)))
        elif isinstance(g, GainMargin | PhaseMargin):  # through the M_S bound that guarantees the margin
            s = goal_row(problem, loop, PeakGain((("d_u", "u_plant"),), bound=g.sensitivity_bound))
            excesses.append(_DB * (_log_gains(s, omega) - math.log(g.sensitivity_bound)))
        elif isinstance(g, Band):
            ratio = band_ratio(problem, loop, g)
            r = _DB * log_gain(ratio, grid_table(g.grid, ratio.den.shape[-1]))
            excesses.append(jnp.concatenate([r - g.upper, g.lower - r]))
        elif isinstance(g, PoleDamping):
            roots, valid = poly.roots(loop.chi)
            zeta = jnp.where(valid & (jnp.abs(roots.imag) > 0), -roots.real / jnp.abs(roots), 1.0)
            excesses.append(10.0 * (g.min_zeta - zeta))
        elif isinstance(g, DecayRate):
            roots, valid = poly.roots(loop.chi)
            excesses.append(jnp.where(valid, (roots.real + g.min_rate) / g.min_rate, -1.0))
    return jnp.concatenate(soft), excesses, _barrier(loop.chi, omega_ref)


def design_surrogate(
    problem: DesignProblem, z: Array, grid=DESIGN_GRID, tau=0.02, tau_c=0.2, rho=10.0, delta=0.02, beta=1e-4
) -> Array:
    """The penalised smooth surrogate of z (module docstring); scalar, differentiable. With a plant
    set every soft-max runs over all (plant, ω) pairs and the barrier is summed over the plants.

    Parameters
    ----------
    problem : DesignProblem
        The problem.
    z : array
        The decision vector.
    grid : numpy.ndarray
        The soft maxima's frequencies [rad/s], concrete (default `DESIGN_GRID`).
    tau, tau_c : float
        The soft-max temperatures of peaks and bands (default 0.02, 0.2).
    rho : float
        The penalty weight (default 10).
    delta : float
        The safety offset of hard goals (default 0.02).
    beta : float
        The Routh barrier weight (default 1e-4).

    Returns
    -------
    array
        The surrogate (scalar).

    Raises
    ------
    Nothing: traceable, not checked.
    """
    loops = design_loop(problem, z, every_plant=True)
    omega = np.asarray(grid, dtype=np.float64)
    omega_ref = float(np.sqrt(np.min(omega) * np.max(omega)))  # the grid's geometric centre
    soft, excesses, barrier = jax.vmap(lambda lp: _plant_terms(problem, lp, omega, omega_ref))(loops)
    penalty = sum(rho * jnp.maximum(_soft_max(e, tau_c) + delta, 0.0) ** 2 for e in excesses)
    return _soft_max(soft, tau) + penalty + beta * jnp.sum(barrier)


@dataclass(frozen=True)
class DesignResult:
    """The outcome of `tune`: ``certified`` (the point met every hard goal, exactly), ``values``
    (θ by name), ``certificate`` (its exact figures), ``starts``, ``certified_starts``,
    ``descent_objective`` (the best certified end point's objective before the polish),
    ``polish_polls`` (batched polls the exact polish made), ``local_check`` (`DesignLocalCheck`,
    None where nothing was certified or ``polish=False``).

    Parameters
    ----------
    certified : bool
        Whether the point met every hard goal, exactly.
    values : dict
        The point's parameters by name.
    certificate : DesignCertificate
        Its exact figures.
    starts : int
        Starts run.
    certified_starts : int
        End points certified.
    descent_objective : float
        The best certified end point's objective before the polish.
    polish_polls : int
        Batched polls the exact polish made.
    local_check : DesignLocalCheck or None
        The local check of the polished point (None: nothing certified, or ``polish=False``).

    Raises
    ------
    Nothing.
    """

    certified: bool
    values: dict
    certificate: DesignCertificate
    starts: int
    certified_starts: int
    descent_objective: float = float("nan")
    polish_polls: int = 0
    local_check: DesignLocalCheck | None = None

    @property
    def objective(self) -> float:
        return self.certificate["objective"]


def _starts(problem: DesignProblem, starts: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    cols = []
    for p in problem.free:
        lo, hi = (math.log(x) for x in p.box) if p.log else p.box
        cols.append(np.clip(rng.uniform(lo, hi, starts), *p.z_limits()))
    return np.stack(cols, axis=-1) if cols else np.zeros((starts, 0))


def _descend(problem: DesignProblem, z0: np.ndarray, steps: int, learning_rate: float, grid) -> np.ndarray:
    # the temperatures fall geometrically by ANNEAL over the run: broad early (the soft-max sees
    # many peaks), close to the true max late (its bias ~ τ log n)
    decay = ANNEAL ** (-np.arange(steps) / max(steps - 1, 1))
    # the grid is static (its table of powers of jω is built when the program is traced)
    run = problem_program(problem, _descent, static=(tuple(float(w) for w in np.asarray(grid).reshape(-1)),))
    return np.asarray(run(np.asarray(z0, dtype=np.float64), decay, np.float64(learning_rate)))


def _descent(problem: DesignProblem, grid: tuple, z0: Array, decay: Array, learning_rate: Array) -> Array:
    """Every start's projected Adam descent on the annealed surrogate (one program per problem content and
    grid)."""
    import optax  # imported where an optimiser is made (ARCHITECTURE.md)

    opt = optax.adam(learning_rate)
    lo, hi = (jnp.asarray(x) for x in problem.z_limits())

    def run(z):
        def step(carry, factor):
            z, state = carry
            loss = lambda z: design_surrogate(problem, z, np.asarray(grid), tau=0.02 * factor, tau_c=0.2 * factor)  # noqa: E731
            value, g = jax.value_and_grad(loss)(z)
            g = jnp.where(jnp.isfinite(g), g, 0.0)
            updates, state = opt.update(g, state, z)
            return (jnp.clip(optax.apply_updates(z, updates), lo, hi), state), value  # projected onto the bounds

        (z, _), _ = jax.lax.scan(step, (z, opt.init(z)), decay)
        return z

    return jax.vmap(run)(z0)


def tune(
    problem: DesignProblem,
    starts: int = 16,
    seed: int = 0,
    steps: int = 300,
    learning_rate: float = 0.05,
    grid: Sequence[float] | None = None,
    polish: bool = True,
    active_set: bool = False,
) -> DesignResult:
    """Minimise the problem's soft goals subject to its hard goals (module docstring).

    ``starts`` random points in the parameters' boxes (log-uniform for log-scaled ones),
    ``steps`` Adam steps each (all starts in one vmapped program), then every end point is
    certified exactly. Returns the best certified point, polished on the exact certificate and
    locally checked (``polish=True``), or ``certified=False`` with the end point of least hard-goal
    violation (infeasible: never an optimum, never polished).

    Parameters
    ----------
    problem : DesignProblem
        The problem.
    starts : int
        Random starts, 1..4096 (default 16).
    seed : int
        Seed of the starts (default 0).
    steps : int
        Adam steps per start, 1..100000 (default 300).
    learning_rate : float
        Adam's step size, in (0, 10) (default 0.05).
    grid : sequence of float or None
        The frequency grid [rad/s] of the surrogate's soft maxima (None: `DESIGN_GRID`).
    polish : bool
        Polish the best certified end point on the exact certificate and check it locally (default True).
    active_set : bool
        After the poll, the active-set polish along the bands' active grid constraints
        (`polish_active_set`: where the optimum sits on neighbouring grid points, as Table 4.1's) (default False).

    Returns
    -------
    DesignResult
        ``certified``, ``values`` (θ by name), ``certificate`` (`certify_design`'s figures), ``starts``,
        ``certified_starts``, ``descent_objective``, ``polish_polls``, ``local_check``.

    Raises
    ------
    InputError
        ``starts``, ``steps`` or ``learning_rate`` out of range.
    """
    if not (isinstance(starts, int) and 1 <= starts <= 4096):
        raise InputError(f"tune: starts must be an integer in 1..4096, got {starts!r}")
    if not (isinstance(steps, int) and 1 <= steps <= 100_000):
        raise InputError(f"tune: steps must be an integer in 1..100000, got {steps!r}")
    if not (isinstance(learning_rate, int | float) and 0 < learning_rate < 10):
        raise InputError(f"tune: learning_rate must be in (0, 10), got {learning_rate!r}")
    grid = DESIGN_GRID if grid is None else np.asarray(grid, dtype=np.float64)
    z = _descend(problem, _starts(problem, starts, seed), steps, float(learning_rate), grid)
    certs = [certify_design(problem, zi) for zi in z]
    ok = [i for i, c in enumerate(certs) if c["certified"]]
    if ok:
        best = min(ok, key=lambda i: certs[i]["objective"])
    else:

        def violation(c):
            ex = [max(v.get("grid_excess_db", 0), v.get("interval_excess_db", 0)) for v in c["goals"].values()]
            return (not c["stable"], max(ex, default=0.0))

        best = min(range(len(certs)), key=lambda i: violation(certs[i]))
    c = certs[best]
    if not ok or not polish:
        return DesignResult(bool(ok), c["values"], c, starts, len(ok), c["objective"])
    _, cp, polls, check = polish_and_check(problem, z[best], c, seed=seed, active_set=active_set)
    return DesignResult(True, cp["values"], cp, starts, len(ok), c["objective"], polls, check)
