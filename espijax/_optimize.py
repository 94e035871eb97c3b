"""Multi-start optimisation: surrogate descent (optax), exact polish, certification.

Pipeline for each variant (all variants and starts in one compiled call per stage):

1. starts ``z0 ~ U(box)`` in log space (`jax.random`);
2. surrogate stage: ``steps`` optax steps on `surrogate` with the temperatures
   annealed geometrically (``τ: 0.05 → 0.002``, ``τ_c: 0.3 → 0.01 dB``) — a
   pure step ``(z, state) -> (z, state)``;
3. every end point is certified exactly (`certify`: exact H∞, Routh–Hurwitz,
   grid margin) and the feasible ones are grouped into clusters;
4. exact polish of one representative per cluster: projected gradient steps on
   ``log ‖[w_N N, D]‖∞`` (envelope-theorem gradient) with the active grid
   constraint's gradient projected out, a Newton restoration onto
   ``margin = -ε``, and a backtracking acceptance test on the exact functions;
5. polished points are certified again, merged into distinct optima, and the
   best is probed for feasible descent (`local_check`).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from ._miso import SensorArrays, Sensors, sensor_arrays
from ._model import Controller, Plant, Reference, Variant, Weight
from ._params import THESIS_NAMES, merged_params
from ._peak import is_hurwitz
from ._surrogate import (
    FREE_DIM,
    ROBUST_TAU,
    THESIS_DIM,
    Problem,
    SurrogateConfig,
    active_mask,
    controller_from_z,
    exact_objective,
    fast_grid_margin,
    fast_impedance_db,
    grid_margin,
    over_plants,
    plant_count,
    plant_margins,
    polish_log_objective,
    surrogate,
)

Array = jax.Array

#: start boxes in the thesis set: p1 = X (ESπ1/2) or K_m [N m/rad] (ESπ3/4); p2 = m/M
THESIS_BOX = {"X": (0.5, 50.0), "Km": (300.0, 2e4), "m": (0.01, 2.0)}
#: start boxes in the free set: Kq, Km [N m/rad], Dq, Deta [N m s/rad], m [kg m²]
FREE_BOX = {
    "Kq": (50.0, 2000.0),
    "Km": (100.0, 2e4),
    "Dq": (2.0, 100.0),
    "Deta": (1.0, 50.0),
    "m": (0.01, 2.0),
}


@dataclasses.dataclass(frozen=True)
class OptimizeConfig:
    """Static settings of a sweep (hashable: it is a jit static argument)."""

    optimizer: str = "adam"
    steps: int = 120
    learning_rate: float = 0.05
    tau: tuple[float, float] = (0.05, 0.002)
    tau_c: tuple[float, float] = (0.3, 0.01)
    rho: float = 30.0
    delta: float = 0.02
    polish_steps: int = 400
    free: bool = False
    max_clusters: int = 6

    @property
    def dim(self) -> int:
        return FREE_DIM if self.free else THESIS_DIM


def make_optimizer(cfg: OptimizeConfig) -> optax.GradientTransformationExtraArgs:
    if cfg.optimizer == "adam":
        return optax.adam(cfg.learning_rate)
    if cfg.optimizer == "lbfgs":
        return optax.lbfgs()
    raise ValueError(f"unknown optimizer {cfg.optimizer!r} (choose adam or lbfgs)")


def start_box(variant: int, free: bool, box: dict | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) of the log-uniform start box; frozen entries get a degenerate box at 1.

    ``box`` overrides entries of `THESIS_BOX` / `FREE_BOX` (name -> (lo, hi)).
    """
    if free:
        names = ("Kq", "Km", "Dq", "Deta", "m")
        full = FREE_BOX | (box or {})
    else:
        names = ("X" if variant in (1, 2) else "Km", "m")
        full = THESIS_BOX | (box or {})
    lo = np.array([full[k][0] for k in names], dtype=np.float64)
    hi = np.array([full[k][1] for k in names], dtype=np.float64)
    mask = np.asarray(active_mask(variant, free))
    lo = np.where(mask > 0, lo, 1.0)
    hi = np.where(mask > 0, hi, 1.0)
    return np.log(lo), np.log(hi)


