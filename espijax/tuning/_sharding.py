"""The surrogate stage split over devices along the start axis (`jax.sharding`, `jax.shard_map`).

The starts are independent, so each device runs the single-device program on
its own block with no collectives, and the result equals a single-device run.
The exact stages are not sharded: on XLA:CPU with several host devices the
exact peak search deadlocked whenever two devices ran it at once (jax 0.10.2),
under `jax.shard_map`, under `jax.pmap` and with plain per-device dispatch.
"""

from __future__ import annotations

import functools

import jax
import numpy as np
from jax.experimental import multihost_utils
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P

from ._descent import OptimizeConfig, surrogate_stage
from ._problem import Problem

Array = jax.Array

_STARTS = P(None, "starts", None)


def gather(tree):
    """Fetch (possibly sharded, possibly multi-host) arrays whole on every process."""
    if jax.process_count() == 1:
        return tree
    return multihost_utils.process_allgather(tree, tiled=True)


def start_mesh(devices) -> Mesh:
    """The 1-D device mesh ``starts``."""
    return Mesh(np.asarray(devices), ("starts",))


def shard_starts(z0: np.ndarray, mesh: Mesh) -> Array:
    """z0 (V, n, dim) split along the start axis over the 1-D mesh ``starts``."""
    return jax.make_array_from_callback(z0.shape, NamedSharding(mesh, _STARTS), lambda idx: z0[idx])


@functools.partial(jax.jit, static_argnums=(0, 1))
def sharded_surrogate_stage(config: OptimizeConfig, mesh: Mesh, problems: Problem, z0: Array) -> Array:
    """`surrogate_stage` with each device on its own slice of starts (no collectives)."""
    return jax.shard_map(
        functools.partial(surrogate_stage, config),
        mesh=mesh,
        in_specs=(P(), _STARTS),
        out_specs=_STARTS,
        check_vma=False,  # replicated problems meet per-device starts inside the scan; nothing is reduced
    )(problems, z0)


def sharded_surrogate_end_points(config: OptimizeConfig, problems: Problem, z0: np.ndarray, devices) -> np.ndarray:
    """The surrogate stage on z0 (V, n, dim) over ``devices`` (padded to a multiple of their count)."""
    n = z0.shape[1]
    pad = -n % len(devices)
    z0p = np.concatenate([z0, np.repeat(z0[:, :1], pad, axis=1)], axis=1)
    mesh = start_mesh(devices)
    z_sharded = sharded_surrogate_stage(config, mesh, problems, shard_starts(z0p, mesh))
    return np.asarray(gather(z_sharded))[:, :n]
