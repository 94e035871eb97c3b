"""The exact polish: projected gradient steps on ``log J`` along the active grid constraints.

From a surrogate end point, each step moves along ``-∇ log J`` (envelope-theorem
gradient of the exact objective) projected onto the null space of the active
grid constraints with positive multipliers, restores onto them by Newton steps
(``margin = -ε``), and is accepted only if the exact functions say so: feasible
and J smaller. The state is a `PolishState` pytree and a step a pure function
``state -> state``, run in a `jax.lax.while_loop` until the step length collapses
or a rejected trial repeats bit for bit (every later step would reject it again).
"""

from __future__ import annotations

import concurrent.futures
import os
from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .._aot import kernel, outside_trace
from ._exact import fast_impedance_db, grid_band_excess, polish_log_objective
from ._problem import Problem, active_mask

Array = jax.Array


class PolishState(NamedTuple):
    """The polish carry: the accepted point with its ``log J`` and ``∇ log J``, its grid values
    ``r_k`` (Vandermonde, dB) and their Jacobian (n, dim), and whether it violates the band, the
    step-length factor, the trial point the next step evaluates, whether that trial is the one
    just rejected, bit for bit (then every later step would reject it again: converged), and the
    step count (-1 before the start point has been evaluated).

    Parameters
    ----------
    z : array (dim,)
        The accepted point.
    step_scale : array
        The step-length factor.
    log_j, grad : array
        log J and ∇ log J there.
    impedance_db, impedance_jac : array
        The grid values r_k [dB] and their Jacobian (n, dim).
    infeasible : array of bool
        Whether it violates the band.
    trial : array (dim,)
        The point the next step evaluates.
    stalled : array of bool
        Whether the trial is the one just rejected.
    steps : array of int
        Steps so far (-1 before the start point is evaluated).

    Raises
    ------
    Nothing.
    """

    z: Array
    step_scale: Array
    log_j: Array
    grad: Array
    impedance_db: Array
    impedance_jac: Array
    infeasible: Array
    trial: Array
    stalled: Array
    steps: Array


#: the largest step-length factor (accepted steps grow it by 1.5). A cap of 64 polishes the thesis
#: set's 24 lanes in 1.5 s against 3.9 s, to the same optima, but stops the free-set ESπ4 at
#: 2.2212778 against 2.2209084 (measured), so the cap stays 4
MAX_STEP_SCALE = 4.0

#: the largest step-length factor of a further polish (`repolish`) of a point whose local check found
#: a better probe: there the projected gradient along a curved constraint can be ~1e-4 of the gradient,
#: and at `MAX_STEP_SCALE` every one of 400 accepted steps moved ~4e-6 (measured: ESπ2, ``--weight
#: KN=150,wc=20``, 1600 steps 1e-7 short of the optimum); rejected steps halve the factor as before
REPOLISH_STEP_SCALE = 4096.0

#: grid constraints within this many dB of the worst one count as active (polish, KKT sensitivity)
ACTIVE_TOL_DB = 1e-4


def active_grid_points(problem: Problem, z: Array, free: bool, tol: float = ACTIVE_TOL_DB):
    """The ``dim`` largest grid values of ``|r_k|`` (``r_k = 20 log10|Z/Z_V|(ω_k)``, Vandermonde
    evaluation): ``(vals, idx, sign, active)``, largest first; ``active`` marks those within
    ``tol`` dB of the worst. On the thesis grid an optimum is often a vertex of two
    neighbouring grid constraints (ESπ2: 40 and 41 rad/s)."""
    r = fast_impedance_db(problem, z, free)
    return _top_grid_points(r, z.shape[-1], tol)


def _top_grid_points(r: Array, dim: int, tol: float):
    a = jnp.abs(r)
    idx = jax.lax.stop_gradient(largest_indices(a, dim))
    vals = a[idx]
    return vals, idx, jnp.sign(r[idx]), vals >= vals[0] - tol


def largest_indices(a: Array, k: int) -> Array:
    """The indices of `jax.lax.top_k` ``(a, k)`` for a small static k: k passes of ``argmax``, each
    masking the one found (NaN first, ties by the lower index, as top_k). XLA:CPU's top_k sorted the
    whole thesis grid: 60 µs a call of the polish's ~1 ms step (measured)."""
    found = []
    for _ in range(k):
        i = jnp.argmax(a)
        found.append(i)
        a = a.at[i].set(-jnp.inf)
    return jnp.stack(found)


def _with_value(f: Callable) -> Callable:
    """``z -> (∂f/∂z, f(z))`` from one forward-mode pass (`jax.jacfwd` with the value as aux)."""
    return jax.jacfwd(lambda z: (lambda v: (v, v))(f(z)), has_aux=True)