def sample_starts(key: Array, variants: list[int], n: int, free: bool, box: dict | None = None) -> Array:
    """Log-uniform starts, shape (len(variants), n, dim); one subkey per variant."""
    keys = jax.random.split(key, len(variants))
    out = []
    for k, v in zip(keys, variants, strict=True):
        lo, hi = start_box(v, free, box)
        u = jax.random.uniform(k, (n, lo.size), dtype=jnp.float64)
        out.append(lo + (hi - lo) * u)
    return jnp.stack(out)


class SolverState(NamedTuple):
    """Optimiser state pytree: optax state and the step counter (for annealing)."""

    opt_state: optax.OptState
    step: Array


def _anneal(pair: tuple[float, float], frac: Array) -> Array:
    a, b = pair
    return a * (b / a) ** frac


def make_solver(cfg: OptimizeConfig) -> tuple[Callable, Callable]:
    """``init(problem, z) -> state`` and ``update(problem, z, state) -> (z, state)``."""
    opt = make_optimizer(cfg)

    def init(problem: Problem, z: Array) -> SolverState:
        return SolverState(opt_state=opt.init(z), step=jnp.asarray(0))

    def update(problem: Problem, z: Array, state: SolverState) -> tuple[Array, SolverState]:
        frac = jnp.minimum(state.step / max(cfg.steps - 1, 1), 1.0)
        scfg = SurrogateConfig(tau=_anneal(cfg.tau, frac), tau_c=_anneal(cfg.tau_c, frac), rho=cfg.rho, delta=cfg.delta)
        mask = active_mask(problem.variant, cfg.free)
        fun = lambda zz: surrogate(problem, zz * mask + jax.lax.stop_gradient(z) * (1 - mask), cfg.free, scfg)  # noqa: E731
        value, grad = jax.value_and_grad(fun)(z)
        grad = jnp.nan_to_num(grad * mask)
        updates, opt_state = opt.update(grad, state.opt_state, z, value=value, grad=grad, value_fn=fun)
        updates = jnp.clip(jnp.nan_to_num(updates * mask), -0.5, 0.5)
        return optax.apply_updates(z, updates), SolverState(opt_state, state.step + 1)

    return init, update


@functools.partial(jax.jit, static_argnums=0)
def _surrogate_stage(cfg: OptimizeConfig, problems: Problem, z0: Array) -> Array:
    init, update = make_solver(cfg)

    def one(problem, z):
        def body(carry, _):
            z, state = carry
            return update(problem, z, state), None

        (z, _), _ = jax.lax.scan(body, (z, init(problem, z)), None, length=cfg.steps)
        return z

    per_variant = jax.vmap(one, in_axes=(None, 0))
    return jax.vmap(per_variant, in_axes=(0, 0))(problems, z0)


class Certificate(NamedTuple):
    """Exact figures of a point: ``certified = stable & margin <= 0 & finite hinf``."""

    hinf: Array
    peak_frequency: Array
    margin_db: Array
    stable: Array
    certified: Array


def plant_certificates(problem: Problem, z: Array, free: bool) -> Certificate:
    """`Certificate` of one controller on each plant: leaves () nominal, (P,) with a plant set."""
    from ._peak import hinf_norm  # noqa: PLC0415
    from ._surrogate import problem_characteristic, problem_row  # noqa: PLC0415

    c = controller_from_z(problem, z, free)
    finite_z = jnp.all(jnp.isfinite(z))

    def one(plant):
        row = problem_row(problem, c, plant)
        pk = hinf_norm(row.num, row.den)
        stable = is_hurwitz(problem_characteristic(problem, c, plant))
        return pk.value, pk.frequency, stable

    hinf, freq, stable = over_plants(problem, one)
    margin = plant_margins(problem, z, free)
    # NaN compares False, so a NaN margin or H∞ is never certified
    ok = stable & (margin <= 0) & jnp.isfinite(hinf) & finite_z
    return Certificate(hinf, freq, margin, stable, ok)


