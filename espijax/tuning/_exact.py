"""The exact problem: the objective by the exact peak search, the grid constraint, on every plant.

``J(z) = max_p ‖row_p‖∞`` (inf if unstable or improper), with an envelope-theorem
gradient (`hinf_norm`); the grid margin ``max_p max_k |20 log10|Z_p/Z_V,p|(ω_k)| - band``
on the thesis grid, exact through `freqresp` (the certificate) or through the
Vandermonde evaluation (~1e-11 dB from it; inside the polish loop only).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from ..model import Controller, Plant, Rational, band_correction_db, sampled_frequency
from ..response import THESIS_GRID, freqresp, hinf_norm
from ._problem import Problem, controller_from_z, over_plants, problem_loop
from ._surrogate import THESIS_VANDERMONDE, band_db_on_grid

Array = jax.Array

#: plant soft-max temperature of the robust polish [log units]: its bias is at most
#: ROBUST_TAU · log P relative, which is also the local check's tolerance there
ROBUST_TAU = 1e-5


def impedance_db(problem: Problem, c: Controller, omega: Array) -> Array:
    """``20 log10 |Z/Z_V|`` of controller c on ``problem.plant`` at omega.

    Parameters
    ----------
    problem : Problem
        One variant's problem; its nominal ``plant`` is used.
    c : Controller
        The physical parameters.
    omega : array (n,)
        Frequencies [rad/s].

    Returns
    -------
    array (n,)
        20 log10 |Z/Z_V| [dB].

    Raises
    ------
    Nothing.
    """
    return band_db(problem, problem.plant, problem_loop(problem, c, problem.plant).z_over_zv, omega)


def band_db(problem: Problem, plant: Plant, z_over_zv: Rational, omega: Array) -> Array:
    """``20 log10 |Z/Z_V|`` at the physical frequencies ω (...,) [rad/s], exact through `freqresp`.

    Continuous models evaluate ``Z/Z_V`` at jω; the sampled model reads its rational in w at
    ``jν``, ``ν = (2/T) tan(ωT/2)``, and corrects the reference to the physical frequency
    (`band_correction_db`): ``|Z(e^{jωT}) / Z_V(jω)|``.
    """
    if problem.sampling is None:
        return 20.0 * jnp.log10(jnp.abs(freqresp(z_over_zv, omega)))
    T = problem.sampling.period
    nu = sampled_frequency(T, jnp.asarray(omega))
    return 20.0 * jnp.log10(jnp.abs(freqresp(z_over_zv, nu))) + band_correction_db(T, plant, problem.ref, omega)


def plant_objectives(problem: Problem, z: Array, free: bool) -> Array:
    """Exact ``‖row‖∞`` of one controller on each plant: () nominal, (P,) with a plant set.

    Parameters
    ----------
    problem : Problem
        One variant's problem (`make_problems`, `select`): plant (or plant set), reference, weight, band.
    z : array (dim,)
        Log-parameters: log θ of the thesis set (dim 2) or of the free set (dim 5).
    free : bool
        Whether ``z`` is of the free set.

    Returns
    -------
    array
        ‖[w_N N, D]‖∞ on each plant: shape () nominal, (P,) with a plant set.

    Raises
    ------
    Nothing.
    """
    c = controller_from_z(problem, z, free)

    def one(plant):
        row = problem_loop(problem, c, plant).row
        return hinf_norm(row.num, row.den).value

    return over_plants(problem, one)


def exact_objective(problem: Problem, z: Array, free: bool) -> Array:
    """Exact (worst-case) ``max_p ‖row‖∞`` (inf if unstable/improper); envelope-theorem gradient.

    Parameters
    ----------
    problem : Problem
        One variant's problem (`make_problems`, `select`): plant (or plant set), reference, weight, band.
    z : array (dim,)
        Log-parameters: log θ of the thesis set (dim 2) or of the free set (dim 5).
    free : bool
        Whether ``z`` is of the free set.

    Returns
    -------
    array
        J = max over plants of ‖[w_N N, D]‖∞ (exact peak search; inf where unstable or improper); its
        gradient follows the envelope theorem (the peak frequency held fixed).

    Raises
    ------
    Nothing: a bad point has J = inf.
    """
    return jnp.max(plant_objectives(problem, z, free))


def polish_log_objective(problem: Problem, z: Array, free: bool) -> Array:
    """``log J`` for the exact polish: ``log ‖·‖∞`` nominal; with a plant set the smooth
    ``τ log Σ_p exp(log J_p / τ)`` (τ = `ROBUST_TAU`), whose kinks at plant ties are rounded.

    Parameters
    ----------
    problem : Problem
        One variant's problem (`make_problems`, `select`): plant (or plant set), reference, weight, band.
    z : array (dim,)
        Log-parameters: log θ of the thesis set (dim 2) or of the free set (dim 5).
    free : bool
        Whether ``z`` is of the free set.

    Returns
    -------
    array
        log J, or its soft maximum over the plant set.

    Raises
    ------
    Nothing.
    """
    logs = jnp.log(plant_objectives(problem, z, free))
    if problem.plants is None:
        return logs
    return ROBUST_TAU * jax.nn.logsumexp(logs / ROBUST_TAU)


def fast_impedance_db(problem: Problem, z: Array, free: bool) -> Array:
    """``20 log10|Z/Z_V|`` on the full thesis grid (all plants, flattened) through the Vandermonde evaluation."""
    c = controller_from_z(problem, z, free)
    ratios = over_plants(
        problem,
        lambda plant: band_db_on_grid(
            problem, plant, problem_loop(problem, c, plant).z_over_zv, THESIS_GRID, THESIS_VANDERMONDE
        ),
    )
    return ratios.reshape(-1)


def fast_grid_margin(problem: Problem, z: Array, free: bool) -> Array:
    """`grid_margin` through the Vandermonde evaluation (~1e-11 dB from the exact one).

    Used inside the polish loop; every reported margin comes from `grid_margin`.

    Parameters
    ----------
    problem : Problem
        One variant's problem (`make_problems`, `select`): plant (or plant set), reference, weight, band.
    z : array (dim,)
        Log-parameters: log θ of the thesis set (dim 2) or of the free set (dim 5).
    free : bool
        Whether ``z`` is of the free set.

    Returns
    -------
    array
        The band excess [dB] (≤ 0 inside), worst over the plants.

    Raises
    ------
    Nothing.
    """
    return grid_band_excess(fast_impedance_db(problem, z, free), problem.band)


def grid_band_excess(r_db: Array, band: Array) -> Array:
    """``max_k |r_k| - band`` [dB] of grid values ``r_k = 20 log10|Z/Z_V|(ω_k)``: ≤ 0 inside the band."""
    return jnp.max(jnp.abs(r_db)) - band


def loop_margin(problem: Problem, plant: Plant, z_over_zv: Rational) -> Array:
    """Exact thesis-grid impedance margin ``max_k |20 log10|Z/Z_V|(ω_k)| - band`` [dB] of one loop on ``plant``."""
    return grid_band_excess(band_db(problem, plant, z_over_zv, jnp.asarray(THESIS_GRID)), problem.band)


def plant_margins(problem: Problem, z: Array, free: bool) -> Array:
    """Exact thesis-grid impedance margin [dB] on each plant: () or (P,).

    Parameters
    ----------
    problem : Problem
        One variant's problem (`make_problems`, `select`): plant (or plant set), reference, weight, band.
    z : array (dim,)
        Log-parameters: log θ of the thesis set (dim 2) or of the free set (dim 5).
    free : bool
        Whether ``z`` is of the free set.

    Returns
    -------
    array
        The band excess [dB] on each plant: () or (P,).

    Raises
    ------
    Nothing.
    """
    c = controller_from_z(problem, z, free)
    return over_plants(problem, lambda plant: loop_margin(problem, plant, problem_loop(problem, c, plant).z_over_zv))


def grid_margin(problem: Problem, z: Array, free: bool) -> Array:
    """Exact thesis-grid impedance margin, worst over the plant set [dB] (subgradient at the argmax).

    Parameters
    ----------
    problem : Problem
        One variant's problem (`make_problems`, `select`): plant (or plant set), reference, weight, band.
    z : array (dim,)
        Log-parameters: log θ of the thesis set (dim 2) or of the free set (dim 5).
    free : bool
        Whether ``z`` is of the free set.

    Returns
    -------
    array
        max_k |20 log10 |Z/Z_V|(ω_k)| − band [dB] on the thesis grid (≤ 0 inside), worst over the plants.

    Raises
    ------
    Nothing.
    """
    return jnp.max(plant_margins(problem, z, free))
