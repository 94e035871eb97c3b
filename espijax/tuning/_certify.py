"""The certificate: exact figures of a point, from the exact machinery only.

``certified = stable & margin <= 0 & finite H∞`` on every plant of the problem:
stability by the Routh–Hurwitz test of the characteristic polynomial, the grid
margin on the full thesis grid through `freqresp`, and H∞ by the exact peak
search. With a plant set ``hinf`` and ``peak_frequency`` are the worst plant's.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .._aot import kernel, outside_trace
from ..model import (
    Controller,
    Plant,
    Reference,
    Sampling,
    Sensors,
    Weight,
    check_controller,
    check_problem,
    check_sampling,
    check_variant,
    physical_frequency,
)
from ..response import hinf_norm, is_hurwitz
from ._exact import loop_margin
from ._problem import Problem, active_mask, controller_from_z, make_problems, over_plants, problem_loop, select

Array = jax.Array

#: points per problem in one compiled certification call (one shape for starts and clusters)
CERTIFY_CHUNK = 64


class Certificate(NamedTuple):
    """Exact figures of a point: ``certified = stable & margin <= 0 & finite hinf``.

    Parameters
    ----------
    hinf : array
        J = ‖[w_N N, D]‖∞ by the exact peak search (the worst plant's over a plant set).
    peak_frequency : array
        Where J is attained [rad/s] (inf: the limit ω → ∞).
    margin_db : array
        The band excess on the thesis grid, max_ω |20 log10 |Z/Z_V|| − band [dB] (≤ 0 inside).
    stable : array of bool
        Routh–Hurwitz stability of the closed loop (on every plant).
    certified : array of bool
        stable, inside the band and J finite (on every plant).

    Raises
    ------
    Nothing.
    """

    hinf: Array
    peak_frequency: Array
    margin_db: Array
    stable: Array
    certified: Array


def plant_certificates(problem: Problem, z: Array, free: bool) -> Certificate:
    """`Certificate` of one controller on each plant: leaves () nominal, (P,) with a plant set.

    Parameters
    ----------
    problem : Problem
        One variant's problem.
    z : array (dim,)
        Log-parameters.
    free : bool
        Whether ``z`` is of the free set.

    Returns
    -------
    Certificate
        Per plant: leaves of shape () or (P,).

    Raises
    ------
    Nothing.
    """
    c = controller_from_z(problem, z, free)
    finite_z = jnp.all(jnp.isfinite(z))

    def one(plant):
        lp = problem_loop(problem, c, plant)
        pk = hinf_norm(lp.row.num, lp.row.den)
        # the sampled model's peak is found on the w axis: report its physical frequency (∞ ↦ Nyquist)
        freq = pk.frequency if problem.sampling is None else physical_frequency(problem.sampling.period, pk.frequency)
        return pk.value, freq, loop_margin(problem, plant, lp.z_over_zv), is_hurwitz(lp.characteristic)

    hinf, freq, margin, stable = over_plants(problem, one)
    # NaN compares False, so a NaN margin or H∞ is never certified
    ok = stable & (margin <= 0) & jnp.isfinite(hinf) & finite_z
    return Certificate(hinf, freq, margin, stable, ok)


def certify(problem: Problem, z: Array, free: bool) -> Certificate:
    """Certificate of log-parameters z (exact machinery only); worst case over a plant set.

    ``certified = stable & margin <= 0 & finite H∞`` on every plant; ``hinf`` and
    ``peak_frequency`` are those of the worst plant. Called with concrete arrays it runs
    as one compiled program (eagerly, each of its operations compiled its own: ~70 at a first call);
    inside a trace it is inlined.

    Parameters
    ----------
    problem : Problem
        One variant's problem (`make_problems`, `select`).
    z : array (dim,)
        Log-parameters: log θ of the thesis set (dim 2) or of the free set (dim 5).
    free : bool
        Whether ``z`` is of the free set.

    Returns
    -------
    Certificate
        The exact figures; a non-finite z is never certified.

    Raises
    ------
    Nothing: a bad point is a point that is not certified.
    """
    if outside_trace(problem, z):
        return _certify_compiled(problem, z, free)
    return _certify_traced(problem, z, free)


def _certify_traced(problem: Problem, z: Array, free: bool) -> Certificate:
    per = plant_certificates(problem, z, free)
    if problem.plants is None:
        return per
    worst = jnp.argmax(jnp.where(jnp.isnan(per.hinf), jnp.inf, per.hinf))
    return Certificate(
        hinf=jnp.where(jnp.any(jnp.isnan(per.hinf)), jnp.nan, per.hinf[worst]),
        peak_frequency=per.peak_frequency[worst],
        margin_db=jnp.max(per.margin_db),
        stable=jnp.all(per.stable),
        certified=jnp.all(per.certified),
    )


_certify_compiled = jax.jit(_certify_traced, static_argnums=2)


def certify_controller(
    variant: int,
    c: Controller,
    plant: Plant = Plant(),
    ref: Reference = Reference(),
    weight: Weight = Weight(),
    band: float = 6.0,
    sensors: Sensors | None = None,
    plants: Plant | None = None,
    sampling: Sampling | None = None,
) -> Certificate:
    """`certify` a physical controller (floats): the SISO or, with ``sensors``, the MISO loop;
    with ``sampling`` too, the sampled loop (``peak_frequency`` then physical, ≤ π·rate).

    Entries the variant does not use (K_m of ESπ0, m of ESπ1/3) are ignored, so
    they may be 0. Concrete input is checked first (`InputError`): the elements the
    variant uses, the plant, reference, weight and band positive and finite.

    Parameters
    ----------
    variant : int
        The ESπ variant 0..4.
    c : Controller
        The physical parameters.
    plant : Plant
        The plant (default: the thesis's).
    ref : Reference
        The ESπV reference (default Kv = 200 N m/rad, ζ = 0.7).
    weight : Weight
        The noise weight (default KN = 150, wc = 100 rad/s).
    band : float
        The impedance band [dB] (default 6).
    sensors : Sensors or None
        The MISO loop's sensor set; None (default): the SISO loop (3.19).
    plants : Plant or None
        A plant set (leaves (P,)): the worst case over it; None: ``plant`` alone.
    sampling : Sampling or None
        With ``sensors``: the sampled loop at this rate and delay (`Sampling`); None (default): continuous.

    Returns
    -------
    Certificate
        Python floats and bools.

    Raises
    ------
    InputError
        A variant outside 0..4, a used element, plant, reference, weight or band value that is not positive
        and finite.
    """
    variant = check_variant(variant)
    check_controller(variant, c)
    check_problem(plant, ref, weight, band)
    if sampling is not None:
        check_sampling(sampling, sensors, [variant])
    problem = select(make_problems([variant], plant, ref, weight, band, plants, sensors, sampling), 0)
    used = np.asarray(active_mask(variant, True)) > 0
    # log of each used entry; a used entry that is not positive (or NaN) gives NaN: never certified
    z = [(math.log(x) if x > 0 else math.nan) if u else 0.0 for x, u in zip(map(float, c), used, strict=True)]
    cert = certify(problem, np.asarray(z), True)
    return Certificate(float(cert.hinf), float(cert.peak_frequency), float(cert.margin_db), *map(bool, cert[3:]))


@kernel(static_argnums=(0,))
def certify_chunk(free: bool, problems: Problem, z: Array) -> Certificate:
    """`certify` over problems (V,) × points z (V, n, dim), one compiled call.

    Parameters
    ----------
    free : bool
        Whether z is of the free set (static).
    problems : Problem
        The stacked problems (V,).
    z : array (V, n, dim)
        The points.

    Returns
    -------
    Certificate
        Leaves (V, n).

    Raises
    ------
    Nothing.
    """
    one = lambda p, zz: certify(p, zz, free)  # noqa: E731
    return jax.vmap(jax.vmap(one, in_axes=(None, 0)), in_axes=(0, 0))(problems, z)


def prefetch_certify(free: bool, problems: Problem, dim: int):
    """Compile `certify_batch`'s chunk program for problems (V,) on the background thread
    (`espijax.Kernel.prefetch`: its future, or None)."""
    V = np.shape(problems.variant)[0]
    return certify_chunk.prefetch(free, problems, jax.ShapeDtypeStruct((V, CERTIFY_CHUNK, dim), np.float64))


def certify_batch(free: bool, problems: Problem, z) -> Certificate:
    """`certify` over z (V, n, dim), in chunks of `CERTIFY_CHUNK` points (padded by repetition).

    Runs on this process's default device and returns numpy arrays (with several
    processes every process certifies every point: the inputs are replicated).

    Parameters
    ----------
    free : bool
        Whether ``z`` is of the free set.
    problems : Problem
        The stacked problems of V variants (`make_problems`).
    z : array (V, n, dim)
        Log-parameters of n points per variant.

    Returns
    -------
    Certificate
        numpy arrays of shape (V, n).

    Raises
    ------
    Nothing: a bad point is a point that is not certified.
    """
    z = np.asarray(z)
    n = z.shape[1]
    pad = -n % CERTIFY_CHUNK
    # on the host: slicing a device array at a new offset would compile a program of its own
    zp = np.concatenate([z, np.broadcast_to(z[:, :1], (z.shape[0], pad, z.shape[2]))], axis=1)
    parts = [certify_chunk(free, problems, zp[:, i : i + CERTIFY_CHUNK]) for i in range(0, n + pad, CERTIFY_CHUNK)]
    return jax.tree.map(lambda *a: np.concatenate([np.asarray(x) for x in a], axis=1)[:, :n], *parts)