def certify(problem: Problem, z: Array, free: bool) -> Certificate:
    """Certificate of log-parameters z (exact machinery only); worst case over a plant set.

    ``certified = stable & margin <= 0 & finite H∞`` on every plant; ``hinf`` and
    ``peak_frequency`` are those of the worst plant.
    """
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


def certify_controller(
    variant: int,
    c: Controller,
    plant: Plant = Plant(),
    ref: Reference = Reference(),
    weight: Weight = Weight(),
    band: float = 6.0,
    sensors: Sensors | None = None,
    plants: Plant | None = None,
) -> Certificate:
    """`certify` a physical controller (floats): the SISO or, with ``sensors``, the MISO loop.

    Entries the variant does not use (K_m of ESπ0, m of ESπ1/3) are ignored, so
    they may be 0.
    """
    variant = int(Variant(variant))
    problem = _select(make_problems([variant], plant, ref, weight, band, plants, sensors), 0)
    used = np.asarray(active_mask(variant, True)) > 0
    # log of each used entry; a used entry that is not positive (or NaN) gives NaN: never certified
    z = [(math.log(x) if x > 0 else math.nan) if u else 0.0 for x, u in zip(map(float, c), used, strict=True)]
    cert = _certify_one(problem, jnp.asarray(z))
    return Certificate(float(cert.hinf), float(cert.peak_frequency), float(cert.margin_db), *map(bool, cert[3:]))


@jax.jit
def _certify_one(problem: Problem, z: Array) -> Certificate:
    return certify(problem, z, True)


@functools.partial(jax.jit, static_argnums=0)
def _certify_chunk(free: bool, problems: Problem, z: Array) -> Certificate:
    one = lambda p, zz: certify(p, zz, free)  # noqa: E731
    return jax.vmap(jax.vmap(one, in_axes=(None, 0)), in_axes=(0, 0))(problems, z)


#: points per problem in one compiled certification call (one shape for starts and clusters)
CERTIFY_CHUNK = 64


def _certify_batch(free: bool, problems: Problem, z) -> Certificate:
    """`certify` over z (V, n, dim), in chunks of `CERTIFY_CHUNK` points (padded by repetition).

    Runs on this process's default device and returns numpy arrays (with several
    processes every process certifies every point: the inputs are replicated).
    """
    z = np.asarray(z)
    n = z.shape[1]
    pad = -n % CERTIFY_CHUNK
    zp = jnp.asarray(np.concatenate([z, np.broadcast_to(z[:, :1], (z.shape[0], pad, z.shape[2]))], axis=1))
    parts = [_certify_chunk(free, problems, zp[:, i : i + CERTIFY_CHUNK]) for i in range(0, n + pad, CERTIFY_CHUNK)]
    return jax.tree.map(lambda *a: np.concatenate([np.asarray(x) for x in a], axis=1)[:, :n], *parts)


def active_constraints(problem: Problem, z: Array, free: bool, tol: float = 1e-4):
    """The grid constraints within ``tol`` dB of the worst one (at most ``dim`` of them).

    Returns ``(g, A, active)``: values ``g_i = |r_{k_i}| - band`` (largest first),
    their Jacobian ``A`` (dim, dim) w.r.t. z with frozen entries and inactive rows
    zeroed, and the mask of active rows. On the thesis grid an optimum is often a
    vertex of two neighbouring grid constraints (ESπ2: 40 and 41 rad/s).
    """
    mask_z = active_mask(problem.variant, free)
    r = fast_impedance_db(problem, z, free)
    vals, idx = jax.lax.top_k(jnp.abs(r), z.shape[-1])
    idx = jax.lax.stop_gradient(idx)
    sign = jnp.sign(r[idx])

    def con(zz):
        return sign * fast_impedance_db(problem, zz, free)[idx] - problem.band

    active = vals >= vals[0] - tol
    A = jnp.nan_to_num(jax.jacfwd(con)(z)) * mask_z[None, :] * active[:, None]
    return vals - problem.band, A, active, con