def active_constraints(problem: Problem, z: Array, free: bool, tol: float = ACTIVE_TOL_DB):
    """The grid constraints of `active_grid_points` as functions of z.

    Returns ``(g, A, active, con)``: values ``g_i = |r_{k_i}| - band`` (largest
    first), their Jacobian ``A`` (dim, dim) w.r.t. z with frozen entries and
    inactive rows zeroed, the mask of active rows, and ``con(z) = g(z)``.

    Parameters
    ----------
    problem : Problem
        One variant's problem (`make_problems`, `select`): plant (or plant set), reference, weight, band.
    z : array (dim,)
        Log-parameters: log θ of the thesis set (dim 2) or of the free set (dim 5).
    free : bool
        Whether ``z`` is of the free set.
    tol : float
        How close to the band a grid point counts as active [dB] (default `ACTIVE_TOL_DB`).

    Returns
    -------
    tuple
        (g, A, active, con) as above.

    Raises
    ------
    Nothing.
    """
    # the grid values and their Jacobian in one forward pass; the rows of the top points are picked after
    dr, r = impedance_with_jacobian(problem, z, free)
    return constraints_at(problem, z, free, r, dr, tol)


def impedance_with_jacobian(problem: Problem, z: Array, free: bool) -> tuple[Array, Array]:
    """``(∂r/∂z, r)`` of the grid values ``r = fast_impedance_db(z)`` (n,), in one forward-mode pass."""
    return _with_value(lambda zz: fast_impedance_db(problem, zz, free))(z)


def constraints_at(problem: Problem, z: Array, free: bool, r: Array, dr: Array, tol: float = ACTIVE_TOL_DB):
    """`active_constraints` from the grid values ``r`` at z and their Jacobian ``dr``."""
    mask_z = active_mask(problem.variant, free)
    vals, idx, sign, active = _top_grid_points(r, z.shape[-1], tol)

    def con(zz):
        return sign * fast_impedance_db(problem, zz, free)[idx] - problem.band

    A = jnp.nan_to_num(sign[:, None] * dr[idx]) * mask_z[None, :] * active[:, None]
    return vals - problem.band, A, active, con


def restore(problem: Problem, z: Array, free: bool, iters: int = 2, eps: float = 1e-8) -> Array:
    """Least-norm Newton steps onto ``g_i(z) = -eps`` for all active grid constraints, where violated or near.

    Parameters
    ----------
    problem : Problem
        One variant's problem (`make_problems`, `select`): plant (or plant set), reference, weight, band.
    z : array (dim,)
        Log-parameters: log θ of the thesis set (dim 2) or of the free set (dim 5).
    free : bool
        Whether ``z`` is of the free set.
    iters : int
        Newton steps (default 2).
    eps : float
        The target distance inside the band [dB] (default 1e-8).

    Returns
    -------
    array (dim,)
        The restored point.

    Raises
    ------
    Nothing.
    """

    def body(_, z):
        g, A, active, _ = active_constraints(problem, z, free)
        rhs = jnp.where(active, g + eps, 0.0)
        step = -jnp.linalg.pinv(A, rtol=1e-10) @ rhs
        return jnp.where(g[0] > -eps, z + jnp.clip(jnp.nan_to_num(step), -0.1, 0.1), z)

    return jax.lax.fori_loop(0, iters, body, z)


