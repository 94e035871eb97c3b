"""One-stop exact evaluation of a controller: the figures `espijax evaluate` prints."""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

from .._aot import kernel
from .._errors import NumericalError
from .._json import number
from ..model import (
    Controller,
    Plant,
    Reference,
    Weight,
    check_controller,
    check_problem,
    check_variant,
    merged_params,
    objective_row,
    physical_dict,
    poly,
    transfer_functions,
)
from ._analysis import band_excess, impedance_margin_grid, poles_from_roots, poles_kernel
from ._freq import CONSTRAINT_INTERVAL, float64_fields
from ._peak import Peak, guarded_peak, is_hurwitz, peak_gain, routh_first_column

#: a Routh first-column entry smaller than this, relative to the largest one (the variable scaled by
#: the roots' geometric mean), means a closed-loop pole within about this distance of the imaginary
#: axis relative to the coefficient scale, or roots spread beyond what float64 separates: the float
#: test cannot decide stability there (Km = 1e-300 on ESπ3: an entry 1e-243 of the largest)
AXIS_RESOLUTION = 1e-12

#: the figures whose value depends on the float stability decision (JSON keys)
STABILITY_FIGURES = (
    "stable",
    "hinf",
    "peak_frequency",
    "max_pole_real",
    "min_pole_damping",
    "ms_db",
    "ms_frequency",
    "mt_db",
    "mt_frequency",
)
#: the figures of the exact band search on [0.1, 1000] rad/s
CONTINUOUS_FIGURES = ("impedance_margin_continuous_db", "impedance_margin_frequency")


@dataclasses.dataclass(frozen=True)
class Evaluation:
    """Exact figures of one controller. ``hinf`` is inf for unstable or improper loops.

    Margins in dB (<= 0 feasible); ``ms_db``/``mt_db`` are 20 log10 of ‖S‖∞, ‖T‖∞.

    ``unresolved`` names the figures (JSON keys) that float64 cannot compute at this point and
    ``float64_reason`` says why; those figures are NaN (``null`` in JSON, never ``inf``) and
    ``stable`` is None there: the exact proof (`espijax.prove_point`) decides such a point.

    Parameters
    ----------
    variant : int
        The ESπ variant.
    named : dict
        The thesis parameters the controller came from (may be empty).
    physical : dict
        Kq, Km, Dq, Deta, m (None where unused).
    hinf, peak_frequency : float
        J = ‖[w_N N, D]‖∞ and where it is attained [rad/s].
    impedance_margin_db : float
        The band excess on the thesis grid [dB].
    impedance_margin_continuous_db, impedance_margin_frequency : float
        The band excess on [0.1, 1000] rad/s [dB] and its frequency [rad/s].
    stable : bool or None
        Routh–Hurwitz stability (None where float64 cannot decide).
    max_pole_real : float
        The largest pole real part [1/s].
    poles, damping : numpy.ndarray
        The closed-loop poles [1/s] and their damping ratios.
    ms_db, ms_frequency, mt_db, mt_frequency : float
        20 log10 ‖S‖∞, 20 log10 ‖T‖∞ [dB] and their frequencies [rad/s].
    band : float
        The band [dB].
    unresolved : tuple of str
        The figures float64 cannot compute (NaN).
    float64_reason : str or None
        Why.

    Raises
    ------
    Nothing.
    """

    variant: int
    named: dict
    physical: dict
    hinf: float
    peak_frequency: float
    impedance_margin_db: float
    impedance_margin_continuous_db: float
    impedance_margin_frequency: float
    stable: bool
    max_pole_real: float
    poles: np.ndarray
    damping: np.ndarray
    ms_db: float
    ms_frequency: float
    mt_db: float
    mt_frequency: float
    band: float
    unresolved: tuple[str, ...] = ()
    float64_reason: str | None = None

    @property
    def feasible(self) -> bool:
        return bool(self.impedance_margin_db <= 0.0)

    @property
    def min_damping(self) -> float | None:
        """The smallest damping ratio of the closed-loop poles (None without poles)."""
        return float(np.min(self.damping)) if len(self.damping) else None

    @property
    def certified(self) -> bool:
        """Stable, grid constraint met and a finite exact H∞."""
        return bool(self.stable) and self.feasible and math.isfinite(self.hinf)

    def to_json(self) -> dict:
        num = number
        return {
            "variant": self.variant,
            # the thesis's m is the ratio m/M; "m" is the physical mass [kg m²]
            "params": merged_params(self.named, self.physical),
            "hinf": num(self.hinf),
            "peak_frequency": num(self.peak_frequency),
            "impedance_margin_db": num(self.impedance_margin_db),
            "impedance_margin_continuous_db": num(self.impedance_margin_continuous_db),
            "impedance_margin_frequency": num(self.impedance_margin_frequency),
            "feasible": self.feasible,
            "stable": self.stable,
            "certified": self.certified,
            "max_pole_real": num(self.max_pole_real),
            "min_pole_damping": num(self.min_damping),
            "ms_db": num(self.ms_db),
            "ms_frequency": num(self.ms_frequency),
            "mt_db": num(self.mt_db),
            "mt_frequency": num(self.mt_frequency),
            "float64": {
                "resolved": not self.unresolved,
                "unresolved": list(self.unresolved),
                "reason": self.float64_reason,
            },
        }


