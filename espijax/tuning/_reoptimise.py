"""Exact re-optimisation of changed thesis problems: the check of `optimum_sensitivity`.

Each changed problem is re-optimised from the unchanged optimum z*: the exact polish (`polish_batch`,
the program `optimize` runs), the end point certified, then probed for feasible descent (`local_check`)
and, where a probe is lower, polished again from it with the step-length cap of a further polish
(`repolish`, the rounds `optimize` makes: along the curved band constraint of an optimum whose objective
peaks at a finite frequency the first polish stops ~1.5e-8 short, ESπ2 with w_N = 150/(s+20)³). Only a
certified point whose local check is verified is a re-optimum; any other says why. The re-optimum is
the local optimum the polish reaches from z*: a change of p by e^(±h) moves it by about its elasticity
times h, so that is the optimum the elasticity describes (a jump to another local optimum is not a
derivative).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .._random import fold_in, prng_key
from ._certify import certify_batch
from ._descent import OptimizeConfig
from ._local import local_check
from ._polish import polish_batch
from ._problem import select
from ._repolish import repolish
from ._results import make_optimum
from ._sensitivity import checked_data, sensitivity_problem

#: problems per compiled polish call of `reoptimise` (one shape for every batch of changes)
REOPTIMISE_BATCH = 4


class Reoptimum(NamedTuple):
    """One changed problem's re-optimisation.

    Parameters
    ----------
    z : numpy.ndarray (2,) or (5,)
        The end point's log-parameters.
    hinf : float or None
        Its certified ‖·‖∞ (None: not certified).
    verified : bool
        Certified and its local check verified: a re-optimum.
    reason : str or None
        Why it is not one (None where it is).

    Raises
    ------
    Nothing.
    """

    z: np.ndarray
    hinf: float | None
    verified: bool
    reason: str | None


def reoptimise(
    variant: int, z_opt: np.ndarray, changes: list[dict], base: dict | None = None, free: bool = False
) -> list[Reoptimum]:
    """Exact re-optimisation (module docstring) of the default problem (changed by ``base``) changed by
    each dict of ``changes``, from ``z_opt``: one `Reoptimum` per change.

    Parameters
    ----------
    variant : int
        The ESπ variant 1..4 (thesis set, nominal SISO problem).
    z_opt : numpy.ndarray (2,) or (5,)
        The start: the optimum of the unchanged problem.
    changes : list of dict
        Each a change of the problem (keys of `SENSITIVITY_PARAMS`).
    base : dict or None
        Changes of the default problem common to all (None: none).
    free : bool
        z is of the free set (default False: the thesis set).

    Returns
    -------
    list of Reoptimum
        One per change, in order.

    Raises
    ------
    InputError
        An unknown key or a bad value in ``base`` or a change (before any work).
    """
    base = checked_data("base", base)
    # each change on top of ``base`` (they used to be merged onto the default problem, which undid ``base``)
    probs = [sensitivity_problem(variant, checked_data(f"changes[{i}]", ch, base)) for i, ch in enumerate(changes)]
    cfg = OptimizeConfig(free=free)
    n, k = REOPTIMISE_BATCH, cfg.max_clusters
    out = []
    for i in range(0, len(probs), n):
        chunk = probs[i : i + n]
        real = len(chunk)
        chunk = chunk + [chunk[0]] * (n - real)  # the batch's shape is the run driver's
        # numpy leaves: strongly typed, so the avals equal `make_problems`' and its compilation is reused
        batch = jax.tree.map(lambda *x: jnp.asarray(np.stack([np.asarray(a) for a in x])), *chunk)
        z = np.broadcast_to(np.asarray(z_opt, dtype=float), (n, k, cfg.dim))
        valid = (np.arange(n)[:, None] < real) & (np.arange(k)[None, :] == 0)  # one lane per real change
        zp = np.asarray(polish_batch(free, cfg.polish_steps, batch, z, valid))
        cert = certify_batch(free, batch, zp)
        for j in range(real):
            out.append(_verified(batch, j, variant, zp[j, 0], select(cert, j, 0), cfg, fold_in(prng_key(0), i + j)))
    return out


def _verified(batch, j: int, variant: int, z: np.ndarray, cert, cfg: OptimizeConfig, key) -> Reoptimum:
    """The `Reoptimum` of problem ``j`` of ``batch`` polished to ``z``: certified, locally checked and
    polished further where a probe is lower (`repolish`)."""
    if not bool(cert.certified):
        return Reoptimum(z, None, False, "the polished point is not certified")
    prob = select(batch, j)
    optimum = make_optimum(prob, variant, z, cert, cfg.free)
    check = local_check(prob, optimum.z, cfg.free, key, objective=optimum.hinf)
    if not check.verified:
        optimum, check = repolish(batch, j, variant, optimum, check, cfg, key)
    reason = None if check.verified else f"its local check is not verified: {check.reason}"
    return Reoptimum(np.asarray(optimum.z), float(optimum.hinf), check.verified, reason)


def reoptimised(
    variant: int, z_opt: np.ndarray, changes: list[dict], base: dict | None = None, free: bool = False
) -> list[tuple[np.ndarray, float]]:
    """`reoptimise`'s ``(z, J)`` per change, each a certified point whose local check is verified.

    Parameters
    ----------
    variant : int
        The ESπ variant 1..4.
    z_opt : numpy.ndarray (2,)
        The start (the optimum of the unchanged problem).
    changes : list of dict
        Each a change of the problem (keys of `SENSITIVITY_PARAMS`).
    base : dict or None
        Changes of the default problem common to all (None: none).
    free : bool
        z is of the free set (default False).

    Returns
    -------
    list of tuple of numpy.ndarray, float
        (z, J) per change.

    Raises
    ------
    InputError
        An unknown key or a bad value.
    RuntimeError
        A change whose re-optimum is not certified or not verified locally (the reason named): the
        finite-difference check has no point there.
    """
    out = []
    for ch, r in zip(changes, reoptimise(variant, z_opt, changes, base, free), strict=True):
        if not r.verified:
            raise RuntimeError(f"re-optimisation for {ch}: {r.reason}")
        out.append((r.z, r.hinf))
    return out
