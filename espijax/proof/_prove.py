"""Proof of one reported point: a controller on a problem, from its floats alone.

`prove_point` rebuilds the loop on every plant of the problem (`siso_loop` or
`miso_loop`), proves stability, encloses H∞ and decides the band on the thesis grid and
on the continuous interval. Like the float certificate, a plant set is proven plant by
plant, and the enclosure is that of the worst plant: ``[max_p lo_p, max_p hi_p]``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from fractions import Fraction

from .._errors import InputError
from ._bounds import (
    EXACT_GRID,
    ContinuousBandProof,
    Enclosure,
    GridBandProof,
    StabilityProof,
    prove_continuous_band,
    prove_grid_band,
    prove_hinf,
    prove_stability,
)
from ._loops import exact_miso_loop, exact_siso_loop, reference_abs2
from ._sampled import exact_sampled_loop, prove_sampled_grid_band

CONTROLLER_KEYS = ("Kq", "Km", "Dq", "Deta", "m")
SENSOR_KEYS = ("observer_gain", "derivative_corner", "velocity_corner")


@dataclass(frozen=True)
class ExactProblem:
    """A problem as exact rationals: ``plants`` (the nominal plant, or the set), ``ref``
    (K_V, ζ), ``weight`` (K_N, ω_c), ``band_db`` and ``sensors`` (None: the SISO loop).

    Parameters
    ----------
    plants : tuple of tuple of Fraction
        Rows (M, B, K, dK, dtheta, dq): the nominal plant, or the set.
    ref : tuple of Fraction
        (K_V [N m/rad], ζ).
    weight : tuple of Fraction
        (K_N, ω_c [rad/s]).
    band_db : float
        The band [dB] (the decimal it means is used).
    sensors : dict or None
        observer_gain, derivative_corner, velocity_corner (None values: absent); None: the SISO loop.
    sampling : dict or None
        rate [Hz], delay [samples], discretisation: the sampled loop (with sensors); None: continuous.

    Raises
    ------
    Nothing on construction; `ExactProblem.of` (from floats) raises `InputError` for an empty plant set,
    an unknown sensor key, a value that is not positive and finite.
    """

    plants: tuple[tuple[Fraction, ...], ...]  # (M, B, K, dK, dtheta, dq)
    ref: tuple[Fraction, Fraction]
    weight: tuple[Fraction, Fraction]
    band_db: float
    sensors: dict | None
    sampling: dict | None = None  # rate [Hz], delay [samples], discretisation: the sampled loop

    @staticmethod
    def of(
        plant, ref, weight, band_db: float, sensors: dict | None = None, plants=None, sampling: dict | None = None
    ) -> ExactProblem:
        """From floats: ``plant``/``plants`` rows (M, B, K[, dK, dtheta, dq]), ``ref`` (Kv, ζ), ``weight`` (KN, ω_c)."""
        rows = [plant] if plants is None else list(plants)
        if not rows:
            raise InputError("proof: the plant set is empty")
        exact_rows = tuple(_plant_row(r) for r in rows)
        sens = None
        if sensors is not None:
            unknown = set(sensors) - set(SENSOR_KEYS)
            if unknown:
                raise InputError(f"proof: unknown sensor key(s) {', '.join(sorted(unknown))}")
            sens = {k: None if sensors.get(k) is None else _positive(k, sensors[k]) for k in SENSOR_KEYS}
        return ExactProblem(
            plants=exact_rows,
            ref=(_positive("Kv", ref[0]), _positive("zeta", ref[1])),
            weight=(_positive("KN", weight[0]), _positive("wc", weight[1])),
            band_db=float(_positive("band_db", band_db)),
            sensors=sens,
            sampling=None if sampling is None else _sampling(sampling, sens),
        )


PLANT_KEYS = ("M", "B", "K", "dK", "dtheta", "dq")
SAMPLING_KEYS = ("rate", "delay", "discretisation")


def _sampling(sampling: dict, sensors: dict | None) -> dict:
    """The sampled loop's rate (π·rate above the grid's 1000 rad/s), delay in [0, 8] samples, Tustin or ZOH law."""
    unknown = set(sampling) - set(SAMPLING_KEYS)
    if unknown:
        raise InputError(f"proof: unknown sampling key(s) {', '.join(sorted(unknown))}")
    rate = _positive("sampling rate", sampling.get("rate"))
    if not math.pi * float(rate) > 1000:
        raise InputError(f"proof: sampling rate {float(rate)!r} Hz puts the band's grid past Nyquist")
    delay = sampling.get("delay")
    number = isinstance(delay, int | float) and not isinstance(delay, bool)
    if not number or not math.isfinite(delay) or not 0 <= delay <= 8:
        raise InputError(f"proof: sampling delay must be a number of samples in [0, 8], got {delay!r}")
    if sampling.get("discretisation") not in ("tustin", "zoh"):
        raise InputError(
            f"proof: sampling discretisation must be tustin or zoh, got {sampling.get('discretisation')!r}"
        )
    if sensors is None or sensors.get("velocity_corner") is None:
        raise InputError("proof: the sampled loop needs sensors with a velocity_corner")
    return {"rate": rate, "delay": delay, "discretisation": sampling["discretisation"]}


def _plant_row(row) -> tuple[Fraction, ...]:
    """(M, B, K) positive, the dampers (dK, dtheta, dq; 0 where not given) non-negative."""
    row = tuple(row)
    if len(row) not in (3, 6):
        raise InputError(f"proof: a plant is (M, B, K) or (M, B, K, dK, dtheta, dq), got {len(row)} values")
    row = row + (0.0,) * (6 - len(row))
    out = tuple(_positive(f"plant {k}", x) for k, x in zip(PLANT_KEYS[:3], row[:3], strict=True))
    dampers = tuple(_finite(f"plant {k}", x) for k, x in zip(PLANT_KEYS[3:], row[3:], strict=True))
    for k, x in zip(PLANT_KEYS[3:], dampers, strict=True):
        if x < 0:
            raise InputError(f"proof: plant {k} must be non-negative, got {float(x)!r}")
    return out + dampers


def _finite(name: str, x) -> Fraction:
    if isinstance(x, bool) or not isinstance(x, int | float | Fraction):
        raise InputError(f"proof: {name} must be a number, got {x!r}")
    if not math.isfinite(x):
        raise InputError(f"proof: {name} must be finite, got {x!r}")
    return Fraction(x)


def _positive(name: str, x) -> Fraction:
    value = _finite(name, x)
    if value <= 0:
        raise InputError(f"proof: {name} must be positive, got {x!r}")
    return value


@dataclass(frozen=True)
class LoopProof:
    """The proofs on one plant.

    Parameters
    ----------
    stability : StabilityProof
        The stability proof.
    hinf : Enclosure or None
        The objective's enclosure (None: unstable).
    grid_band : GridBandProof
        The band on the grid.
    continuous_band : ContinuousBandProof
        The band on [0.1, 1000] rad/s.

    Raises
    ------
    Nothing.
    """

    stability: StabilityProof
    hinf: Enclosure | None  # None where the loop is unstable (then ‖·‖∞ is taken as ∞)
    grid_band: GridBandProof
    continuous_band: ContinuousBandProof


@dataclass(frozen=True)
class PointProof:
    """The proofs of one point, on every plant; the worst plant decides each figure.

    Parameters
    ----------
    variant : int
        The ESπ variant.
    loops : tuple of LoopProof
        The proofs on each plant.

    Raises
    ------
    Nothing.
    """

    variant: int
    loops: tuple[LoopProof, ...]

    @property
    def stable(self) -> bool:
        return all(lp.stability.stable for lp in self.loops)

    @property
    def hinf(self) -> Enclosure | None:
        """The worst plant's enclosure (None if any loop is unstable)."""
        if not self.stable:
            return None
        encs = [lp.hinf for lp in self.loops]
        worst = max(encs, key=lambda e: e.lo_squared if math.isfinite(e.lo) else math.inf)
        hi = max(e.hi for e in encs)
        return Enclosure(worst.lo, hi, worst.witness, all(e.proven for e in encs), worst.lo_squared, worst.hi_squared)

    @property
    def grid_band_inside(self) -> bool | None:
        return _all3(lp.grid_band.inside for lp in self.loops)

    @property
    def continuous_band_inside(self) -> bool | None:
        return _all3(lp.continuous_band.inside for lp in self.loops)

    @property
    def certified(self) -> bool:
        """What the float certificate claims, proven: stable, grid band inside, finite H∞ (proven)."""
        h = self.hinf
        return self.stable and self.grid_band_inside is True and h is not None and h.proven and math.isfinite(h.hi)