# the variant is traced: one program serves ESπ0-4, shared between processes; one point per call,
# so XLA's level 0 (measured: cold evaluate 5.3 s against 6.2 s, the same warm run)
@kernel(cpu_options={"xla_backend_optimization_level": 0})
def _evaluate_kernel(variant, c: Controller, plant: Plant, ref: Reference, weight: Weight, band) -> dict:
    """Every exact figure of one loop in one program: the peaks (objective row, S, T), the grid
    and continuous impedance margins, the poles (roots of P) and whether P is Hurwitz."""
    tfs = transfer_functions(variant, c, plant, ref)
    row = objective_row(variant, c, plant, weight)
    S, T, zr = tfs["S"], tfs["T"], tfs["Z_over_ZV"]
    polys = (row.num, row.den, S.num, S.den, T.num, zr.num, zr.den)
    # the five peaks as one loop over (row, S, T on [0, ∞]; Z/Z_V, Z_V/Z on the constraint interval),
    # the SISO ones as rows with a zero second entry (which adds exact zeros): one copy of the peak
    # search in the compiled program, whose size is the cost of a cold start (its compile) and of a
    # warm one (its load), not its run time
    L = max(p.shape[-1] for p in polys)
    zero = jnp.zeros(L)
    siso = lambda p: jnp.stack([poly.pad(p, L), zero])  # noqa: E731
    nums = jnp.stack([poly.pad(row.num, L), siso(S.num), siso(T.num), siso(zr.num), siso(zr.den)])
    dens = jnp.stack([poly.pad(p, L) for p in (row.den, S.den, T.den, zr.den, zr.num)])
    lo, hi = CONSTRAINT_INTERVAL
    bounds = jnp.array([[0.0, jnp.inf]] * 3 + [[lo, hi]] * 2)
    peaks = jax.lax.map(lambda a: peak_gain(a[0], a[1], a[2][0], a[2][1]), (nums, dens, bounds))
    obj, ms, mt, up, down = (Peak(peaks.value[i], peaks.frequency[i]) for i in range(5))
    obj, ms, mt = (guarded_peak(nums[i], dens[i], pk) for i, pk in enumerate((obj, ms, mt)))
    cont, cont_f = band_excess(up, down, band)
    P, roots, valid, w_ref = poles_kernel(variant, c, plant)
    return {
        "finite": jnp.all(jnp.stack([jnp.all(jnp.isfinite(p)) for p in polys])),
        "hinf": obj.value,
        "peak_frequency": obj.frequency,
        "grid_margin": impedance_margin_grid(variant, c, plant, ref, band),
        "continuous_margin": cont,
        "continuous_frequency": cont_f,
        "ms": ms.value,
        "ms_frequency": ms.frequency,
        "mt": mt.value,
        "mt_frequency": mt.frequency,
        "roots": roots,
        "roots_valid": valid,
        "roots_scale": w_ref,
        "hurwitz": is_hurwitz(P),
        "routh_ratio": _routh_ratio(P),
    }


