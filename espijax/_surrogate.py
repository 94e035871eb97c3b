"""The smooth surrogate problem and the exact problem, as pure functions of log-parameters.

Decision vector ``z = log θ`` (positivity by construction):

- thesis set: ``θ = (p1, p2)`` with p1 = X (ESπ1/2) or K_m (ESπ3/4), p2 = m/M;
- free set:   ``θ = (K_q, K_m, D_q, D_η, m)``.

Entries a variant does not use are frozen by `active_mask`.

Surrogate objective (temperature τ, in log σ̄ units)::

    J_τ(z) = τ log( Σ_k exp(log σ̄(ω_k)/τ) + exp(log σ̄(∞)/τ) )

with the exact ω → ∞ limit, so a peak at infinity is seen. J_τ ≥ max_k σ̄(ω_k)
and J_τ → log max(σ̄(ω_k), σ̄(∞)) as τ → 0.

Surrogate constraint (temperature τ_c, dB)::

    C_τc(z) = τ_c log Σ_k (exp(r_k/τ_c) + exp(-r_k/τ_c)) - band,   r_k = 20 log10 |Z/Z_V|(ω_k)

on the thesis grid, penalised as ``ρ max(0, C + δ)²`` with a safety offset δ so
that surrogate solutions are strictly feasible. Stability: a log-barrier on the
normalised Routh–Hurwitz first column of P (the closed loop of positive
parameters is a passive mechanical network, so this barrier rarely acts).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from . import _poly as poly
from ._analysis import THESIS_GRID, freqresp
from ._miso import MISO_LENGTH, SensorArrays, Sensors, miso_loop, miso_objective_row, miso_transfer_functions
from ._model import Controller, Plant, Rational, Reference, Weight, closed_loop, objective_row, transfer_functions
from ._params import from_thesis
from ._peak import hinf_norm, reference_frequency, routh_first_column

Array = jax.Array

#: surrogate objective grid [rad/s]; the exact peak search certifies the result
OBJECTIVE_GRID = np.logspace(0, 4, 160)
#: surrogate constraint grid: a subset of the thesis grid (every 2nd point below 10 rad/s,
#: all of 11..100, every 10th above); the certificate uses the full grid
CONSTRAINT_GRID = np.concatenate([THESIS_GRID[1:100:2], THESIS_GRID[100:190], THESIS_GRID[199::10]])
#: fixed frequency scale of the surrogate's Vandermonde evaluation [rad/s]: on
#: 0.1..1e4 rad/s the scaled x = (ω/100)² spans 1e-6..1e4, so x^9 stays in 1e-54..1e36
SURROGATE_SCALE = 100.0


def _vandermonde(omega: np.ndarray, length: int) -> np.ndarray:
    x = (np.asarray(omega) / SURROGATE_SCALE) ** 2
    return x[:, None] ** np.arange(length)[None, :]


# one Vandermonde per grid, long enough for the MISO polynomials; SISO uses its first 10 columns
_V_OBJ = _vandermonde(OBJECTIVE_GRID, MISO_LENGTH)
_V_CON = _vandermonde(CONSTRAINT_GRID, MISO_LENGTH)
_V_THESIS = _vandermonde(THESIS_GRID, MISO_LENGTH)


def abs2_on_grid(p: Array, vander: Array) -> Array:
    """``|p(jω)|²`` on a fixed grid as one mat-vec: ``V @ coeffs_x(|p|²)``.

    ``coeffs_x`` are the coefficients in ``x = (ω/SURROGATE_SCALE)²`` (`_poly.abs2_in_x`);
    p (..., L) -> (..., n). Fast (a matmul under vmap), accurate to ~1e-12 relative
    away from jω-axis zeros: good for the surrogate, not used for certificates.
    """
    a = poly.abs2_in_x(poly.scale_variable(p, SURROGATE_SCALE))
    return jnp.einsum("nk,...k->...n", vander[:, : a.shape[-1]], a)


THESIS_DIM = 2
FREE_DIM = 5


class Problem(NamedTuple):
    """One optimisation problem; every field is an array, so Problems vmap.

    ``variant`` is an integer array (0..4); ``free`` selects the free set
    (static: it changes the dimension, so it is a Python bool).

    ``plant`` is the design plant: the thesis rules (3.26), (3.27) and m = (m/M) M
    read it. ``plants`` (leaves of shape (P,)) is an optional plant set for robust
    tuning: then every objective is the worst case over the set,
    ``max_p ‖[w_N N, D]‖∞(plant_p)``, and the impedance constraint must hold on
    every plant. ``plants=None`` (nominal) evaluates on ``plant`` alone.

    ``sensors`` selects the noise model: None is the thesis's SISO model (3.19)
    with objective ``[w_N N, D]``; a `Sensors` (stored as `SensorArrays` by
    `make_problems`, so every sensor configuration shares one compilation) is the
    MISO implementation loop
    (`_miso`) with objective ``[w_N u/n_q, w_N u/n_θ, u/τ_ext]``, its characteristic
    polynomial χ for stability and its own link impedance for the constraint.
    """

    variant: Array
    plant: Plant
    ref: Reference
    weight: Weight
    band: Array
    plants: Plant | None = None
    sensors: SensorArrays | Sensors | None = None


def problem_row(problem: Problem, c: Controller, plant: Plant) -> Rational:
    """The objective row of the problem's noise model on ``plant``."""
    if problem.sensors is None:
        return objective_row(problem.variant, c, plant, problem.weight)
    return miso_objective_row(problem.variant, c, plant, problem.weight, problem.sensors)