def restore(problem: Problem, z: Array, free: bool, iters: int = 2, eps: float = 1e-8) -> Array:
    """Least-norm Newton steps onto ``g_i(z) = -eps`` for all active grid constraints, where violated or near."""

    def body(_, z):
        g, A, active, _ = active_constraints(problem, z, free)
        rhs = jnp.where(active, g + eps, 0.0)
        step = -jnp.linalg.pinv(A, rtol=1e-10) @ rhs
        return jnp.where(g[0] > -eps, z + jnp.clip(jnp.nan_to_num(step), -0.1, 0.1), z)

    return jax.lax.fori_loop(0, iters, body, z)


def polish_step(problem: Problem, free: bool):
    """One exact gradient-projection step on the carry ``(z, t, log J, ∇ log J)`` (module docstring, stage 4).

    Tangent step along ``-∇ log J`` projected onto the null space of the active
    grid constraints with positive multipliers ``λ = -A⁺ᵀ ∇ log J``, then Newton
    restoration at the trial point (second-order correction), then an acceptance
    test on the exact functions: feasible and ``J`` smaller. ``(log J, ∇ log J)``
    of the accepted point travel in the carry, so each step evaluates the exact
    objective once (at the trial). Returns ``(start, step)``: ``start(z)`` makes the first carry.
    """
    base = 0.05
    mask = active_mask(problem.variant, free)
    value_and_grad = jax.value_and_grad(lambda z: polish_log_objective(problem, z, free))

    def step(carry):
        z, t, J, gJ = carry
        g, A, active, con = active_constraints(problem, z, free)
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
            Ay = jnp.nan_to_num(jax.jacfwd(con)(y)) * mask[None, :] * keep[:, None]
            step = -jnp.linalg.pinv(Ay, rtol=1e-10) @ jnp.where(keep, con(y) + 1e-8, 0.0)
            return y + jnp.clip(jnp.nan_to_num(step), -0.1, 0.1)

        trial = restore(problem, jax.lax.fori_loop(0, 2, onto, trial), free)
        J_t, gJ_t = value_and_grad(trial)
        g_t = fast_grid_margin(problem, trial, free)
        # from an infeasible point any feasible trial is progress
        ok = (g_t <= 0) & jnp.isfinite(J_t) & ((J_t < J) | (g[0] > 0))
        pick = lambda new, old: jnp.where(ok, new, old)  # noqa: E731
        t = jnp.where(ok, jnp.minimum(t * 1.5, 4.0), t * 0.5)
        return pick(trial, z), t, pick(J_t, J), pick(jnp.nan_to_num(gJ_t * mask), gJ)

    def start(z):
        J, gJ = value_and_grad(z)
        return z, jnp.asarray(1.0), J, jnp.nan_to_num(gJ * mask)

    return start, step


@functools.partial(jax.jit, static_argnums=(0, 1))
def _polish_batch(free: bool, steps: int, problems: Problem, z: Array) -> Array:
    def one(problem, z):
        start, step = polish_step(problem, free)

        def body(c):
            return *step(c[:4]), c[4] + 1

        # stop once the accepted step length has collapsed (converged) or after `steps`
        out = jax.lax.while_loop(lambda c: (c[4] < steps) & (c[1] > 1e-7), body, (*start(z), jnp.asarray(0)))
        return out[0]

    return jax.vmap(jax.vmap(one, in_axes=(None, 0)), in_axes=(0, 0))(problems, z)


@functools.partial(jax.jit, static_argnums=0)
def _probe_batch(free: bool, problem: Problem, z: Array) -> tuple[Array, Array]:
    def f(zz):
        zz = restore(problem, zz, free, iters=3)  # probe along the active constraint too
        return exact_objective(problem, zz, free), grid_margin(problem, zz, free)

    return jax.vmap(f)(z)