def _routh_ratio(P) -> jax.Array:
    """``min |first column| / max |first column|`` of P's Routh array (0 for an exact zero entry)."""
    first, valid = routh_first_column(P)
    a = jnp.where(valid, jnp.abs(first), jnp.nan)
    return jnp.nanmin(a) / jnp.nanmax(a)


def float64_limits(k: dict, grid_margin: float, continuous_margin: float) -> tuple[tuple[str, ...], str | None]:
    """The figures float64 cannot compute at this point, and why (``((), None)`` where it can).

    - a Routh first-column entry below `AXIS_RESOLUTION` of the largest (NaN: non-finite): a pole
      within about 1e-12 of the axis relative to the coefficient scale; the stability decision and
      every figure that rests on it (`STABILITY_FIGURES`) are out of reach;
    - a NaN grid margin: the grid band;
    - a NaN continuous margin, or one below the grid's (the grid points lie in [0.1, 1000] rad/s, so
      the exact maximum over the interval is at least theirs): the continuous band search.
    """
    figures, why = [], []
    ratio = float(k["routh_ratio"])
    if not ratio >= AXIS_RESOLUTION:
        figures += STABILITY_FIGURES
        why.append(
            f"the smallest Routh first-column entry is {ratio:.3g} × the largest (below {AXIS_RESOLUTION:g}): "
            f"a closed-loop pole within about {AXIS_RESOLUTION:g} of the imaginary axis relative to the "
            "coefficient scale, or poles spread further than float64 separates, so float64 cannot decide stability"
        )
    if math.isnan(grid_margin):
        figures += ("impedance_margin_db",)
        why.append("the impedance ratio on the thesis grid is not a float64 number (0/0 or ∞/∞)")
    if math.isnan(continuous_margin) or continuous_margin < grid_margin - 1e-9:
        figures += CONTINUOUS_FIGURES
        why.append(
            "float64's band search on [0.1, 1000] rad/s "
            + ("failed" if math.isnan(continuous_margin) else "found less than the grid points inside it")
        )
    return tuple(figures), ("; ".join(why) or None)


def prefetch_evaluate(priority: int = 0):
    """Compile `evaluate`'s program (one for every variant and problem) on the background thread.

    Parameters
    ----------
    priority : int
        The queue priority (`espijax.Kernel.prefetch`; lower runs first, default 0).

    Returns
    -------
    concurrent.futures.Future or None
        The compilation job, or None where the program is compiled already.

    Raises
    ------
    Nothing: a failed compilation surfaces at `evaluate`'s call.
    """
    s, i = jax.ShapeDtypeStruct((), np.float64), jax.ShapeDtypeStruct((), np.int64)
    fill = lambda cls: cls(*(s for _ in cls._fields))  # noqa: E731
    return _evaluate_kernel.prefetch(
        i, fill(Controller), fill(Plant), fill(Reference), fill(Weight), s, priority=priority
    )


