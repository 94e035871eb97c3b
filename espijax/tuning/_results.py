"""Result types: a certified optimum, one variant's multi-start result, and clustering of end points."""

from __future__ import annotations

import dataclasses

import jax
import numpy as np

from .._json import number
from ..model import Controller, merged_params, physical_dict, thesis_named
from ..response import Evaluation
from ._certify import Certificate
from ._local import LocalCheck
from ._problem import Problem, controller_from_z


def cluster(z: np.ndarray, values: np.ndarray, tol: float) -> list[int]:
    """Greedy clustering of points z (n, dim) by ∞-norm distance in log space: in the order of
    ``values`` (n,), a point with a finite value is a new representative when
    ``max_d |z_i,d - z_r,d| > tol`` for every representative r so far. Returns the
    representatives' indices, best first.

    One vectorised distance test per point against all representatives (at 4 × 1024 starts
    the pairwise Python loop took 1.7 s of a 12 s run).

    Parameters
    ----------
    z : numpy.ndarray (n, dim)
        Points in log space.
    values : numpy.ndarray (n,)
        Their objective values (non-finite: skipped).
    tol : float
        The ∞-norm radius of a cluster.

    Returns
    -------
    list of int
        The representatives' indices, best first.

    Raises
    ------
    Nothing.
    """
    z = np.asarray(z)
    reps: list[int] = []
    for i in np.argsort(values):
        if np.isfinite(values[i]) and (not reps or np.all(np.max(np.abs(z[i] - z[reps]), axis=-1) > tol)):
            reps.append(int(i))
    return reps


@dataclasses.dataclass
class Optimum:
    """A certified (or, as ``least_infeasible``, a rejected) point with its exact figures.

    Parameters
    ----------
    z : numpy.ndarray (dim,)
        Log-parameters.
    controller : Controller
        The physical parameters.
    named : dict
        The thesis parameters by name (empty for the free set).
    physical : dict
        Kq, Km, Dq, Deta, m (None where unused).
    hinf : float
        J = ‖[w_N N, D]‖∞ (the worst plant's over a plant set).
    peak_frequency : float
        Where J is attained [rad/s].
    margin_db : float
        The band excess on the thesis grid [dB] (≤ 0 inside).
    stable : bool
        Routh–Hurwitz stability.

    Raises
    ------
    Nothing.
    """

    z: np.ndarray
    controller: Controller
    named: dict
    physical: dict
    hinf: float
    peak_frequency: float
    margin_db: float
    stable: bool


@dataclasses.dataclass
class VariantResult:
    """Result of one variant's multi-start sweep; ``best`` is None if nothing was certified.

    Parameters
    ----------
    variant : int
        The ESπ variant.
    starts : int
        Random starts run.
    feasible_starts : int
        End points certified.
    best : Optimum or None
        The certified optimum of least J (None: nothing certified).
    distinct_optima : list of Optimum
        The distinct certified local optima, best first.
    local_check : LocalCheck or None
        The local-optimality probe of ``best``.
    least_infeasible : Optimum or None
        Where nothing was certified, the point of least band excess.
    seconds : float
        Wall time of the variant's run [s].
    unverified_points : int
        Certified polished points that failed the local check (not reported as optima).
    evaluation : Evaluation or None
        `evaluate` of ``best`` (set by callers).
    thesis : Evaluation or None
        `evaluate` of the Table 4.1 point, where it applies (set by callers).

    Raises
    ------
    Nothing.
    """

    variant: int
    starts: int
    feasible_starts: int
    best: Optimum | None
    distinct_optima: list[Optimum]
    local_check: LocalCheck | None
    least_infeasible: Optimum | None
    seconds: float
    unverified_points: int = 0  # certified polished points that failed the local check (not reported as optima)
    evaluation: Evaluation | None = None  # full `Evaluation` of the best point (set by callers)
    thesis: Evaluation | None = None  # `Evaluation` of the Table 4.1 point, where it applies

    def to_json(self) -> dict:
        num = number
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


def make_optimum(problem: Problem, variant: int, z: np.ndarray, cert: Certificate, free: bool) -> Optimum:
    """The `Optimum` of log-parameters z with the figures of its certificate."""
    c = controller_from_z(problem, np.asarray(z), free)
    return Optimum(
        z=np.asarray(z),
        controller=jax.tree.map(float, c),
        named={} if free else thesis_named(variant, np.exp(z)),
        physical=physical_dict(variant, c),
        hinf=float(cert.hinf),
        peak_frequency=float(cert.peak_frequency),
        margin_db=float(cert.margin_db),
        stable=bool(cert.stable),
    )