def problem_characteristic(problem: Problem, c: Controller, plant: Plant) -> Array:
    """The closed-loop characteristic polynomial: P (SISO) or χ (MISO)."""
    if problem.sensors is None:
        return closed_loop(problem.variant, c, plant).P
    return miso_loop(problem.variant, c, plant, problem.sensors).chi


def problem_z_over_zv(problem: Problem, c: Controller, plant: Plant) -> Rational:
    """``Z/Z_V`` of the problem's loop on ``plant``, the factor s cancelled by hand."""
    if problem.sensors is None:
        return transfer_functions(problem.variant, c, plant, problem.ref)["Z_over_ZV"]
    return miso_transfer_functions(problem.variant, c, plant, problem.ref, problem.sensors)["Z_over_ZV"]


def over_plants(problem: Problem, fn):
    """``fn(plant)`` on the nominal plant, or stacked over ``problem.plants`` (leading axis P)."""
    if problem.plants is None:
        return fn(problem.plant)
    return jax.vmap(fn)(problem.plants)


def plant_count(problem: Problem) -> int:
    """P, the size of the evaluation plant set (1 for a nominal problem)."""
    return 1 if problem.plants is None else int(jnp.shape(problem.plants.K)[-1])


def active_mask(variant: Array, free: bool) -> Array:
    """1 for the decision entries the variant uses, 0 for frozen ones."""
    v = jnp.asarray(variant)
    if not free:
        return jnp.stack([jnp.where(v == 0, 0.0, 1.0), jnp.where((v == 2) | (v == 4), 1.0, 0.0)])
    has_km = jnp.where(v == 0, 0.0, 1.0)
    has_m = jnp.where((v == 2) | (v == 4), 1.0, 0.0)
    return jnp.stack([1.0, has_km, 1.0, 1.0, has_m])


def controller_from_z(problem: Problem, z: Array, free: bool) -> Controller:
    """Physical controller for log-parameters z."""
    theta = jnp.exp(z)
    if not free:
        return from_thesis(problem.variant, theta, problem.plant, problem.ref)
    return Controller(*(theta[i] for i in range(FREE_DIM)))