def _all3(values) -> bool | None:
    """Three-valued conjunction: False if any is False, else None if any is None, else True."""
    values = list(values)
    if any(v is False for v in values):
        return False
    return None if any(v is None for v in values) else True


def exact_controller(variant: int, params: dict) -> dict[str, Fraction]:
    """The physical controller as exact rationals; entries the variant does not use are 0.

    Any finite value is accepted: a non-physical controller (a negative K_m or m) is a point
    to prove unstable or infeasible, not bad input.

    Parameters
    ----------
    variant : int
        The ESπ variant 0..4.
    params : dict
        Physical Kq, Km, Dq, Deta, m (floats; unused entries may be None).

    Returns
    -------
    dict of str to Fraction
        Kq, Km, Dq, Deta, m.

    Raises
    ------
    InputError
        A variant outside 0..4, a used entry missing or not finite.
    """
    if variant not in range(5):
        raise InputError(f"proof: variant must be 0..4, got {variant!r}")
    used = {"Kq", "Dq", "Deta"} | ({"Km"} if variant else set()) | ({"m"} if variant in (2, 4) else set())
    out = {}
    for k in CONTROLLER_KEYS:
        if k in used:
            if params.get(k) is None:
                raise InputError(f"proof: ESπ{variant} needs the physical parameter {k}")
            out[k] = _finite(k, params[k])
        else:
            out[k] = Fraction(0)
    return out