def evaluate(
    variant: int,
    c: Controller,
    plant: Plant = Plant(),
    ref: Reference = Reference(),
    weight: Weight = Weight(),
    band: float = 6.0,
    named: dict | None = None,
) -> Evaluation:
    """All exact figures of ESπ``variant`` with physical parameters ``c`` on the thesis's SISO loop (3.19).

    The objective J = ‖[w_N N, D]‖∞ and its peak frequency by the exact peak search; the band excess
    max_ω |20 log10 |Z/Z_V|| − band on the thesis grid and on [0.1, 1000] rad/s (continuous); stability
    (Routh–Hurwitz), the closed-loop poles and their damping; M_S = ‖S‖∞ and M_T = ‖T‖∞ in dB.
    One compiled program (for every variant) computes them all.

    Parameters
    ----------
    variant : int
        The ESπ variant 0..4.
    c : Controller
        The physical parameters (`from_thesis`, `free_controller`).
    plant : Plant
        The plant (default: the thesis's M = 1, B = 0.598, K = 374).
    ref : Reference
        The ESπV reference Z_V (default Kv = 200 N m/rad, ζ = 0.7).
    weight : Weight
        The noise weight w_N (default KN = 150, wc = 100 rad/s).
    band : float
        The impedance band [dB] (default 6).
    named : dict or None
        The thesis parameters the controller came from, echoed in the result (None: none).

    Returns
    -------
    Evaluation
        Every figure (``hinf``, ``peak_frequency``, ``impedance_margin_db`` (≤ 0 inside the band),
        ``impedance_margin_continuous_db``, ``stable``, ``poles``, ``ms_db``, ``mt_db``, ...); ``unresolved``
        names the figures float64 cannot compute at this point (NaN), which the exact proof decides.

    Raises
    ------
    InputError
        Before any work: a variant outside 0..4, an element the variant uses, a plant, reference, weight
        or band value that is not positive and finite.
    NumericalError
        The closed-loop coefficients overflow float64 (beyond 1.8e308).
    """
    variant = check_variant(variant)
    check_problem(plant, ref, weight, band)
    check_controller(variant, c)
    f64 = float64_fields
    k = _evaluate_kernel(np.int64(variant), f64(c), f64(plant), f64(ref), f64(weight), np.float64(band))
    k = {name: np.asarray(x) for name, x in k.items()}
    if not k["finite"]:
        # then no figure would mean anything, and 'unstable' would be a lie
        raise NumericalError(
            f"ESπ{variant}: the closed-loop polynomial coefficients overflow float64 (beyond 1.8e308); "
            "these parameters cannot be evaluated in double precision"
        )
    poles = poles_from_roots(k["roots"], k["roots_valid"], k["roots_scale"], bool(k["hurwitz"]))
    unresolved, reason = float64_limits(k, float(k["grid_margin"]), float(k["continuous_margin"]))
    ev = Evaluation(
        variant=variant,
        named=dict(named or {}),
        physical=physical_dict(variant, c),
        hinf=float(k["hinf"]),
        peak_frequency=float(k["peak_frequency"]),
        impedance_margin_db=float(k["grid_margin"]),
        impedance_margin_continuous_db=float(k["continuous_margin"]),
        impedance_margin_frequency=float(k["continuous_frequency"]),
        stable=poles.stable,
        max_pole_real=poles.max_real,
        poles=poles.poles,
        damping=poles.damping,
        ms_db=float(20 * np.log10(float(k["ms"]))),
        ms_frequency=float(k["ms_frequency"]),
        mt_db=float(20 * np.log10(float(k["mt"]))),
        mt_frequency=float(k["mt_frequency"]),
        band=float(band),
    )
    return _blank(ev, unresolved, reason) if unresolved else ev


_FIELDS = {  # JSON key -> Evaluation field, where they differ
    "max_pole_real": "max_pole_real",
    "min_pole_damping": "damping",
    "impedance_margin_db": "impedance_margin_db",
    "impedance_margin_continuous_db": "impedance_margin_continuous_db",
    "impedance_margin_frequency": "impedance_margin_frequency",
}


def _blank(ev: Evaluation, unresolved: tuple[str, ...], reason: str) -> Evaluation:
    """``ev`` with the ``unresolved`` figures NaN (``stable``: None), never a made-up inf."""
    out = {"unresolved": unresolved, "float64_reason": reason}
    for key in unresolved:
        field = _FIELDS.get(key, key)
        if field == "stable":
            out[field] = None
        elif field == "damping":
            out[field] = np.full_like(ev.damping, np.nan)
        else:
            out[field] = math.nan
    return dataclasses.replace(ev, **out)