@dataclasses.dataclass(frozen=True)
class LocalCheck:
    """Feasible-descent probe around an optimum (``verified``: no feasible probe is better)."""

    probes: int
    feasible_probes: int
    best_relative_improvement: float  # (J* - min feasible J_probe)/J*, <= tol when verified
    radii: tuple[float, ...]
    verified: bool

    def to_json(self) -> dict:
        return dataclasses.asdict(self)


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
    """
    if tol is None:
        tol = 1e-9 + ROBUST_TAU * math.log(plant_count(problem))  # log 1 = 0 for a nominal problem
    mask = np.asarray(active_mask(problem.variant, free))
    dims = np.flatnonzero(mask)
    eye = np.eye(mask.size)[dims]
    # as many random directions as frozen unit ones: one probe count (one compilation) for all variants
    rnd = np.asarray(jax.random.normal(key, (n_random + 2 * (mask.size - dims.size), mask.size))) * mask
    rnd /= np.linalg.norm(rnd, axis=1, keepdims=True) + 1e-300
    dirs = np.concatenate([eye, -eye, rnd])
    pts = np.concatenate([z + r * dirs for r in radii])
    J, g = _probe_batch(free, problem, jnp.asarray(pts))
    J0 = float(objective if objective is not None else jax.jit(exact_objective, static_argnums=2)(problem, z, free))
    J, g = np.asarray(J), np.asarray(g)
    feasible = (g <= 0) & np.isfinite(J)
    best = float(np.min(J[feasible])) if feasible.any() else math.inf
    improvement = (J0 - best) / J0 if feasible.any() else -math.inf
    return LocalCheck(int(pts.shape[0]), int(feasible.sum()), improvement, tuple(radii), bool(improvement <= tol))


def _cluster(z: np.ndarray, values: np.ndarray, tol: float) -> list[int]:
    """Greedy clustering by ∞-norm distance in log space; returns representative indices (best first)."""
    order = np.argsort(values)
    reps: list[int] = []
    for i in order:
        if not np.isfinite(values[i]):
            continue
        if all(np.max(np.abs(z[i] - z[j])) > tol for j in reps):
            reps.append(int(i))
    return reps


@dataclasses.dataclass
class Optimum:
    """A certified (or, as ``least_infeasible``, a rejected) point with its exact figures."""

    z: np.ndarray
    controller: object
    named: dict
    physical: dict
    hinf: float
    peak_frequency: float
    margin_db: float
    stable: bool


@dataclasses.dataclass
class VariantResult:
    """Result of one variant's multi-start sweep; ``best`` is None if nothing was certified."""

    variant: int
    starts: int
    feasible_starts: int
    best: Optimum | None
    distinct_optima: list[Optimum]
    local_check: LocalCheck | None
    least_infeasible: Optimum | None
    seconds: float
    unverified_points: int = 0  # certified polished points that failed the local check (not reported as optima)
    evaluation: object | None = None  # full `Evaluation` of the best point (set by callers)
    thesis: object | None = None  # `Evaluation` of the Table 4.1 point, where it applies

    def to_json(self) -> dict:
        def num(x):
            x = float(x)
            return x if math.isfinite(x) else ("inf" if x > 0 else None)

        out = {"variant": self.variant, "starts": self.starts, "feasible_starts": self.feasible_starts}
        if self.best is None:
            li = self.least_infeasible
            out.update(
                certified=False,
                least_infeasible={
                    "params": merged_params(li.named, li.physical),
                    "impedance_margin_db": num(li.margin_db),
                }
                if li
                else None,
                seconds=self.seconds,
            )
            return out
        b = self.best
        out.update(
            params=merged_params(b.named, b.physical),
            hinf=num(b.hinf),
            peak_frequency=num(b.peak_frequency),
            impedance_margin_db=num(b.margin_db),
            stable=b.stable,
            certified=True,
            distinct_optima=[
                {
                    "params": merged_params(o.named, o.physical),
                    "hinf": num(o.hinf),
                }
                for o in self.distinct_optima
            ],
            local_check=self.local_check.to_json() if self.local_check else None,
            unverified_points=self.unverified_points,
            seconds=self.seconds,
        )
        if self.evaluation is not None:
            ev = self.evaluation
            out.update(
                impedance_margin_continuous_db=num(ev.impedance_margin_continuous_db),
                ms_db=num(ev.ms_db),
                mt_db=num(ev.mt_db),
                max_pole_real=num(ev.max_pole_real),
            )
        return out


