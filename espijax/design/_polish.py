"""The exact polish and the local check of a design problem's certified point.

Both read only the exact certificate (`certify_design_batch`), never the surrogate, so every point
they accept is certified and every figure they report is exact.

Polish: a mesh-adaptive direct search (MADS-like) on the certified objective. Each poll evaluates
``z ± h e_i`` and ``z ± h d_j`` (``d_j`` fresh random unit directions, so a peak-max objective's kink
is crossed diagonally, where unit directions alone may stall) in one batched certificate. The best
certified improvement is taken and the step kept; where no poll point improves, ``h`` halves,
down to ``min_step``. ``z`` is scaled per coordinate: log-scaled parameters in log units, linear ones
by their box's width; poll points and probes are projected onto the parameters' bounds.

Local check: a fresh set of probes at radii ``(1e-3, 1e-5)``, ``± e_i`` and random unit
directions; ``verified`` where no certified probe improves the objective by more than ``tol``
(relative). A "NOT verified" check names the best improvement found: a direction the polish missed.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .._random import fold_in, normal, prng_key
from ._active import _scales, polish_active_set
from ._certify import DesignCertificate, certify_design, certify_design_batch
from ._goals import Band, peak_goal
from ._problem import DesignProblem

__all__ = ["DesignLocalCheck", "local_check_design", "polish_and_check", "polish_design", "violation"]

#: relative improvement the local check ignores (the certificate's peak search agrees to ~1e-12)
LOCAL_TOL = 1e-9
#: the poll's last step [scaled units] where the active-set polish follows it: the poll finds the
#: basin's corner, the active-set polish converges in it (the poll's last halvings, 1e-3 down to 1e-7,
#: moved Table 4.1's optima by less than the active-set polish's own steps; measured on ESπ1..4)
HANDOVER_STEP = 1e-3


def _directions(n: int, count: int, key) -> np.ndarray:
    """± the n unit vectors and ± ``count`` random unit vectors: (2n + 2 count, n)."""
    eye = np.eye(n)
    r = normal(key, (count, n)) if count else np.zeros((0, n))
    r = r / np.maximum(np.linalg.norm(r, axis=1, keepdims=True), 1e-300)
    d = np.concatenate([eye, r])
    return np.concatenate([d, -d])


def violation(problem: DesignProblem, cert: DesignCertificate) -> float:
    """How far a point is from certified: 0 where certified, ∞ where the loop is unstable or outside
    the bounds, else the largest hard-goal excess: a peak's ``value/bound − 1``, a band's excess in dB,
    a lower-bounded goal's (margins, decay, damping) ``(bound − value)/max(1, |bound|)``.

    Parameters
    ----------
    problem : DesignProblem
        The problem.
    cert : DesignCertificate
        A point's certificate.

    Returns
    -------
    float
        0 (certified), a positive excess, or inf (unstable, out of bounds, or not measurable).

    Raises
    ------
    Nothing.
    """
    if cert["certified"]:
        return 0.0
    if not cert["stable"] or cert["outside_bounds"]:
        return math.inf
    worst = 0.0
    for g in problem.goals:
        fig = cert["goals"][g.name]
        if fig.get("met") is not False:
            continue
        if isinstance(g, Band):
            worst = max(worst, fig["grid_excess_db"], fig.get("interval_excess_db", -math.inf))
        elif peak_goal(g) is not None:
            worst = max(worst, fig["value"] / fig["bound"] - 1.0)
        else:
            worst = max(worst, (fig["bound"] - fig["value"]) / max(1.0, abs(fig["bound"])))
    return float(worst) if worst > 0 else math.inf  # a failed goal of no measurable excess: not restorable


def _rank(problem: DesignProblem, cert: DesignCertificate) -> tuple[float, float]:
    """Certified points first, by objective; the others by their violation."""
    return (0.0, cert["objective"]) if cert["certified"] else (1.0, violation(problem, cert))


def _best(problem: DesignProblem, certs: list[DesignCertificate], reference: tuple) -> int | None:
    """Index of the best certificate ranked below ``reference`` (None: none)."""
    best, value = None, reference
    for i, c in enumerate(certs):
        if _rank(problem, c) < value:
            best, value = i, _rank(problem, c)
    return best


def polish_design(
    problem: DesignProblem, z: np.ndarray, cert: DesignCertificate, step: float = 0.05, min_step: float = 1e-7,
    max_polls: int = 200, seed: int = 0,
) -> tuple[np.ndarray, DesignCertificate, int]:  # fmt: skip
    """Polish a point (module docstring): returns ``(z, its certificate, polls made)``. ``z`` (free,) in
    the problem's decision units; ``cert`` its certificate. An uncertified but stable point is first
    restored: the same poll lowers its `violation` until it is certified (the re-optimisation of a
    changed problem starts where a hard goal just fails); an unstable one is returned as it is.

    Parameters
    ----------
    problem : DesignProblem
        The problem.
    z : numpy.ndarray (free,)
        The start point in decision units.
    cert : DesignCertificate
        Its certificate.
    step : float
        The first poll step in scaled units (default 0.05).
    min_step : float
        The poll stops where the step falls below this (default 1e-7).
    max_polls : int
        At most this many polls (default 200).
    seed : int
        Seed of the random poll directions (default 0).

    Returns
    -------
    tuple
        ``(z, certificate, polls)``: the polished point, its certificate, the polls made.

    Raises
    ------
    InputError
        A poll point whose parameters are out of their domain (a linear parameter cannot be; a log one
        is positive by construction).
    """
    n = len(problem.free)
    if n == 0 or not math.isfinite(violation(problem, cert)):
        return np.asarray(z, dtype=np.float64), cert, 0
    z, scale, h, polls = np.asarray(z, dtype=np.float64), _scales(problem), float(step), 0
    key = prng_key(seed)
    while h >= min_step and polls < max_polls:
        d = _directions(n, n, fold_in(key, polls))
        trial = np.clip(z + h * d * scale, *problem.z_limits())  # a poll along an active bound
        certs = certify_design_batch(problem, trial)
        polls += 1
        i = _best(problem, certs, _rank(problem, cert))
        if i is None:
            h *= 0.5
        else:
            z, cert = trial[i], certs[i]
    return z, cert, polls


@dataclasses.dataclass(frozen=True)
class DesignLocalCheck:
    """Probes around a certified point: ``verified`` when none that is certified improves the
    objective by more than ``tol`` (relative); ``best_relative_improvement`` = (J* − min J_probe)/J*.

    Parameters
    ----------
    probes : int
        Probes evaluated.
    certified_probes : int
        Of them certified.
    best_relative_improvement : float
        (J* − min certified J_probe)/J* (0 where none improves).
    radii : tuple of float
        The probe radii in scaled units.
    tol : float
        The relative improvement ignored.

    Raises
    ------
    Nothing.
    """

    probes: int
    certified_probes: int
    best_relative_improvement: float
    radii: tuple[float, ...]
    tol: float

    @property
    def verified(self) -> bool:
        return self.best_relative_improvement <= self.tol

    def as_json(self) -> dict:
        return dataclasses.asdict(self) | {"verified": self.verified}


def local_check_design(
    problem: DesignProblem, z: np.ndarray, cert: DesignCertificate, radii=(1e-3, 1e-5), seed: int = 1,
    tol: float = LOCAL_TOL,
) -> DesignLocalCheck:  # fmt: skip
    """The local check of a certified point (module docstring): ``± e_i`` and ``2n`` random unit
    directions per radius, in the polish's scaled units (so one compiled batch of the polish's size).

    Parameters
    ----------
    problem : DesignProblem
        The problem.
    z : numpy.ndarray (free,)
        The point in decision units.
    cert : DesignCertificate
        Its certificate (certified).
    radii : tuple of float
        Probe radii in scaled units (default (1e-3, 1e-5)).
    seed : int
        Seed of the random directions (default 1).
    tol : float
        The relative improvement ignored (default `LOCAL_TOL`).

    Returns
    -------
    DesignLocalCheck
        The probes, how many are certified, the best relative improvement; ``verified``.

    Raises
    ------
    Nothing.
    """
    n = len(problem.free)
    z, scale = np.asarray(z, dtype=np.float64), _scales(problem)
    probes = certified = 0
    best = 0.0
    for k, r in enumerate(radii):
        if n == 0:
            break
        probe = np.clip(z + r * _directions(n, n, fold_in(prng_key(seed), k)) * scale, *problem.z_limits())
        certs = certify_design_batch(problem, probe)
        probes += len(certs)
        ok = [c["objective"] for c in certs if c["certified"]]
        certified += len(ok)
        if ok:
            best = max(best, (cert["objective"] - min(ok)) / cert["objective"])
    return DesignLocalCheck(probes, certified, float(best), tuple(float(r) for r in radii), float(tol))


def polish_and_check(
    problem: DesignProblem, z: np.ndarray, cert: DesignCertificate, seed: int = 0, active_set: bool = False
) -> tuple[np.ndarray, DesignCertificate, int, DesignLocalCheck]:
    """Polish a certified point, certify the result with the one-point program, check it locally.

    The polished point is certified again by `certify_design` (the program `evaluate` runs), so its
    printed values give the reported certificate to the bit; where that certificate is not certified
    (the batched program's last bits decided), the start point stands, unpolished.

    Parameters
    ----------
    problem : DesignProblem
        The problem.
    z : numpy.ndarray (free,)
        A certified point in decision units.
    cert : DesignCertificate
        Its certificate.
    seed : int
        Seed of the polish's directions; the local check's is ``seed + 1`` (default 0).
    active_set : bool
        Follow the poll, stopped at the step `HANDOVER_STEP`, by the active-set polish
        (`polish_active_set`; its iterations count as polls) (default False).

    Returns
    -------
    tuple
        ``(z, certificate, polls, local check)``.

    Raises
    ------
    Nothing.
    """
    zp, cp, polls = polish_design(problem, z, cert, seed=seed, **({"min_step": HANDOVER_STEP} if active_set else {}))
    if active_set:
        zp, _, more = polish_active_set(problem, zp, cp)
        polls += more
    single = certify_design(problem, zp)
    if not single["certified"]:
        zp, single, polls = np.asarray(z, dtype=np.float64), cert, 0
    return zp, single, polls, local_check_design(problem, zp, single, seed=seed + 1)