def polish_step(
    problem: Problem, free: bool, max_scale: float = MAX_STEP_SCALE
) -> tuple[Callable[[Array], PolishState], Callable]:
    """``(init, step)``: ``init(z)`` is the first `PolishState`, ``step(state) -> state`` one exact step.

    A step evaluates the exact ``(log J, ∇ log J)`` and grid margin at the pending trial and
    accepts it if it is feasible and lowers ``J`` (from an infeasible point any feasible trial
    is progress; the first step accepts the start point itself). From the accepted point it
    then makes the next trial: a tangent step along ``-∇ log J`` projected onto the null space
    of the active grid constraints with positive multipliers ``λ = -A⁺ᵀ ∇ log J``, then Newton
    restoration (second-order correction). So the program holds one copy of the exact
    objective and its gradient, evaluated once per step. ``max_scale``: the largest step-length
    factor (`MAX_STEP_SCALE`; `REPOLISH_STEP_SCALE` for a point whose local check failed).

    Parameters
    ----------
    problem : Problem
        One variant's problem.
    free : bool
        Whether z is of the free set.
    max_scale : float
        The step-length cap (default `MAX_STEP_SCALE`; `REPOLISH_STEP_SCALE` after a failed local check).

    Returns
    -------
    tuple of callable
        ``(init, step)``.

    Raises
    ------
    Nothing.
    """
    base = 0.05
    mask = active_mask(problem.variant, free)
    value_and_grad = jax.value_and_grad(lambda z: polish_log_objective(problem, z, free))

    def next_trial(z: Array, t: Array, gJ: Array, r: Array, dr: Array) -> tuple[Array, Array]:
        g, A, active, con = constraints_at(problem, z, free, r, dr)
        near = g[0] > -1e-3
        lam = -jnp.linalg.pinv(A.T, rtol=1e-10) @ gJ
        keep = active & (lam > 0) & near
        Ak = A * keep[:, None]
        projector = jnp.eye(z.shape[-1]) - jnp.linalg.pinv(Ak, rtol=1e-10) @ Ak
        direction = -(projector @ gJ) * mask
        trial = z + t * base * direction

        # Newton onto the kept constraints from either side: they bind (λ > 0), so moving
        # onto them lowers J; this is what follows a vertex when the problem changes
        def onto(_, y):
            Ay, cy = _with_value(con)(y)
            Ay = jnp.nan_to_num(Ay) * mask[None, :] * keep[:, None]
            step = -jnp.linalg.pinv(Ay, rtol=1e-10) @ jnp.where(keep, cy + 1e-8, 0.0)
            return y + jnp.clip(jnp.nan_to_num(step), -0.1, 0.1)

        return restore(problem, jax.lax.fori_loop(0, 2, onto, trial), free), g[0] > 0

    def step(state: PolishState) -> PolishState:
        z, t, J, gJ = state.z, state.step_scale, state.log_j, state.grad
        J_t, gJ_t = value_and_grad(state.trial)
        dr_t, r_t = impedance_with_jacobian(problem, state.trial, free)
        g_t = grid_band_excess(r_t, problem.band)  # `fast_grid_margin` at the trial, from its values
        first = state.steps < 0
        ok = first | ((g_t <= 0) & jnp.isfinite(J_t) & ((J_t < J) | state.infeasible))
        pick = lambda new, old: jnp.where(ok, new, old)  # noqa: E731
        t = jnp.where(first, t, jnp.where(ok, jnp.minimum(t * 1.5, max_scale), t * 0.5))
        z, J, gJ = pick(state.trial, z), pick(J_t, J), pick(jnp.nan_to_num(gJ_t * mask), gJ)
        r, dr = pick(r_t, state.impedance_db), pick(dr_t, state.impedance_jac)
        trial, infeasible = next_trial(z, t, gJ, r, dr)
        stalled = ~ok & jnp.all(trial == state.trial)
        return PolishState(z, t, J, gJ, r, dr, infeasible, trial, stalled, state.steps + 1)

    def init(z: Array) -> PolishState:
        inf = jnp.asarray(jnp.inf, z.dtype)
        no = jnp.asarray(False)
        # the grid values are placeholders until the first step (which accepts the start point)
        r = jnp.zeros(jax.eval_shape(lambda: fast_impedance_db(problem, z, free)).shape, z.dtype)
        dr = jnp.zeros(r.shape + z.shape, z.dtype)
        yes, start = jnp.asarray(True), jnp.asarray(-1)
        return PolishState(z, jnp.asarray(1.0), inf, jnp.zeros_like(z), r, dr, yes, z, no, start)

    return init, step


def polish_threads() -> int:
    """Threads `polish_batch` runs its lanes on: the CPUs this process may use.

    Returns
    -------
    int
        ``len(os.sched_getaffinity(0))`` where the platform has it, else ``os.cpu_count()``, at least 1.

    Raises
    ------
    Nothing.
    """
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


#: the validity of a lane and its idle twin: a lane runs as the first of two, the second marked
#: invalid (no step), since XLA inlines a map of length one and that program ran the same lanes
#: 1.5x slower (3.0 s against 2.0 s)
_LANE_AND_IDLE_TWIN = np.array([[True, False]])


def prefetch_polish(free: bool, steps: int, problems: Problem, dim: int):
    """Compile `polish_batch`'s one-lane program for problems (V,) on the background thread
    (`espijax.Kernel.prefetch`: its future, or None)."""
    one = jax.tree.map(lambda a: jax.ShapeDtypeStruct((1, *np.shape(a)[1:]), np.asarray(a).dtype), problems)
    shape = _LANE_AND_IDLE_TWIN.shape
    z, valid = jax.ShapeDtypeStruct((*shape, dim), np.float64), jax.ShapeDtypeStruct(shape, np.bool_)
    return _polish_lanes.prefetch(free, steps, one, z, valid, MAX_STEP_SCALE)