def _named(variant: int, z: np.ndarray, free: bool) -> dict:
    theta = np.exp(z)
    if free:
        return {}
    return {n: float(theta[1] if n == "m" else theta[0]) for n in THESIS_NAMES[variant]}


def _optimum(problem: Problem, variant: int, z: np.ndarray, cert, free: bool) -> Optimum:
    from ._params import physical_dict  # noqa: PLC0415

    c = controller_from_z(problem, jnp.asarray(z), free)
    return Optimum(
        z=np.asarray(z),
        controller=jax.tree.map(float, c),
        named=_named(variant, z, free),
        physical=physical_dict(variant, c),
        hinf=float(cert.hinf),
        peak_frequency=float(cert.peak_frequency),
        margin_db=float(cert.margin_db),
        stable=bool(cert.stable),
    )


def _select(tree, i, j=None):
    return jax.tree.map(lambda x: x[i] if j is None else x[i, j], tree)


def make_problems(
    variants: list[int],
    plant: Plant = Plant(),
    ref: Reference = Reference(),
    weight: Weight = Weight(),
    band: float = 6.0,
    plants: Plant | None = None,
    sensors: Sensors | None = None,
) -> Problem:
    """One `Problem` per variant (leading axis V), strongly typed float64 leaves.

    ``plants`` (leaves (P,)) makes every problem robust over that plant set;
    ``sensors`` switches to the MISO noise model (`Problem`).
    """
    V = len(variants)
    f64 = lambda x: jnp.full((V,), float(x), dtype=jnp.float64)  # strongly typed: one compilation for all callers
    if plants is not None:
        plants = Plant(*(jnp.broadcast_to(jnp.asarray(x, dtype=jnp.float64), (V, jnp.size(x))) for x in plants))
    return Problem(
        variant=jnp.asarray(variants),
        plant=Plant(*(f64(x) for x in plant)),
        ref=Reference(*(f64(x) for x in ref)),
        weight=Weight(*(f64(x) for x in weight)),
        band=f64(band),
        plants=plants,
        sensors=None if sensors is None else SensorArrays(*(f64(x) for x in sensor_arrays(sensors))),
    )


def _gather(tree):
    """Fetch (possibly sharded, possibly multi-host) arrays whole on every process."""
    if jax.process_count() == 1:
        return tree
    from jax.experimental import multihost_utils  # noqa: PLC0415

    return multihost_utils.process_allgather(tree, tiled=True)


def _mesh(devices):
    from jax.sharding import Mesh  # noqa: PLC0415

    return Mesh(np.asarray(devices), ("starts",))


def _shard_starts(z0: np.ndarray, mesh) -> Array:
    """z0 (V, n, dim) split along the start axis over the 1-D mesh ``starts``."""
    from jax.sharding import NamedSharding  # noqa: PLC0415
    from jax.sharding import PartitionSpec as P  # noqa: PLC0415

    sharding = NamedSharding(mesh, P(None, "starts", None))
    return jax.make_array_from_callback(z0.shape, sharding, lambda idx: z0[idx])


@functools.partial(jax.jit, static_argnums=(0, 1))
def _sharded_surrogate_stage(config: OptimizeConfig, mesh, problems: Problem, z0: Array) -> Array:
    """The surrogate stage with each device on its own slice of starts.

    `jax.shard_map` runs the per-device program on the local block with no
    collectives: the starts are independent, so the arithmetic per start is the
    single-device one.
    """
    from jax.sharding import PartitionSpec as P  # noqa: PLC0415

    spec = P(None, "starts", None)
    return jax.shard_map(
        functools.partial(_surrogate_stage, config),
        mesh=mesh,
        in_specs=(P(), spec),
        out_specs=spec,
        check_vma=False,  # replicated problems meet per-device starts inside the scan; nothing is reduced
    )(problems, z0)


