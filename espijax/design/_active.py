"""The active-set polish of a design problem: projected steps along the active band constraints.

The poll of `polish_design` stalls where the optimum sits on band constraints at neighbouring grid
points (the thesis's ESπ2: |Z/Z_V| at 40 and 41 rad/s, nearly parallel constraints, a thin feasible
wedge). This stage, after the poll, linearises the objective J and every band's signed excess
``c_k`` (each plant, grid point and side, in dB) by central differences on the exact certificate
(``z ± δ e_i``, scaled units), and proposes, for each nested active set A (the most nearly active
components, at most n of them, down to none):

    d = A⁺ (-η - c_A) + ℓ t,    t = -(I - A⁺A) ∇J / ‖·‖

(restoration onto ``c_A = -η`` plus a step ℓ along the projected descent direction, for a ladder of
ℓ), each corrected once more onto ``c_A = -η`` from its own certificate (the constraints' curvature).
η = 1e-8 dB, the thesis pipeline's margin inside the band. The best certified candidate that lowers
J is taken; where none does the ladder shrinks tenfold, down to ``min_step``. Every point is judged
by the exact certificate (`certify_design_batch`) alone, so every accepted point is certified.
"""

from __future__ import annotations

import math

import numpy as np

from ._certify import DesignCertificate, certify_design_batch
from ._problem import DesignProblem

__all__ = ["polish_active_set"]

#: the target distance inside the band [dB] (the thesis pipeline's margin)
MARGIN_DB = 1e-8
#: the central differences' step in scaled units
FD_STEP = 1e-6
#: the ladder of step lengths, relative to the last accepted step's: three, so that with the
#: restoration a problem of n parameters has at most 1 + 3n candidates, one batch of 4n (with
#: (10, 3, 1, 0.3), two); up to 30 times longer, as a step restored onto a new active set is short
#: and the next ones grow again (Table 4.1's ESπ4: 20 iterations, not 30)
LADDER = (30.0, 3.0, 1.0)
#: restorations of a trial onto its active set (a Newton step each, the Jacobian of the start point)
CORRECTIONS = 3
#: components within this of the band's edge [dB] are candidates for the active set
ACTIVE_DB = 0.05


def _scales(problem: DesignProblem) -> np.ndarray:
    """The scaled units of the polishes: log-scaled parameters in log units, linear ones by their box's width."""
    return np.array([1.0 if p.log else p.box[1] - p.box[0] for p in problem.free], dtype=np.float64)


def _batch(problem: DesignProblem, points: list[np.ndarray], size: int) -> list[DesignCertificate]:
    """Certificates of ``points`` in calls of ``size`` rows (padded by repeating the first): one program."""
    out = []
    for k in range(0, len(points), size):
        chunk = points[k : k + size]
        rows = np.array(chunk + [chunk[0]] * (size - len(chunk)))
        out += certify_design_batch(problem, rows)[: len(chunk)]
    return out


def _restore(A: np.ndarray, r: np.ndarray) -> np.ndarray:
    """The least-norm d with ``A d = r`` (``pinv``; zero for an empty A)."""
    return np.linalg.pinv(A, rcond=1e-10) @ r if A.size else np.zeros(A.shape[1])


def _candidates(gJ, G, c, n, ladder):
    """The trial steps and, for each, the active set it restores: ``[(d, A indices), ...]``."""
    order = [int(k) for k in np.argsort(-c) if c[k] > -ACTIVE_DB][:n]
    out = []
    for size in range(len(order), -1, -1):
        idx = order[:size]
        A = G[idx]
        d0 = _restore(A, -MARGIN_DB - c[idx])
        P = np.eye(n) - (np.linalg.pinv(A, rcond=1e-10) @ A if A.size else 0.0)
        t = -P @ gJ
        norm = np.linalg.norm(t)
        if size < n and norm > 0:
            out += [(d0 + ell * t / norm, idx) for ell in ladder]
        else:
            out.append((d0, idx))
    return out


def _corrected(problem, points, sets, G, scale, limits, size):
    """Every point's certificate, and up to `CORRECTIONS` rounds of the points not yet certified
    restored onto their active set's ``c_A = -η`` again (each from its own certificate): all points
    evaluated and their certificates."""
    certs = _batch(problem, points, size)
    trials, out = list(points), list(certs)
    for _ in range(CORRECTIONS):
        redo = [k for k, c in enumerate(certs) if not c["certified"] and c["stable"] and len(sets[k])]
        if not redo:
            break
        points = [np.clip(points[k] + _restore(G[sets[k]], -MARGIN_DB - certs[k].band_excesses[sets[k]]) * scale,
                          *limits) for k in redo]  # fmt: skip
        sets = [sets[k] for k in redo]
        certs = _batch(problem, points, size)
        trials += points
        out += certs
    return trials, out


def polish_active_set(
    problem: DesignProblem, z: np.ndarray, cert: DesignCertificate, step: float = 1e-2, min_step: float = 1e-9,
    max_iters: int = 60,
) -> tuple[np.ndarray, DesignCertificate, int]:  # fmt: skip
    """The active-set polish of a certified point (module docstring): ``(z, certificate, iterations)``.
    A problem without a band, or a point that is not certified, is returned as it is.

    Parameters
    ----------
    problem : DesignProblem
        The problem.
    z : numpy.ndarray (free,)
        A certified point in decision units.
    cert : DesignCertificate
        Its certificate.
    step : float
        The ladder's first length in scaled units (default 1e-2).
    min_step : float
        The polish stops where the ladder falls below this (default 1e-9).
    max_iters : int
        At most this many iterations (default 60).

    Returns
    -------
    tuple
        ``(z, certificate, iterations)``.

    Raises
    ------
    Nothing.
    """
    n = len(problem.free)
    if n == 0 or not cert["certified"] or not getattr(cert, "band_excesses", np.zeros(0)).size:
        return np.asarray(z, dtype=np.float64), cert, 0
    z, scale, ell, size = np.asarray(z, dtype=np.float64), _scales(problem), float(step), 4 * n
    lo, hi = problem.z_limits()
    for it in range(max_iters):
        fd = _batch(problem, [z + s * FD_STEP * scale * e for e in np.eye(n) for s in (1, -1)], size)
        if not all(c["stable"] and math.isfinite(c["objective"]) for c in fd):
            return z, cert, it
        gJ = np.array([(fd[2 * i]["objective"] - fd[2 * i + 1]["objective"]) for i in range(n)]) / (2 * FD_STEP)
        G = np.stack([fd[2 * i].band_excesses - fd[2 * i + 1].band_excesses for i in range(n)], axis=1) / (2 * FD_STEP)
        ladder = [ell * f for f in LADDER]
        cands = _candidates(gJ, G, cert.band_excesses, n, ladder)
        trials, certs = _corrected(problem, [np.clip(z + d * scale, lo, hi) for d, _ in cands],
                                   [idx for _, idx in cands], G, scale, (lo, hi), size)  # fmt: skip
        ok = [i for i, c in enumerate(certs) if c["certified"] and c["objective"] < cert["objective"]]
        if not ok:
            ell *= 0.1
            if ell < min_step:
                return z, cert, it + 1
            continue
        best = min(ok, key=lambda i: certs[i]["objective"])
        moved = float(np.linalg.norm((trials[best] - z) / scale))
        z, cert = trials[best], certs[best]
        ell = max(min(moved, 1.0), min_step)
    return z, cert, max_iters
