"""The surrogate stage: log-uniform starts, then annealed optax descent on `surrogate`.

Starts ``z0 ~ U(box)`` in log space (`jax.random`'s stream, `espijax._random`); ``steps`` optax steps on
`surrogate` with the temperatures annealed geometrically (``τ: 0.05 → 0.002``,
``τ_c: 0.3 → 0.01 dB``). The solver is optax-shaped: ``init(problem, z) -> state``
and a pure step ``update(problem, z, state) -> (z, state)``; the whole stage is
one compiled program, vmapped over variants and starts.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import TYPE_CHECKING, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .._aot import kernel
from .._errors import InputError
from .._random import split, uniform
from ._problem import FREE_DIM, THESIS_DIM, Problem, active_mask
from ._surrogate import SurrogateConfig, surrogate

if TYPE_CHECKING:  # annotations only: optax itself is imported where an optimiser is made
    import optax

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
    """Static settings of a sweep (hashable: it is a jit static argument).

    Parameters
    ----------
    optimizer : str
        "adam" (default) or "lbfgs", the optax optimiser of the surrogate stage.
    steps : int
        Its steps per start (default 120).
    learning_rate : float
        Its step size (default 0.05).
    tau : tuple of float
        The soft-max temperature of the objective, annealed from the first to the second (default (0.05, 0.002)).
    tau_c : tuple of float
        The soft-max temperature of the band constraint, annealed likewise (default (0.3, 0.01)).
    rho : float
        The band penalty weight (default 30).
    delta : float
        The band's inner margin in the surrogate [dB] (default 0.02).
    polish_steps : int
        Steps of the exact polish (default 400).
    free : bool
        Tune the free set Kq, Km, Dq, Deta, m (default False: the thesis set).
    max_clusters : int
        Clusters of certified end points polished per variant (default 6).

    Raises
    ------
    Nothing on construction; `optimize` refuses an unknown optimizer when it makes it.
    """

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
    """The optax transformation of ``cfg.optimizer``. optax is imported here, when an optimiser is
    made (a warm process loads the surrogate stage's program and never does): a verb that does
    not optimise, and ``import espijax``, do without it (measured: 42 ms after jax).

    Parameters
    ----------
    cfg : OptimizeConfig
        Its ``optimizer`` and ``learning_rate``.

    Returns
    -------
    optax.GradientTransformationExtraArgs
        The transformation.

    Raises
    ------
    InputError
        An optimiser other than adam or lbfgs.
    """
    import optax

    if cfg.optimizer == "adam":
        return optax.adam(cfg.learning_rate)
    if cfg.optimizer == "lbfgs":
        return optax.lbfgs()
    raise InputError(f"unknown optimizer {cfg.optimizer!r} (choose adam or lbfgs)")


def start_box(variant: int, free: bool, box: dict | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) of the log-uniform start box; frozen entries get a degenerate box at 1.

    ``box`` overrides entries of `THESIS_BOX` / `FREE_BOX` (name -> (lo, hi)).

    Parameters
    ----------
    variant : int
        The variant.
    free : bool
        The free set or the thesis set.
    box : dict or None
        Overrides (None: none).

    Returns
    -------
    tuple of numpy.ndarray
        (lo, hi) in log space, (dim,) each.

    Raises
    ------
    Nothing: a name of ``box`` that the set does not have is ignored.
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


def sample_starts(key: Array, variants: list[int], n: int, free: bool, box: dict | None = None) -> np.ndarray:
    """Log-uniform starts ``lo + (hi - lo) u`` with ``u ~ U[0, 1)`` from one subkey per variant:
    numpy, shape (len(variants), n, dim).

    ``u`` and the subkeys are `jax.random.uniform`'s and `jax.random.split`'s bits, computed in numpy
    (`espijax._random`), like the map: eager jax compiled a program per operation and shape.

    Parameters
    ----------
    key : array
        The threefry key.
    variants : list of int
        The variants.
    n : int
        Starts per variant.
    free : bool
        The free set or the thesis set.
    box : dict or None
        Overrides of the start box (name -> (lo, hi)).

    Returns
    -------
    numpy.ndarray (V, n, dim)
        Log-parameters.

    Raises
    ------
    Nothing.
    """
    keys = split(key, len(variants))
    out = []
    for k, v in zip(keys, variants, strict=True):
        lo, hi = start_box(v, free, box)
        u = uniform(k, (n, lo.size))
        out.append(lo + (hi - lo) * u)
    return np.stack(out)


class SolverState(NamedTuple):
    """Optimiser state pytree: optax state and the step counter (for annealing).

    Parameters
    ----------
    opt_state : optax.OptState
        The optax state.
    step : array of int
        The step counter.

    Raises
    ------
    Nothing.
    """

    opt_state: optax.OptState
    step: Array


def _anneal(pair: tuple[float, float], frac: Array) -> Array:
    a, b = pair
    return a * (b / a) ** frac


def make_solver(cfg: OptimizeConfig) -> tuple[Callable, Callable]:
    """``init(problem, z) -> state`` and ``update(problem, z, state) -> (z, state)``.

    Parameters
    ----------
    cfg : OptimizeConfig
        The settings.

    Returns
    -------
    tuple of callable
        ``(init, update)``.

    Raises
    ------
    InputError
        An unknown optimiser (`make_optimizer`).
    """
    import optax  # make_optimizer's reason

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


#: start lanes (variants × starts) from which the surrogate stage compiles with XLA's newer loop
#: fusion emitters: its run then outweighs the compile (4 × 1024 starts warm, 5.2-5.5 s against
#: 7.7-8.4 s; at 4 × 64 starts 0.05 s less run for 1.1 s more compile). README, Latency.
LARGE_BATCH_LANES = 1024


def _stage(cfg: OptimizeConfig, problems: Problem, z0: Array) -> Array:
    init, update = make_solver(cfg)

    def one(problem, z):
        def body(carry, _):
            z, state = carry
            return update(problem, z, state), None

        (z, _), _ = jax.lax.scan(body, (z, init(problem, z)), None, length=cfg.steps)
        return z

    per_variant = jax.vmap(one, in_axes=(None, 0))
    return jax.vmap(per_variant, in_axes=(0, 0))(problems, z0)


_small_stage = kernel(_stage, static_argnums=(0,), name=f"{__name__}.surrogate_stage")
_large_stage = kernel(
    _stage,
    static_argnums=(0,),
    name=f"{__name__}.surrogate_stage_large",
    cpu_options={"xla_cpu_use_fusion_emitters": True},
)


def surrogate_stage(cfg: OptimizeConfig, problems: Problem, z0: Array) -> Array:
    """The end points of ``cfg.steps`` solver steps from every start: z0 (V, n, dim) -> (V, n, dim).

    One compiled program (a kernel); from `LARGE_BATCH_LANES` lanes V·n on it is compiled with
    XLA's newer fusion emitters, the same computation. Inside a trace it is inlined.

    Parameters
    ----------
    cfg : OptimizeConfig
        The settings (static).
    problems : Problem
        The stacked problems (V,).
    z0 : array (V, n, dim)
        The starts.

    Returns
    -------
    array (V, n, dim)
        The end points.

    Raises
    ------
    Nothing.
    """
    V, n = np.shape(z0)[:2]
    return (_large_stage if V * n >= LARGE_BATCH_LANES else _small_stage)(cfg, problems, z0)