def polish_batch(
    free: bool,
    steps: int,
    problems: Problem,
    z: Array,
    valid: Array | None = None,
    max_scale: float = MAX_STEP_SCALE,
) -> Array:
    """Polished points of problems (V,) × starts z (V, K, dim): at most ``steps`` steps each,
    stopping once the accepted step length has collapsed (converged).

    ``valid`` (V, K) bool, default all: a lane marked False is returned unchanged without a
    step (the run driver pads its cluster representatives to a fixed count with such lanes).

    Called with concrete arrays, the valid lanes run one per call of one compiled program, on
    `polish_threads` threads that each take the next lane (lanes need from ~25 to ~400 steps,
    and each is a serial loop of small operations that keeps one core busy; on this 2-core
    machine 24 lanes took 1.0-1.1 s against 1.9-2.2 s as one program), on one thread for a
    plant set (two of its programs at once deadlock in jaxlib's batched eigenvalue kernel);
    returns numpy. Each lane is its own while loop, so its result is the same bits in any batch
    (tests/test_optimize.py compares lanes with a plain while loop). Inside a trace: one program
    of all lanes. ``max_scale``: the step-length cap (`polish_step`; one program per value).

    Parameters
    ----------
    free : bool
        Whether z is of the free set.
    steps : int
        The most steps per lane.
    problems : Problem
        The stacked problems (V,).
    z : array (V, K, dim)
        The start points.
    valid : array (V, K) of bool or None
        The lanes to polish (None: all).
    max_scale : float
        The step-length cap (default `MAX_STEP_SCALE`; `REPOLISH_STEP_SCALE` after a failed local check).

    Returns
    -------
    numpy.ndarray (V, K, dim)
        The polished points.

    Raises
    ------
    Nothing.
    """
    valid = np.ones(np.shape(z)[:2], dtype=bool) if valid is None else valid
    max_scale = float(max_scale)
    if not outside_trace(problems, z, valid):
        return _polish_lanes(free, steps, problems, z, valid, max_scale)
    z, valid = np.asarray(z, dtype=np.float64), np.asarray(valid, dtype=bool)
    problems = jax.tree.map(np.asarray, problems)

    def polish(lane):
        v, k = lane
        one = jax.tree.map(lambda a: a[v : v + 1], problems)
        pair = np.broadcast_to(z[v, k], (*_LANE_AND_IDLE_TWIN.shape, z.shape[-1]))
        return np.asarray(_polish_lanes(free, steps, one, pair, _LANE_AND_IDLE_TWIN, max_scale))[0, 0]

    lanes = list(zip(*np.nonzero(valid), strict=True))
    out = z.copy()
    # a plant set's program batches LAPACK's eigenvalue kernel over the plants, which jaxlib splits
    # over XLA's intra-op thread pool and then waits for: two such programs at once took every pool
    # thread waiting and deadlocked (jax 0.10.2), so a plant set's lanes run one after another
    threads = 1 if problems.plants is not None else polish_threads()
    with concurrent.futures.ThreadPoolExecutor(max(1, min(threads, len(lanes)))) as pool:
        for (v, k), point in zip(lanes, pool.map(polish, lanes), strict=True):
            out[v, k] = point
    return out


# XLA's level 2, the default: level 0 compiled in 2.2 s of CPU against 5.1 s, but its lanes ran
# 1.3x as long and its points differed from level 2's in the 15th digit (measured)
@kernel(static_argnums=(0, 1, 5))
def _polish_lanes(
    free: bool, steps: int, problems: Problem, z: Array, valid: Array, max_scale: float = MAX_STEP_SCALE
) -> Array:
    """The polish of problems (V,) × starts z (V, K, dim) as one program: the V·K lanes one after
    another (`lax.map`), each in its own while loop. Lanes need from ~25 to ~400 steps; under
    `vmap` every lane would run as long as the slowest (measured: 5.6 s against 13.7 s on the
    quick study's 4 × 6 lanes)."""
    V, K, dim = z.shape

    def one(lane):
        problem, z0, ok = lane
        init, step = polish_step(problem, free, max_scale)
        keep_going = lambda s: ok & (s.steps < steps) & (s.step_scale > 1e-7) & ~s.stalled  # noqa: E731
        return jax.lax.while_loop(keep_going, step, init(z0)).z

    lanes = (jax.tree.map(lambda a: jnp.repeat(a, K, axis=0), problems), z.reshape(V * K, dim), valid.reshape(-1))
    return jax.lax.map(one, lanes).reshape(V, K, dim)