def prove_point(variant: int, params: dict, problem: ExactProblem) -> PointProof:
    """Prove one point: ``params`` holds the physical Kq, Km, Dq, Deta, m (floats, as a result
    file prints them; unused entries may be None).

    Each float is the binary rational it is; the loop is rebuilt exactly (the SISO chain of rational
    functions, or the MISO 5×5 system over Q(s) where ``problem.sensors`` is given) on every plant, and
    proven: stability by the exact Routh array of χ, ‖[w_N N, D]‖∞ enclosed in [γ_lo, γ_hi] by Sturm counts,
    the band on the thesis grid by integer comparisons and on [0.1, 1000] rad/s by Sturm counts.

    Parameters
    ----------
    variant : int
        The ESπ variant 0..4.
    params : dict
        Physical Kq, Km [N m/rad], Dq, Deta [N m s/rad], m [kg m²] as floats; entries the variant does not
        use may be None.
    problem : ExactProblem
        The problem (`ExactProblem.of`).

    Returns
    -------
    PointProof
        One `LoopProof` per plant (stability, enclosure, grid and continuous band); ``stable`` and ``hinf``
        are decided by the worst plant.

    Raises
    ------
    InputError
        A variant outside 0..4, a used parameter missing or not finite.
    """
    c = exact_controller(variant, params)
    loops = []
    for plant in problem.plants:
        if problem.sampling is not None:
            loops.append(_sampled_loop_proof(variant, c, plant, problem))
            continue
        if problem.sensors is None:
            lp = exact_siso_loop(variant, c, plant, problem.ref, problem.weight)
        else:
            lp = exact_miso_loop(variant, c, plant, problem.ref, problem.weight, problem.sensors)
        stability = prove_stability(lp.characteristic)
        hinf = prove_hinf(*lp.objective) if stability.stable else None
        loops.append(
            LoopProof(
                stability,
                hinf,
                prove_grid_band(*lp.band, problem.band_db),
                prove_continuous_band(*lp.band, problem.band_db),
            )
        )
    return PointProof(variant, tuple(loops))


def _sampled_loop_proof(variant: int, c: dict, plant, problem: ExactProblem) -> LoopProof:
    """The proofs of the sampled loop on one plant (`_sampled`): Schur stability through χ in w (Hurwitz
    and of its formal degree), H∞ over ν ∈ [0, ∞), the band at the grid's physical frequencies; the
    continuous band is not proven (undecided)."""
    chi, formal, objective, (n, d) = exact_sampled_loop(
        variant, c, plant, problem.weight, problem.sensors, problem.sampling
    )
    stability = prove_stability(chi)
    if stability.stable and len(chi) - 1 != formal:
        stability = dataclasses.replace(stability, stable=False)
    hinf = prove_hinf(*objective) if stability.stable else None
    grid = prove_sampled_grid_band(
        n, d, reference_abs2(plant, problem.ref), problem.band_db, problem.sampling["rate"], EXACT_GRID
    )
    return LoopProof(stability, hinf, grid, ContinuousBandProof(None, None, None))