def _argmin_finite(values: np.ndarray) -> int:
    """Index of the smallest finite value (0 if none is finite)."""
    return int(np.argmin(np.where(np.isfinite(values), values, np.inf)))


class Candidates(NamedTuple):
    """What a batch of starts leaves for the final summary, per variant (numpy, leading axis V).

    ``z``/``cert``: the polished cluster representatives (V, K, ·) with ``valid`` (V, K);
    ``feasible_starts`` (V,): certified surrogate end points; ``least_z``/``least_cert``:
    the end point with the smallest grid margin (reported when nothing is certified).
    """

    z: np.ndarray
    cert: Certificate
    valid: np.ndarray
    feasible_starts: np.ndarray
    least_z: np.ndarray
    least_cert: Certificate


def run_batch(
    problems: Problem,
    z0: np.ndarray,
    config: OptimizeConfig,
    devices=None,
    progress: Callable[[str], None] | None = None,
) -> Candidates:
    """Stages 2-4 on starts z0 (V, n, dim): surrogate descent, certification, clustering, polish.

    With several ``devices`` the surrogate stage (most of the work) is split over
    them along the start axis (`jax.sharding`, `jax.shard_map`); the per-start
    computations are the same, so the result equals a single-device run. The
    certificates and the polish run on this process's default device: on
    XLA:CPU with several host devices the exact peak search deadlocked whenever
    two devices ran it at once (jax 0.10.2) — under `jax.shard_map`, under
    `jax.pmap`, and with plain per-device dispatch of the chunks (a 2-device
    batch of 4 × 4096 starts stopped at 0 % CPU) — so they are not sharded. With
    several processes each one certifies and polishes every point itself (the
    inputs are replicated), so nothing after the surrogate stage is gathered.
    """
    say = progress or (lambda _msg: None)
    V, n, _ = z0.shape
    devices = list(devices) if devices is not None else [jax.devices()[0]]
    if len(devices) > 1:
        pad = -n % len(devices)
        z0p = np.concatenate([z0, np.repeat(z0[:, :1], pad, axis=1)], axis=1)
        mesh = _mesh(devices)
        z_sharded = _sharded_surrogate_stage(config, mesh, problems, _shard_starts(z0p, mesh))
        z_sur = np.asarray(_gather(z_sharded))[:, :n]
    else:
        z_sur = np.asarray(_surrogate_stage(config, problems, jnp.asarray(z0)))
    cert = _certify_batch(config.free, problems, z_sur)
    ok = cert.certified
    hinf = np.where(ok, cert.hinf, np.inf)
    say(f"certified surrogate end points: {int(ok.sum())} of {V * n}")

    # one representative per cluster of certified end points, padded to a fixed count
    K = config.max_clusters
    reps = np.zeros((V, K, config.dim))
    rep_valid = np.zeros((V, K), dtype=bool)
    least = np.zeros(V, dtype=int)
    for i in range(V):
        least[i] = _argmin_finite(cert.margin_db[i])
        idx = _cluster(z_sur[i], hinf[i], tol=0.02)[:K]
        for k in range(K):
            reps[i, k] = z_sur[i, idx[k] if k < len(idx) else (idx[0] if idx else least[i])]
            rep_valid[i, k] = k < len(idx)
    say(f"exact polish of {int(rep_valid.sum())} cluster representative(s)")
    z_pol = np.asarray(_polish_batch(config.free, config.polish_steps, problems, jnp.asarray(reps)))
    cert_pol = _certify_batch(config.free, problems, z_pol)
    rows = np.arange(V)
    return Candidates(
        z=z_pol,
        cert=cert_pol,
        valid=rep_valid,
        feasible_starts=ok.sum(axis=1),
        least_z=z_sur[rows, least],
        least_cert=jax.tree.map(lambda a: a[rows, least], cert),
    )


