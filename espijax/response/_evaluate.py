"""One-stop exact evaluation of a controller: the figures `espijax evaluate` prints."""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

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
    transfer_functions,
)
from ._analysis import closed_loop_poles, continuous_margin, impedance_margin_grid
from ._peak import hinf_norm


@dataclasses.dataclass(frozen=True)
class Evaluation:
    """Exact figures of one controller. ``hinf`` is inf for unstable or improper loops.

    Margins in dB (<= 0 feasible); ``ms_db``/``mt_db`` are 20 log10 of ‖S‖∞, ‖T‖∞.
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
        return self.stable and self.feasible and math.isfinite(self.hinf)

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
        }


@jax.jit  # the variant is traced: one compilation serves ESπ0-4
def _functions(variant: int, c: Controller, plant: Plant, ref: Reference, weight: Weight, band):
    tfs = transfer_functions(variant, c, plant, ref)
    row = objective_row(variant, c, plant, weight)
    grid = impedance_margin_grid(variant, c, plant, ref, band)
    return row, tfs["S"], tfs["T"], tfs["Z_over_ZV"], grid


def _exact_figures(variant: int, c: Controller, plant: Plant, ref: Reference, weight: Weight, band):
    """The peaks of one loop; `NumericalError` first if a closed-loop coefficient overflows float64
    (then no figure would mean anything, and 'unstable' would be a lie)."""
    # the peak kernels are jitted once per shape and shared by all variants
    row, S, T, zr, grid = _functions(variant, c, plant, ref, weight, band)
    polys = (row.num, row.den, S.num, S.den, T.num, zr.num, zr.den)
    if not all(bool(np.all(np.isfinite(np.asarray(p)))) for p in polys):
        raise NumericalError(
            f"ESπ{variant}: the closed-loop polynomial coefficients overflow float64 (beyond 1.8e308); "
            "these parameters cannot be evaluated in double precision"
        )
    obj = hinf_norm(row.num, row.den)
    cont, cont_f = continuous_margin(zr, band)
    return obj, grid, cont, cont_f, hinf_norm(S.num, S.den), hinf_norm(T.num, T.den)


def evaluate(
    variant: int,
    c: Controller,
    plant: Plant = Plant(),
    ref: Reference = Reference(),
    weight: Weight = Weight(),
    band: float = 6.0,
    named: dict | None = None,
) -> Evaluation:
    """All exact figures of ESπ``variant`` with physical parameters ``c``.

    Concrete input is checked first (`InputError` naming the argument): every
    element the variant uses, the plant, reference, weight and band must be
    positive and finite.
    """
    variant = check_variant(variant)
    check_problem(plant, ref, weight, band)
    check_controller(variant, c)
    f64 = lambda t: type(t)(*(jnp.asarray(x, dtype=jnp.float64) for x in t))  # noqa: E731
    c, plant, ref, weight = f64(c), f64(plant), f64(ref), f64(weight)
    obj, grid, cont, cont_f, ms, mt = _exact_figures(variant, c, plant, ref, weight, jnp.float64(band))
    poles = closed_loop_poles(variant, c, plant)
    return Evaluation(
        variant=variant,
        named=dict(named or {}),
        physical=physical_dict(variant, c),
        hinf=float(obj.value),
        peak_frequency=float(obj.frequency),
        impedance_margin_db=float(grid),
        impedance_margin_continuous_db=float(cont),
        impedance_margin_frequency=float(cont_f),
        stable=poles.stable,
        max_pole_real=poles.max_real,
        poles=poles.poles,
        damping=poles.damping,
        ms_db=float(20 * np.log10(float(ms.value))),
        ms_frequency=float(ms.frequency),
        mt_db=float(20 * np.log10(float(mt.value))),
        mt_frequency=float(mt.frequency),
        band=float(band),
    )