def default_free_z(problem: Problem, theta_thesis: Array) -> Array:
    """Free-set log-parameters equal to a thesis-set point (for starts and comparisons)."""
    c = from_thesis(problem.variant, theta_thesis, problem.plant, problem.ref)
    km = jnp.where(c.Km > 0, c.Km, 1.0)
    m = jnp.where(c.m > 0, c.m, 1.0)
    return jnp.log(jnp.stack([c.Kq, km, c.Dq, c.Deta, m]))


def log_gain_grid(problem: Problem, c: Controller, omega: Array) -> tuple[Array, Array]:
    """``log σ̄`` of ``[w_N N, D]`` on ``omega`` and at ω → ∞."""
    row = problem_row(problem, c, problem.plant)
    vals = freqresp(row, omega)  # (rows, n)
    log_g = 0.5 * jnp.log(jnp.sum(jnp.abs(vals) ** 2, axis=0))
    w_ref = reference_frequency(row.den)
    num_s = poly.scale_variable(row.num, w_ref)
    den_s = poly.scale_variable(row.den, w_ref)
    lim = jax.vmap(lambda n: poly.limit_at_infinity(n, den_s))(num_s)
    return log_g, 0.5 * jnp.log(jnp.sum(lim**2))


def impedance_db(problem: Problem, c: Controller, omega: Array) -> Array:
    """``20 log10 |Z/Z_V|`` of controller c on ``problem.plant`` at omega."""
    zr = problem_z_over_zv(problem, c, problem.plant)
    return 20.0 * jnp.log10(jnp.abs(freqresp(zr, omega)))


def routh_barrier(P: Array, weight: float = 1e-4) -> Array:
    """Stability barrier ``-weight Σ log(Routh first-column entries)`` of P.

    Finite and smooth inside the Hurwitz region, growing without bound at its
    edge; outside it a constant 1e3 (with zero gradient) marks the point as bad.
    """
    first, valid = routh_first_column(P, SURROGATE_SCALE)  # fixed scale: exact gradients
    inside = jnp.all(jnp.where(valid, first > 0, True))
    logs = jnp.where(valid, jnp.log(jnp.where(valid & (first > 0), first, 1.0)), 0.0)
    return jnp.where(inside, -weight * jnp.sum(logs), 1e3)


class SurrogateConfig(NamedTuple):
    """Temperatures and penalty weights (arrays so they can be annealed inside jit)."""

    tau: Array = 0.05  # objective soft-max temperature [log units]
    tau_c: Array = 0.3  # constraint soft-max temperature [dB]
    rho: Array = 30.0  # penalty weight [1/dB²]
    delta: Array = 0.02  # safety offset [dB]


def soft_objective(problem: Problem, c: Controller, tau: Array) -> Array:
    """``J_τ``: soft-max of ``log σ̄`` over `OBJECTIVE_GRID` and ω → ∞ (module docstring).

    With a plant set the soft-max runs over every (plant, ω) pair, so it tends to
    ``log max_p max_ω σ̄_p`` as τ → 0.
    """

    def terms(plant):
        row = problem_row(problem, c, plant)
        gain2 = jnp.sum(abs2_on_grid(row.num, _V_OBJ), axis=0) / abs2_on_grid(row.den, _V_OBJ)
        lim = jax.vmap(lambda n: poly.limit_at_infinity(n, row.den))(row.num)
        return 0.5 * jnp.log(jnp.concatenate([gain2, jnp.sum(lim**2)[None]]))

    return tau * jax.nn.logsumexp(over_plants(problem, terms).reshape(-1) / tau)


def _impedance_db_on_grid(problem: Problem, c: Controller, vander: Array) -> Array:
    """``20 log10|Z/Z_V|`` on a fixed Vandermonde grid, every plant of the set, flattened: (P·n,)."""

    def ratio_db(plant):
        zr = problem_z_over_zv(problem, c, plant)
        return 10.0 / jnp.log(10.0) * jnp.log(abs2_on_grid(zr.num, vander) / abs2_on_grid(zr.den, vander))

    return over_plants(problem, ratio_db).reshape(-1)