def summarise(
    problems: Problem,
    variants: list[int],
    batches: list[Candidates],
    starts: int,
    config: OptimizeConfig,
    probe_key: Array,
    seconds: float,
    check_local: bool = True,
) -> list[VariantResult]:
    """Distinct certified optima per variant from the candidates of one or more batches (stage 5)."""
    z = np.concatenate([b.z for b in batches], axis=1)
    cert = jax.tree.map(lambda *a: np.concatenate(a, axis=1), *[b.cert for b in batches])
    valid = np.concatenate([b.valid for b in batches], axis=1)
    results = []
    for i, v in enumerate(variants):
        prob_i = _select(problems, i)
        ok_i = np.asarray(cert.certified[i]) & valid[i]
        vals = np.where(ok_i, np.asarray(cert.hinf[i]), np.inf)
        distinct = _cluster(z[i], vals, tol=1e-3)
        optima = [_optimum(prob_i, v, z[i, k], _select(cert, i, k), config.free) for k in distinct]
        least = None
        check = None
        unverified = 0
        if not optima:
            j = _argmin_finite(np.array([b.least_cert.margin_db[i] for b in batches]))
            least = _optimum(prob_i, v, batches[j].least_z[i], _select(batches[j].least_cert, i), config.free)
        elif check_local:
            # the best certified point is always reported (with its check); another point only
            # counts as a distinct local optimum if the probe finds no feasible descent from it
            checks = [
                local_check(prob_i, o.z, config.free, jax.random.fold_in(probe_key, i), objective=o.hinf)
                for o in optima
            ]
            check = checks[0]
            unverified = sum(not c.verified for c in checks[1:])
            optima = [optima[0]] + [o for o, c in zip(optima[1:], checks[1:], strict=True) if c.verified]
        results.append(
            VariantResult(
                variant=v,
                starts=starts,
                feasible_starts=int(sum(int(b.feasible_starts[i]) for b in batches)),
                best=optima[0] if optima else None,
                distinct_optima=optima,
                local_check=check,
                least_infeasible=least,
                seconds=seconds,
                unverified_points=unverified,
            )
        )
    return results


def check_variants(variants) -> list[int]:
    variants = [int(Variant(v)) for v in variants]
    if 0 in variants:
        raise ValueError(
            "ESπ0 cannot be optimised: its disturbance response D is improper, so ‖[w_N N, D]‖∞ = ∞ "
            "for every parameter set"
        )
    return variants


def optimize(
    variants: list[int] | tuple[int, ...] = (1, 2, 3, 4),
    starts: int = 64,
    seed: int = 0,
    config: OptimizeConfig = OptimizeConfig(),
    plant: Plant = Plant(),
    ref: Reference = Reference(),
    weight: Weight = Weight(),
    band: float = 6.0,
    progress: Callable[[str], None] | None = None,
    check_local: bool = True,
    plants: Plant | None = None,
    devices=None,
    sensors: Sensors | None = None,
) -> list[VariantResult]:
    """Multi-start certified optimisation of the given ESπ variants (module docstring).

    ``plants`` (a `Plant` with leaves of shape (P,)) tunes one controller for the
    worst case over that plant set; ``plant`` stays the design plant of the
    thesis rules. ``devices`` (default: the first device) splits the starts over
    several devices. ``sensors`` optimises under the MISO noise model of that
    sensor set (`Sensors`) instead of the thesis's SISO model.
    """
    say = progress or (lambda _msg: None)
    variants = check_variants(variants)
    t0 = time.perf_counter()
    problems = make_problems(variants, plant, ref, weight, band, plants, sensors)
    key = jax.random.PRNGKey(seed)
    k_start, k_probe = jax.random.split(key)
    z0 = np.asarray(sample_starts(k_start, variants, starts, config.free))
    say(f"surrogate stage: {len(variants)} variant(s) × {starts} starts × {config.steps} {config.optimizer} steps")
    batch = run_batch(problems, z0, config, devices, say)
    return summarise(
        problems, variants, [batch], starts, config, k_probe, time.perf_counter() - t0, check_local=check_local
    )
