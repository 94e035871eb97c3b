"""Polish again where the local check fails: `repolish`, up to `POLISH_ROUNDS` rounds, and the reason
given where the point stays unverified (no certified progress, or still improving towards an edge)."""

from __future__ import annotations

import dataclasses
import math

import jax
import numpy as np

from ._certify import certify_batch
from ._descent import OptimizeConfig
from ._local import local_check
from ._polish import REPOLISH_STEP_SCALE, polish_batch
from ._problem import Problem, select
from ._results import make_optimum

#: further polishes of a best point whose local check finds a better feasible probe
POLISH_ROUNDS = 4


def repolish(problems: Problem, i: int, variant: int, optimum, check, config: OptimizeConfig, key):
    """``(optimum, check)`` of problem ``i`` after up to `POLISH_ROUNDS` further polishes of a best point
    whose local check failed: each polish (its step-length cap `REPOLISH_STEP_SCALE`, the steps along a
    curved constraint being short) starts afresh (its step length reset) from the check's best
    feasible probe (the descent it found; the point itself where there is none), its end point is
    certified again and replaces the optimum only if certified and lower, and is checked again.

    The polish stops at ``polish_steps`` steps or where its step length collapses; off the thesis
    problem a curved vertex can need more (``--plant dK=0.8,dtheta=0.3,dq=0.05``, ESπ2: the first
    check's best probe was 4.3e-8 lower, one more polish of 400 steps verified it). Where the rounds end
    unverified, the check's ``reason`` says why: the polish made no certified progress (it stalls
    there), or the rounds ran out while it still improved (how far J fell and the point moved: ESπ4
    with ``--weight KN=150,wc=20`` drifts towards m/M → 0, 1.6e-9 a round)."""
    one = jax.tree.map(lambda a: a[i : i + 1], problems)
    prob_i = select(problems, i)
    rounds, reason, first = 0, None, optimum
    while not check.verified and rounds < POLISH_ROUNDS:
        rounds += 1
        start = optimum.z if check.best_point is None else check.best_point  # the probe's descent, if any
        start = np.asarray(start)[None, None, :]
        z = np.asarray(polish_batch(config.free, config.polish_steps, one, start, None, REPOLISH_STEP_SCALE))
        cert = select(certify_batch(config.free, one, z), 0, 0)
        if not (bool(cert.certified) and float(cert.hinf) < optimum.hinf):
            reason = (
                f"the polish makes no certified progress from this point ({rounds} further polish(es)); "
                f"a feasible probe is {check.best_relative_improvement:.1e} lower (relative)"
            )
            break
        optimum = make_optimum(prob_i, variant, z[0, 0], cert, config.free)
        check = local_check(prob_i, optimum.z, config.free, key, objective=optimum.hinf)
    if not check.verified and reason is None:
        reason = _still_improving(first, optimum, rounds, config.polish_steps, check.best_relative_improvement)
    return optimum, dataclasses.replace(check, polish_rounds=rounds, reason=reason)


def _still_improving(first, optimum, rounds: int, steps: int, lower: float) -> str:
    """Why a point still improving after the rounds is not verified: how far J fell, and the parameter that
    moved most; where it moved by more than a factor e, the infimum lies towards its 0 or ∞ (the edge of
    the parameter space: measured, ESπ4 with w_N = 150/(s+20)³, m/M from 0.0071 to 0.00045 as J fell)."""
    fell = (first.hinf - optimum.hinf) / first.hinf
    a, b = dict(first.named), dict(optimum.named)
    logs = {k: math.log(b[k] / a[k]) for k in a if k in b and a[k] > 0 and b[k] > 0}
    head = f"still improving after {rounds} further polishes of {steps} steps: J fell by {fell:.1e} (relative)"
    tail = f"and a probe is {lower:.1e} lower still"
    if not logs:
        return f"{head}, {tail}"
    k = max(logs, key=lambda n: abs(logs[n]))
    went = f"as {k} went from {a[k]:.4g} to {b[k]:.4g}"
    if abs(logs[k]) > 1:
        edge = "0" if logs[k] < 0 else "∞"
        where = f"the infimum lies towards {k} → {edge}, the edge of the parameter space (not attained)"
        return f"{head} {went}, {tail}: {where}"
    return f"{head} {went}, {tail}: a flat valley"
