"""The run driver: starts → surrogate stage → certificates → clusters → polish → distinct optima.

Pipeline for each variant (all variants and starts in one compiled call per stage):

1. starts ``z0 ~ U(box)`` in log space (`sample_starts`);
2. the surrogate stage (`surrogate_stage`, optionally sharded over devices);
3. every end point is certified exactly (`certify_batch`) and the certified
   ones are grouped into clusters;
4. exact polish of one representative per cluster (`polish_batch`);
5. polished points are certified again, merged into distinct optima, and each
   is probed for feasible descent (`local_check`); a point that fails the
   probe is not reported as a distinct local optimum.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import NamedTuple

import jax
import numpy as np

from .._random import fold_in, prng_key, split
from ..model import (
    Plant,
    Reference,
    Sampling,
    Sensors,
    Weight,
    check_fields,
    check_problem,
    check_sampling,
)
from ._certify import Certificate, certify_batch, prefetch_certify
from ._checks import check_memory, check_run, check_sensors, check_variants
from ._descent import OptimizeConfig, sample_starts, surrogate_stage
from ._local import local_check, prefetch_local_check
from ._polish import polish_batch, prefetch_polish
from ._problem import Problem, make_problems, select
from ._repolish import repolish
from ._results import VariantResult, cluster, make_optimum
from ._sharding import sharded_surrogate_end_points

Array = jax.Array


def _argmin_finite(values: np.ndarray) -> int:
    """Index of the smallest finite value (0 if none is finite)."""
    return int(np.argmin(np.where(np.isfinite(values), values, np.inf)))


def prefetch_run(problems: Problem, config: OptimizeConfig, check_local: bool = True) -> list:
    """Compile the programs that follow the surrogate stage (certificates, polish, local check) on
    the background thread, while this one traces, compiles and runs the surrogate stage.

    Returns the prefetch futures (`espijax.Kernel.prefetch`; None for a program already made).
    Measured on the CLI's ``optimize --variant all`` (64 starts), alternating with the commit
    before: cold 23.7 and 25.0 s against 32.2 and 27.9 s (README, Latency).

    Parameters
    ----------
    problems : Problem
        The stacked problems.
    config : OptimizeConfig
        The settings.
    check_local : bool
        Whether the local check's program is wanted (default True).

    Returns
    -------
    list
        The futures.

    Raises
    ------
    Nothing: a failed compilation surfaces at the call.
    """
    futures = [
        prefetch_certify(config.free, problems, config.dim),
        prefetch_polish(config.free, config.polish_steps, problems, config.dim),
    ]
    if check_local:
        futures.append(prefetch_local_check(select(problems, 0), config.free))
    return futures


class Candidates(NamedTuple):
    """What a batch of starts leaves for the final summary, per variant (numpy, leading axis V).

    ``z``/``cert``: the polished cluster representatives (V, K, ·) with ``valid`` (V, K);
    ``feasible_starts`` (V,): certified surrogate end points; ``least_z``/``least_cert``:
    the end point with the smallest grid margin (reported when nothing is certified).

    Parameters
    ----------
    z : numpy.ndarray (V, K, dim)
        Polished representatives.
    cert : Certificate
        Their certificates (V, K).
    valid : numpy.ndarray (V, K)
        Which are real.
    feasible_starts : numpy.ndarray (V,)
        Certified end points per variant.
    least_z : numpy.ndarray (V, dim)
        The end point of least grid margin.
    least_cert : Certificate
        Its certificate.

    Raises
    ------
    Nothing.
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

    Parameters
    ----------
    problems : Problem
        The stacked problems (V,).
    z0 : numpy.ndarray (V, n, dim)
        The starts.
    config : OptimizeConfig
        The settings.
    devices : sequence of jax.Device or None
        The surrogate stage's devices (None: the default one).
    progress : callable or None
        Called with one line per stage.

    Returns
    -------
    Candidates
        What the batch leaves for `summarise`.

    Raises
    ------
    Nothing.
    """
    say = progress or (lambda _msg: None)
    V, n, _ = z0.shape
    devices = list(devices) if devices is not None else [jax.devices()[0]]
    if len(devices) > 1:
        z_sur = sharded_surrogate_end_points(config, problems, z0, devices)
    else:
        z_sur = np.asarray(surrogate_stage(config, problems, z0))
    cert = certify_batch(config.free, problems, z_sur)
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
        idx = cluster(z_sur[i], hinf[i], tol=0.02)[:K]
        for k in range(K):
            reps[i, k] = z_sur[i, idx[k] if k < len(idx) else (idx[0] if idx else least[i])]
            rep_valid[i, k] = k < len(idx)
    say(f"exact polish of {int(rep_valid.sum())} cluster representative(s)")
    z_pol = np.asarray(polish_batch(config.free, config.polish_steps, problems, reps, rep_valid))
    cert_pol = certify_batch(config.free, problems, z_pol)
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
    """Distinct certified optima per variant from the candidates of one or more batches (stage 5).

    Parameters
    ----------
    problems : Problem
        The stacked problems.
    variants : list of int
        Their variants.
    batches : list of Candidates
        The batches' candidates.
    starts : int
        Starts per variant, over all batches.
    config : OptimizeConfig
        The settings.
    probe_key : array
        The local check's key.
    seconds : float
        The wall time so far [s].
    check_local : bool
        Run the local check (default True).

    Returns
    -------
    list of VariantResult
        One per variant.

    Raises
    ------
    Nothing.
    """
    z = np.concatenate([b.z for b in batches], axis=1)
    cert = jax.tree.map(lambda *a: np.concatenate(a, axis=1), *[b.cert for b in batches])
    valid = np.concatenate([b.valid for b in batches], axis=1)
    results = []
    for i, v in enumerate(variants):
        prob_i = select(problems, i)
        ok_i = np.asarray(cert.certified[i]) & valid[i]
        vals = np.where(ok_i, np.asarray(cert.hinf[i]), np.inf)
        distinct = cluster(z[i], vals, tol=1e-3)
        optima = [make_optimum(prob_i, v, z[i, k], select(cert, i, k), config.free) for k in distinct]
        least = None
        check = None
        unverified = 0
        if not optima:
            j = _argmin_finite(np.array([b.least_cert.margin_db[i] for b in batches]))
            least = make_optimum(prob_i, v, batches[j].least_z[i], select(batches[j].least_cert, i), config.free)
        elif check_local:
            # the best certified point is always reported (with its check); another point only
            # counts as a distinct local optimum if the probe finds no feasible descent from it
            checks = [local_check(prob_i, o.z, config.free, fold_in(probe_key, i), objective=o.hinf) for o in optima]
            if not checks[0].verified:  # the polish stopped short: polish the best point further
                optima[0], checks[0] = repolish(problems, i, v, optima[0], checks[0], config, fold_in(probe_key, i))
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
    prefetch: Sequence[Callable[[], None]] = (),
    sampling: Sampling | None = None,
) -> list[VariantResult]:
    """Multi-start certified optimisation of the given ESπ variants: Table 4.1 of the thesis.

    For each variant, minimise J(θ) = ‖[w_N·N, D]‖∞ (weighted sensor noise N and disturbance D to the
    motor torque) over the virtual parameters θ, subject to the impedance band
    max_ω |20 log10 |Z(jω)/Z_V(jω)|| ≤ ``band`` dB on the thesis grid ω = 0.1:0.1:10 ∪ 11:1:1000 rad/s
    and a stable closed loop. The pipeline, all variants and starts in one compiled call per stage:

    1. ``starts`` random starts z0 ~ U(box) in log-parameter space (seeded by ``seed``);
    2. the surrogate stage: an optax descent on a soft-max surrogate of J with the band as a penalty;
    3. every end point certified on the exact functions (`certify`: Routh–Hurwitz stability, the exact
       peak search for J, the band on the grid), the certified ones clustered;
    4. an exact polish of one point per cluster on the active constraints, certified again;
    5. distinct optima, each probed for feasible descent (`local_check`, 40 probes) unless
       ``check_local`` is False.

    Parameters
    ----------
    variants : sequence of int
        The ESπ variants to tune, each 1..4 (ESπ0 is refused: its D is improper, so J = ∞).
    starts : int
        Random starts per variant, ≥ 1 (default 64).
    seed : int
        Seed of the starts and probes, in [0, 2⁶³) (default 0); the same seed gives the same result.
    config : OptimizeConfig
        Static settings of the surrogate stage: ``optimizer`` ("adam" or "lbfgs"), its ``steps`` and
        ``learning_rate``, the annealed soft-max temperatures, ``polish_steps``, and ``free`` (tune the
        free set Kq, Km, Dq, Deta, m instead of the thesis set X or Km and m/M).
    plant : Plant
        The design plant (M, B, K [kg m², kg m², N m/rad], dampers [N m s/rad]); the thesis's by default.
    ref : Reference
        The ESπV reference Z_V: stiffness Kv [N m/rad], damping ratio zeta (default Kv = 200, ζ = 0.7).
    weight : Weight
        The noise weight w_N = KN/(s + wc)³ (default KN = 150, wc = 100 rad/s).
    band : float
        The impedance band [dB], in (0, 60] (default 6).
    progress : callable or None
        Called with one line of text per stage (None: silent).
    check_local : bool
        Run the local-optimality probe of each distinct optimum (default True).
    plants : Plant or None
        A plant set (a `Plant` whose leaves have shape (P,)): one controller for the worst case over it,
        the band on every plant; ``plant`` stays the design plant of the thesis rules. None: nominal.
    devices : sequence of jax.Device or None
        The devices the surrogate stage's starts are split over (None: the first device).
    sensors : Sensors or None
        Optimise under the MISO noise model of this sensor set (observer gain K_O [1/s], filter corners
        [rad/s]; None fields: torque sensor, ideal derivatives) instead of the thesis's SISO model (None).
    sampling : Sampling or None
        With ``sensors``: optimise under the sampled model instead, that law discretised at
        ``sampling.rate`` with its delay, on the hold-equivalent plant (`espijax.sampled_loop`; None: continuous).
    prefetch : sequence of callables
        Called right after the later stages' programs are queued for compilation (e.g.
        `espijax.prefetch_evaluate`), so the programs the caller needs next compile behind them.

    Returns
    -------
    list of VariantResult
        One per variant, in the order given: ``best`` (the certified `Optimum` of least J, or None if no
        start was certified), ``distinct_optima``, ``local_check``, ``least_infeasible`` (the point of
        smallest band excess where none was certified), ``feasible_starts`` and ``seconds``.

    Raises
    ------
    InputError
        Before any work: an unknown variant or ESπ0, ``starts < 1`` or past the memory estimate
        (`check_memory`), a seed outside [0, 2⁶³), a plant, reference, weight, band or sensor value that is
        not positive and finite, a plant set without M, B, K.
    """
    say = progress or (lambda _msg: None)
    variants = check_variants(variants)
    check_run(starts, seed)
    check_memory(len(variants), starts, 1 if plants is None else int(np.size(plants.K)))
    check_problem(plant, ref, weight, band)
    if plants is not None:
        check_fields("plants", plants, ("M", "B", "K"))
    if sensors is not None:
        check_sensors(sensors)
    if sampling is not None:
        check_sampling(sampling, sensors, variants)
    t0 = time.perf_counter()
    problems = make_problems(variants, plant, ref, weight, band, plants, sensors, sampling)
    k_start, k_probe = split(prng_key(seed))
    prefetch_run(problems, config, check_local)
    for job in prefetch:
        job()
    z0 = np.asarray(sample_starts(k_start, variants, starts, config.free))
    say(f"surrogate stage: {len(variants)} variant(s) × {starts} starts × {config.steps} {config.optimizer} steps")
    batch = run_batch(problems, z0, config, devices, say)
    return summarise(
        problems, variants, [batch], starts, config, k_probe, time.perf_counter() - t0, check_local=check_local
    )
