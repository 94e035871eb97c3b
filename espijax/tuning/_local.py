"""The local check: is a certified point a local optimum? Feasible-descent probes around it.

Probes ``z + r d`` for ±unit and random unit directions d in the active
subspace, each first restored onto the active grid constraints (`restore`), so
a descent along a curved constraint boundary is seen. ``verified`` when no
feasible probe improves the exact objective by more than the tolerance.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import numpy as np

from .._aot import kernel
from .._random import normal
from ._exact import ROBUST_TAU, exact_objective, grid_margin
from ._polish import restore
from ._problem import Problem, active_mask, plant_count

Array = jax.Array

_exact_objective = jax.jit(exact_objective, static_argnums=2)


# 40 probes, once per optimum: XLA's level 0 (measured: compile 1.2 s against 2.8 s, +0.1 s of run)
@kernel(static_argnums=(0,), cpu_options={"xla_backend_optimization_level": 0})
def probe_batch(free: bool, problem: Problem, z: Array) -> tuple[Array, Array, Array]:
    """Exact ``(J, grid margin, restored point)`` at each probe z (n, dim), each first restored onto the
    active constraints."""

    def f(zz):
        zz = restore(problem, zz, free, iters=3)  # probe along the active constraint too
        return exact_objective(problem, zz, free), grid_margin(problem, zz, free), zz

    return jax.vmap(f)(z)


def _probe_count(size: int, n_random: int, radii) -> int:
    """Probes of `local_check`: ± the active unit directions and as many random ones as there are
    frozen unit ones, ``n_random + 2·size`` per radius, the same for every variant."""
    return len(radii) * (n_random + 2 * size)


def prefetch_local_check(problem: Problem, free: bool, n_random: int = 16, radii=(1e-3, 1e-5)):
    """Compile `local_check`'s probe program for one problem on the background thread
    (`espijax.Kernel.prefetch`: its future, or None)."""
    size = np.size(active_mask(np.int64(0), free))
    probes = jax.ShapeDtypeStruct((_probe_count(size, n_random, radii), size), np.float64)
    return probe_batch.prefetch(free, problem, probes)


@dataclasses.dataclass(frozen=True)
class LocalCheck:
    """Feasible-descent probe around an optimum (``verified``: no feasible probe is better).

    Parameters
    ----------
    probes : int
        Probes evaluated.
    feasible_probes : int
        Probes inside the band and stable.
    best_relative_improvement : float
        (J* − min feasible J_probe)/J*; ≤ the tolerance when verified.
    radii : tuple of float
        The probe radii in log-parameter space.
    verified : bool
        No feasible probe is better than the tolerance.
    polish_rounds : int
        Further polishes made from the best probe after a failed check.
    reason : str or None
        Why the check is not verified after those rounds (None: verified).
    best_point : array or None
        The best feasible probe's log-parameters (None: none better).

    Raises
    ------
    Nothing.
    """

    probes: int
    feasible_probes: int
    best_relative_improvement: float  # (J* - min feasible J_probe)/J*, <= tol when verified
    radii: tuple[float, ...]
    verified: bool
    #: further polishes the point had after a first check found a better feasible probe (`repolish`)
    polish_rounds: int = 0
    #: why the point is not verified where it is not (None where it is)
    reason: str | None = None
    #: the best feasible probe (dim,), restored onto the active constraints, where it beats the point
    #: (None otherwise; not in the JSON): where `repolish` starts its next polish
    best_point: np.ndarray | None = dataclasses.field(default=None, compare=False, repr=False)

    def to_json(self) -> dict:
        return {k: v for k, v in dataclasses.asdict(self).items() if k != "best_point"}


def local_check(
    problem: Problem,
    z: np.ndarray,
    free: bool,
    key: Array,
    n_random: int = 16,
    radii=(1e-3, 1e-5),
    tol: float | None = None,
    objective: float | None = None,
) -> LocalCheck:
    """Probe ``z + r d`` for ±unit and random unit directions d in the active subspace.

    Each probe is first restored onto the active constraint (`restore`), so a
    descent along a curved constraint boundary is seen, not only descent into
    the interior. ``objective`` is the exact J(z) where the caller has it (its
    certificate). ``tol`` defaults to 1e-9 relative, and to ``ROBUST_TAU · log P``
    for a plant set (the bias of the smoothed worst case the polish minimises).

    Parameters
    ----------
    problem : Problem
        One variant's problem.
    z : numpy.ndarray (dim,)
        The optimum's log-parameters.
    free : bool
        Whether ``z`` is of the free set.
    key : array
        The threefry key of the random directions (`espijax._random.prng_key`).
    n_random : int
        Random directions besides the ±unit ones (default 16).
    radii : tuple of float
        Probe radii in log space (default (1e-3, 1e-5)).
    tol : float or None
        The relative improvement tolerated (None: as above).
    objective : float or None
        J(z) where known (None: computed).

    Returns
    -------
    LocalCheck
        The probe counts, the best relative improvement and the verdict.

    Raises
    ------
    Nothing: a probe that cannot be evaluated is infeasible.
    """
    if tol is None:
        tol = 1e-9 + ROBUST_TAU * math.log(plant_count(problem))  # log 1 = 0 for a nominal problem
    mask = np.asarray(active_mask(problem.variant, free))
    dims = np.flatnonzero(mask)
    eye = np.eye(mask.size)[dims]
    # as many random directions as frozen unit ones: one probe count (one compilation) for all variants
    rnd = normal(key, (n_random + 2 * (mask.size - dims.size), mask.size)) * mask
    rnd /= np.linalg.norm(rnd, axis=1, keepdims=True) + 1e-300
    dirs = np.concatenate([eye, -eye, rnd])
    pts = np.concatenate([z + r * dirs for r in radii])
    J, g, restored = probe_batch(free, problem, pts)
    J0 = float(objective if objective is not None else _exact_objective(problem, np.asarray(z), free))
    J, g = np.asarray(J), np.asarray(g)
    feasible = (g <= 0) & np.isfinite(J)
    best = float(np.min(J[feasible])) if feasible.any() else math.inf
    improvement = (J0 - best) / J0 if feasible.any() else -math.inf
    point = np.asarray(restored)[np.flatnonzero(feasible & (J == best))[0]] if improvement > 0 else None
    verified = bool(improvement <= tol)
    return LocalCheck(int(pts.shape[0]), int(feasible.sum()), improvement, tuple(radii), verified, best_point=point)
