"""The smooth surrogate problem, a pure function of log-parameters z.

Surrogate objective (temperature τ, in log σ̄ units)::

    J_τ(z) = τ log( Σ_k exp(log σ̄(ω_k)/τ) + exp(log σ̄(∞)/τ) )

with the exact ω → ∞ limit, so a peak at infinity is seen. J_τ ≥ max_k σ̄(ω_k)
and J_τ → log max(σ̄(ω_k), σ̄(∞)) as τ → 0.

Surrogate constraint (temperature τ_c, dB)::

    C_τc(z) = τ_c log Σ_k (exp(r_k/τ_c) + exp(-r_k/τ_c)) - band,   r_k = 20 log10 |Z/Z_V|(ω_k)

on the thesis grid, penalised as ``ρ max(0, C + δ)²`` with a safety offset δ so
that surrogate solutions are strictly feasible. Stability: a log-barrier on the
normalised Routh–Hurwitz first column of the characteristic polynomial (the
closed loop of positive parameters is a passive mechanical network, so this
barrier rarely acts). With a plant set every soft-max runs over all (plant, ω)
pairs and the barrier is summed over the plants.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..model import SAMPLED_LENGTH, Controller, Plant, Rational, band_correction_db, poly, sampled_frequency
from ..response import THESIS_GRID, routh_first_column
from ._problem import Problem, controller_from_z, over_plants, problem_loop

Array = jax.Array

#: surrogate objective grid [rad/s]; the exact peak search certifies the result
OBJECTIVE_GRID = np.logspace(0, 4, 160)
#: surrogate constraint grid: a subset of the thesis grid (every 2nd point below 10 rad/s,
#: all of 11..100, every 10th above); the certificate uses the full grid
CONSTRAINT_GRID = np.concatenate([THESIS_GRID[1:100:2], THESIS_GRID[100:190], THESIS_GRID[199::10]])
#: fixed frequency scale of the surrogate's Vandermonde evaluation [rad/s]: on
#: 0.1..1e4 rad/s the scaled x = (ω/100)² spans 1e-6..1e4, so x^9 stays in 1e-54..1e36
SURROGATE_SCALE = 100.0


def vandermonde(omega: np.ndarray, length: int = SAMPLED_LENGTH) -> np.ndarray:
    """``V[n, k] = x_n^k`` with ``x = (ω/SURROGATE_SCALE)²``: (n, length); long enough for every loop by default."""
    x = (np.asarray(omega) / SURROGATE_SCALE) ** 2
    return x[:, None] ** np.arange(length)[None, :]


# one Vandermonde per grid; SISO uses the first 10 columns
_V_OBJ = vandermonde(OBJECTIVE_GRID)
_V_CON = vandermonde(CONSTRAINT_GRID)
#: the full thesis grid, for the fast grid margin inside the polish loop
THESIS_VANDERMONDE = vandermonde(THESIS_GRID)


def abs2_on_grid(p: Array, vander: Array) -> Array:
    """``|p(jω)|²`` on a fixed grid as one mat-vec: ``V @ coeffs_x(|p|²)``.

    ``coeffs_x`` are the coefficients in ``x = (ω/SURROGATE_SCALE)²`` (`poly.abs2_in_x`);
    p (..., L) -> (..., n). Fast (a matmul under vmap), accurate to ~1e-12 relative
    away from jω-axis zeros: good for the surrogate, not used for certificates.
    """
    a = poly.abs2_in_x(poly.scale_variable(p, SURROGATE_SCALE))
    return jnp.einsum("nk,...k->...n", vander[:, : a.shape[-1]], a)


def ratio_db_on_grid(z_over_zv: Rational, vander: Array) -> Array:
    """``20 log10|Z/Z_V|`` on a fixed Vandermonde grid: (n,)."""
    num2, den2 = abs2_on_grid(z_over_zv.num, vander), abs2_on_grid(z_over_zv.den, vander)
    return 10.0 / jnp.log(10.0) * jnp.log(num2 / den2)


def band_db_on_grid(
    problem: Problem, plant: Plant, z_over_zv: Rational, omega: np.ndarray, vander: np.ndarray
) -> Array:
    """`ratio_db_on_grid` at the physical grid ``omega`` (whose Vandermonde is ``vander``).

    The sampled model reads its rational in w at ``ν = (2/T) tan(ωT/2)`` (its Vandermonde
    built in the trace) and corrects the reference to ω (`band_correction_db`).
    """
    if problem.sampling is None:
        return ratio_db_on_grid(z_over_zv, vander)
    T = problem.sampling.period
    x = (sampled_frequency(T, jnp.asarray(omega)) / SURROGATE_SCALE) ** 2
    v_nu = x[:, None] ** jnp.arange(vander.shape[1])[None, :]
    return ratio_db_on_grid(z_over_zv, v_nu) + band_correction_db(T, plant, problem.ref, jnp.asarray(omega))


def log_gain_terms(row: Rational) -> Array:
    """``log σ̄`` of the objective row on `OBJECTIVE_GRID`, then at ω → ∞: (n + 1,)."""
    gain2 = jnp.sum(abs2_on_grid(row.num, _V_OBJ), axis=0) / abs2_on_grid(row.den, _V_OBJ)
    lim = jax.vmap(lambda n: poly.limit_at_infinity(n, row.den))(row.num)
    return 0.5 * jnp.log(jnp.concatenate([gain2, jnp.sum(lim**2)[None]]))


def routh_barrier(P: Array, weight: float = 1e-4) -> Array:
    """Stability barrier ``-weight Σ log(Routh first-column entries)`` of P.

    Finite and smooth inside the Hurwitz region, growing without bound at its
    edge; outside it a constant 1e3 (with zero gradient) marks the point as bad.

    Parameters
    ----------
    P : array (L,)
        The characteristic polynomial, ascending.
    weight : float
        The barrier weight (default 1e-4).

    Returns
    -------
    array
        The barrier value (scalar).

    Raises
    ------
    Nothing.
    """
    first, valid = routh_first_column(P, SURROGATE_SCALE)  # fixed scale: exact gradients
    inside = jnp.all(jnp.where(valid, first > 0, True))
    logs = jnp.where(valid, jnp.log(jnp.where(valid & (first > 0), first, 1.0)), 0.0)
    return jnp.where(inside, -weight * jnp.sum(logs), 1e3)


class SurrogateConfig(NamedTuple):
    """Temperatures and penalty weights (arrays so they can be annealed inside jit).

    Parameters
    ----------
    tau : array
        The objective's soft-max temperature [log units] (default 0.05).
    tau_c : array
        The constraint's soft-max temperature [dB] (default 0.3).
    rho : array
        The penalty weight [1/dB²] (default 30).
    delta : array
        The safety offset inside the band [dB] (default 0.02).

    Raises
    ------
    Nothing.
    """

    tau: Array = 0.05  # objective soft-max temperature [log units]
    tau_c: Array = 0.3  # constraint soft-max temperature [dB]
    rho: Array = 30.0  # penalty weight [1/dB²]
    delta: Array = 0.02  # safety offset [dB]


def _soft_max(terms: Array, tau: Array) -> Array:
    return tau * jax.nn.logsumexp(terms.reshape(-1) / tau)


def _soft_band(ratios_db: Array, tau_c: Array, band: Array) -> Array:
    r = ratios_db.reshape(-1)
    return tau_c * jax.nn.logsumexp(jnp.concatenate([r, -r]) / tau_c) - band


def soft_objective(problem: Problem, c: Controller, tau: Array) -> Array:
    """``J_τ``: soft-max of ``log σ̄`` over `OBJECTIVE_GRID` and ω → ∞ (module docstring).

    With a plant set the soft-max runs over every (plant, ω) pair, so it tends to
    ``log max_p max_ω σ̄_p`` as τ → 0.

    Parameters
    ----------
    problem : Problem
        One variant's problem.
    c : Controller
        The physical parameters (may be traced).
    tau : array
        The temperature [log units].

    Returns
    -------
    array
        J_τ (scalar), an upper bound of log max σ̄ on the grid that tends to it as τ → 0.

    Raises
    ------
    Nothing.
    """
    return _soft_max(over_plants(problem, lambda plant: log_gain_terms(problem_loop(problem, c, plant).row)), tau)


def soft_margin(problem: Problem, c: Controller, tau_c: Array) -> Array:
    """``C_τc``: soft-max of ``±20 log10|Z/Z_V|`` over `CONSTRAINT_GRID` (and plants), minus the band [dB].

    Parameters
    ----------
    problem : Problem
        One variant's problem.
    c : Controller
        The physical parameters (may be traced).
    tau_c : array
        The temperature [dB].

    Returns
    -------
    array
        C_τc [dB] (scalar); tends to max |20 log10 |Z/Z_V|| − band over `CONSTRAINT_GRID` as τ_c → 0.

    Raises
    ------
    Nothing.
    """
    ratios = over_plants(
        problem,
        lambda plant: band_db_on_grid(
            problem, plant, problem_loop(problem, c, plant).z_over_zv, CONSTRAINT_GRID, _V_CON
        ),
    )
    return _soft_band(ratios, tau_c, problem.band)


def surrogate(problem: Problem, z: Array, free: bool, cfg: SurrogateConfig) -> Array:
    """Penalised smooth surrogate ``J_τ + ρ max(0, C_τc + δ)² + barrier``; scalar.

    The loop is built once per plant and feeds all three terms.

    Parameters
    ----------
    problem : Problem
        One variant's problem (`make_problems`, `select`): plant (or plant set), reference, weight, band.
    z : array (dim,)
        Log-parameters: log θ of the thesis set (dim 2) or of the free set (dim 5).
    free : bool
        Whether ``z`` is of the free set.
    cfg : SurrogateConfig
        The temperatures and penalty.

    Returns
    -------
    array
        The surrogate (scalar), differentiable in z.

    Raises
    ------
    Nothing.
    """
    c = controller_from_z(problem, z, free)

    def per_plant(plant):
        lp = problem_loop(problem, c, plant)
        ratios = band_db_on_grid(problem, plant, lp.z_over_zv, CONSTRAINT_GRID, _V_CON)
        return log_gain_terms(lp.row), ratios, routh_barrier(lp.characteristic)

    gains, ratios, barrier = over_plants(problem, per_plant)
    violation = jnp.maximum(_soft_band(ratios, cfg.tau_c, problem.band) + cfg.delta, 0.0)
    return _soft_max(gains, cfg.tau) + cfg.rho * violation**2 + jnp.sum(barrier)