def soft_margin(problem: Problem, c: Controller, tau_c: Array) -> Array:
    """``C_τc``: soft-max of ``±20 log10|Z/Z_V|`` over `CONSTRAINT_GRID` (and plants), minus the band [dB]."""

    r = _impedance_db_on_grid(problem, c, _V_CON)
    return tau_c * jax.nn.logsumexp(jnp.concatenate([r, -r]) / tau_c) - problem.band


def surrogate(problem: Problem, z: Array, free: bool, cfg: SurrogateConfig) -> Array:
    """Penalised smooth surrogate ``J_τ + ρ max(0, C_τc + δ)² + barrier``; scalar (barrier summed over plants)."""
    c = controller_from_z(problem, z, free)
    violation = jnp.maximum(soft_margin(problem, c, cfg.tau_c) + cfg.delta, 0.0)
    barrier = over_plants(problem, lambda plant: routh_barrier(problem_characteristic(problem, c, plant)))
    return soft_objective(problem, c, cfg.tau) + cfg.rho * violation**2 + jnp.sum(barrier)


def plant_objectives(problem: Problem, z: Array, free: bool) -> Array:
    """Exact ``‖[w_N N, D]‖∞`` of one controller on each plant: () nominal, (P,) with a plant set."""
    c = controller_from_z(problem, z, free)

    def one(plant):
        row = problem_row(problem, c, plant)
        return hinf_norm(row.num, row.den).value

    return over_plants(problem, one)


def exact_objective(problem: Problem, z: Array, free: bool) -> Array:
    """Exact (worst-case) ``max_p ‖[w_N N, D]‖∞`` (inf if unstable/improper); envelope-theorem gradient."""
    return jnp.max(plant_objectives(problem, z, free))


#: plant soft-max temperature of the robust polish [log units]: its bias is at most
#: ROBUST_TAU · log P relative, which is also the local check's tolerance there
ROBUST_TAU = 1e-5


def polish_log_objective(problem: Problem, z: Array, free: bool) -> Array:
    """``log J`` for the exact polish: ``log ‖·‖∞`` nominal; with a plant set the smooth
    ``τ log Σ_p exp(log J_p / τ)`` (τ = `ROBUST_TAU`), whose kinks at plant ties are rounded."""
    logs = jnp.log(plant_objectives(problem, z, free))
    if problem.plants is None:
        return logs
    return ROBUST_TAU * jax.nn.logsumexp(logs / ROBUST_TAU)


def fast_impedance_db(problem: Problem, z: Array, free: bool) -> Array:
    """``20 log10|Z/Z_V|`` on the full thesis grid (all plants, flattened) through the Vandermonde evaluation."""
    return _impedance_db_on_grid(problem, controller_from_z(problem, z, free), _V_THESIS)


def fast_grid_margin(problem: Problem, z: Array, free: bool) -> Array:
    """`grid_margin` through the Vandermonde evaluation (~1e-11 dB from the exact one).

    Used inside the polish loop; every reported margin comes from `grid_margin`.
    """
    return jnp.max(jnp.abs(fast_impedance_db(problem, z, free))) - problem.band


def plant_margins(problem: Problem, z: Array, free: bool) -> Array:
    """Exact thesis-grid impedance margin ``max_k |r_k| - band`` [dB] on each plant: () or (P,)."""
    c = controller_from_z(problem, z, free)

    def one(plant):
        r = impedance_db(problem._replace(plant=plant), c, jnp.asarray(THESIS_GRID))
        return jnp.max(jnp.abs(r)) - problem.band

    return over_plants(problem, one)


def grid_margin(problem: Problem, z: Array, free: bool) -> Array:
    """Exact thesis-grid impedance margin, worst over the plant set [dB] (subgradient at the argmax)."""
    return jnp.max(plant_margins(problem, z, free))
