"""The optimisation problem: what is tuned (log-parameters z) on which loop, plants and band.

Decision vector ``z = log θ`` (positivity by construction):

- thesis set: ``θ = (p1, p2)`` with p1 = X (ESπ1/2) or K_m (ESπ3/4), p2 = m/M;
- free set:   ``θ = (K_q, K_m, D_q, D_η, m)``.

Entries a variant does not use are frozen by `active_mask`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..model import (
    Controller,
    Loop,
    Plant,
    Reference,
    Sampling,
    SamplingArrays,
    SensorArrays,
    Sensors,
    Weight,
    build_loop,
    sampling_arrays,
    sensor_arrays,
    thesis_controller,
)

Array = jax.Array

THESIS_DIM = 2
FREE_DIM = 5


class Problem(NamedTuple):
    """One optimisation problem; every field is an array, so Problems vmap.

    ``variant`` is an integer array (0..4). Whether z is the thesis or the free
    set is static (it changes the dimension) and passed beside the problem.

    ``plant`` is the design plant: the thesis rules (3.26), (3.27) and m = (m/M) M
    read it. ``plants`` (leaves of shape (P,)) is an optional plant set for robust
    tuning: then every objective is the worst case over the set,
    ``max_p ‖[w_N N, D]‖∞(plant_p)``, and the impedance constraint must hold on
    every plant. ``plants=None`` (nominal) evaluates on ``plant`` alone.

    ``sensors`` selects the noise model (`build_loop`): None is the thesis's SISO
    model (3.19); `SensorArrays` (as `make_problems` stores them, so every sensor
    configuration shares one compilation) the MISO implementation loop; with ``sampling``
    (`SamplingArrays`, needs sensors) the sampled loop, whose band is read at the physical
    frequencies of the grid (`band_db`).

    Parameters
    ----------
    variant : array of int
        0..4 (traced in a batch).
    plant : Plant
        The design plant.
    ref : Reference
        The ESπV reference.
    weight : Weight
        The noise weight.
    band : array
        The band [dB].
    plants : Plant or None
        The plant set (leaves (P,)) or None.
    sensors : SensorArrays or Sensors or None
        The MISO sensors, or None (SISO).
    sampling : Sampling or None
        The sampled model (`SamplingArrays` or `Sampling`: rate, delay, discretisation; needs sensors) or None.

    Raises
    ------
    Nothing.
    """

    variant: Array
    plant: Plant
    ref: Reference
    weight: Weight
    band: Array
    plants: Plant | None = None
    sensors: SensorArrays | Sensors | None = None
    sampling: SamplingArrays | None = None


def problem_loop(problem: Problem, c: Controller, plant: Plant) -> Loop:
    """The closed `Loop` of controller c on ``plant`` under the problem's noise model.

    Parameters
    ----------
    problem : Problem
        The problem (its variant, reference, weight and noise model).
    c : Controller
        The physical parameters.
    plant : Plant
        The plant the loop is closed on.

    Returns
    -------
    Loop
        The objective row, the characteristic polynomial and Z/Z_V (`build_loop`).

    Raises
    ------
    Nothing.
    """
    return build_loop(problem.variant, c, plant, problem.ref, problem.weight, problem.sensors, problem.sampling)


def over_plants(problem: Problem, fn: Callable[[Plant], object]):
    """``fn(plant)`` on the nominal plant, or stacked over ``problem.plants`` (leading axis P).

    Parameters
    ----------
    problem : Problem
        The problem.
    fn : callable
        Plant -> pytree.

    Returns
    -------
    pytree
        ``fn(problem.plant)``, or its values over the set stacked on a leading axis P.

    Raises
    ------
    Nothing.
    """
    if problem.plants is None:
        return fn(problem.plant)
    return jax.vmap(fn)(problem.plants)


def plant_count(problem: Problem) -> int:
    """P, the size of the evaluation plant set (1 for a nominal problem).

    Parameters
    ----------
    problem : Problem
        The problem.

    Returns
    -------
    int
        P (1 for a nominal problem).

    Raises
    ------
    Nothing.
    """
    return 1 if problem.plants is None else int(jnp.shape(problem.plants.K)[-1])


def _array_module(*trees):
    """numpy where every leaf is concrete host data, else jax.numpy: concrete problems and points
    (the run driver's) are then computed on the host, with the same IEEE operations and no compilation."""
    return jnp if any(isinstance(x, jax.Array) for x in jax.tree.leaves(trees)) else np


def active_mask(variant: Array, free: bool) -> Array:
    """1 for the decision entries the variant uses, 0 for frozen ones.

    Parameters
    ----------
    variant : array of int
        The variant (may be traced).
    free : bool
        The free set (dim 5) or the thesis set (dim 2).

    Returns
    -------
    array (dim,)
        1.0 where the variant uses the entry, else 0.0.

    Raises
    ------
    Nothing.
    """
    xp = _array_module(variant)
    v = xp.asarray(variant)
    has_km = xp.where(v == 0, 0.0, 1.0)
    has_m = xp.where((v == 2) | (v == 4), 1.0, 0.0)
    if not free:
        return xp.stack([has_km, has_m])
    one = xp.ones_like(has_km)
    return xp.stack([one, has_km, one, one, has_m])


def controller_from_z(problem: Problem, z: Array, free: bool) -> Controller:
    """Physical controller for log-parameters z.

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
    Controller
        exp(z) through the thesis rules (thesis set) or directly (free set), on the design plant.

    Raises
    ------
    Nothing.
    """
    xp = _array_module(problem, z)
    theta = xp.exp(z)
    if not free:
        return thesis_controller(problem.variant, theta, problem.plant, problem.ref, xp=xp)
    return Controller(*(theta[i] for i in range(FREE_DIM)))


def make_problems(
    variants: list[int],
    plant: Plant = Plant(),
    ref: Reference = Reference(),
    weight: Weight = Weight(),
    band: float = 6.0,
    plants: Plant | None = None,
    sensors: Sensors | None = None,
    sampling: Sampling | None = None,
) -> Problem:
    """One `Problem` per variant (leading axis V), strongly typed float64 leaves.

    ``plants`` (leaves (P,)) makes every problem robust over that plant set;
    ``sensors`` switches to the MISO noise model, ``sampling`` (with sensors) to the sampled one (`Problem`).

    Parameters
    ----------
    variants : list of int
        The variants, each 0..4.
    plant : Plant
        The design plant (default: the thesis's).
    ref : Reference
        The ESπV reference.
    weight : Weight
        The noise weight.
    band : float
        The band [dB] (default 6).
    plants : Plant or None
        The plant set (None: nominal).
    sensors : Sensors or None
        The MISO sensors (None: SISO).
    sampling : Sampling or None
        None, or the sampled model (`Sampling`: rate, delay, discretisation; needs sensors).

    Returns
    -------
    Problem
        Stacked, leading axis V.

    Raises
    ------
    Nothing.
    """
    if sampling is not None and sensors is None:
        raise ValueError("the sampled noise model runs the MISO law: give sensors")
    V = len(variants)
    # strongly typed host arrays: one compilation for all callers, and none to build them
    f64 = lambda x: np.full((V,), float(x), dtype=np.float64)  # noqa: E731
    if plants is not None:
        P = np.size(plants.K)  # a field given as one number (a damper left at 0) is the same on every plant
        plants = Plant(*(np.broadcast_to(np.asarray(x, dtype=np.float64), (V, P)) for x in plants))
    return Problem(
        variant=np.asarray(variants, dtype=np.int64),
        plant=Plant(*(f64(x) for x in plant)),
        ref=Reference(*(f64(x) for x in ref)),
        weight=Weight(*(f64(x) for x in weight)),
        band=f64(band),
        plants=plants,
        sensors=None if sensors is None else SensorArrays(*(f64(x) for x in sensor_arrays(sensors))),
        sampling=None if sampling is None else SamplingArrays(*(f64(x) for x in sampling_arrays(sampling))),
    )


def select(tree, i, j=None):
    """Entry ``i`` (or ``i, j``) of every leaf: one problem of a batch, one point of a certificate.

    Parameters
    ----------
    tree : pytree
        A batch (leading axes V[, n]).
    i : int
        The first index.
    j : int or None
        The second index (None: none).

    Returns
    -------
    pytree
        The same structure, one entry.

    Raises
    ------
    Nothing.
    """
    return jax.tree.map(lambda x: x[i] if j is None else x[i, j], tree)
