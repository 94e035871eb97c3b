"""Goals of a design problem: what is minimised (soft) and what must hold (hard).

Every goal reads the channels of one `DesignLoop` (`espijax.design` module docstring):

- `PeakGain`: ``‖[W_1 T_1, ..., W_k T_k]‖∞`` of a stack of weighted channels (``T_i`` from
  input to signal, ``W_i`` any proper stable transfer function); soft (``bound=None``: its
  value is minimised, the largest of several soft goals) or hard (``≤ bound``);
- `Band`: ``lower(ω) ≤ 20 log10 |T/T_ref|(ω) ≤ upper(ω)`` [dB] on a user grid (bounds per grid
  point or constant, decimals of at most 3 places, as the exact proof reads them), and with
  constant bounds on a continuous interval too; ``inverse=True`` bounds ``T_ref/T`` instead (an
  impedance against a compliance channel);
- `SensitivityPeak`, `ComplementaryPeak`: ``M_S = ‖S‖∞ ≤ max_db``, ``M_T = ‖T‖∞ ≤ max_db``, the loop
  broken at the actuator;
- `GainMargin`, `PhaseMargin`: the classical margins of the loop broken at the actuator,
  ``L = -u/u_plant`` from d_u (S = 1/(1 + L)): ``GM = -20 log10 |L(jω_180)| ≥ min_db`` at every
  phase crossover (L real and negative), ``PM = 180° - |∠L(jω_c)| ≥ min_deg`` (the angle from -1 to
  L on the unit circle, ∠L in (-180°, 180°]) at every gain crossover;
- `DecayRate`: every closed-loop pole has ``Re p ≤ -min_rate`` [1/s];
- `PoleDamping`: every complex closed-loop pole has damping ratio ``ζ = -Re p/|p| ≥ min_zeta``.

Stability of the whole characteristic polynomial is always required.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from fractions import Fraction

import numpy as np

from .._errors import InputError

__all__ = [
    "Band",
    "ComplementaryPeak",
    "DecayRate",
    "GainMargin",
    "PeakGain",
    "PhaseMargin",
    "PoleDamping",
    "SensitivityPeak",
    "Weighting",
]


def _descending(c, what: str) -> tuple[float, ...]:
    c = np.atleast_1d(np.asarray(c, dtype=np.float64))
    if c.ndim != 1 or not c.size or not np.all(np.isfinite(c)):
        raise InputError(f"{what}: a non-empty finite coefficient vector is needed")
    nz = np.flatnonzero(c)
    if not nz.size:
        raise InputError(f"{what}: the zero polynomial")
    return tuple(float(x) for x in c[nz[0] :])


@dataclass(frozen=True)
class Weighting:
    """A proper transfer function ``num(s)/den(s)``, descending coefficients (numpy's form).

    Parameters
    ----------
    num, den : tuple of float
        Descending coefficients; proper, poles in the open left half plane.

    Raises
    ------
    InputError
        A coefficient that is not finite, the zero polynomial, an improper or unstable weight.
    """

    num: tuple[float, ...]
    den: tuple[float, ...]

    def __post_init__(self):
        object.__setattr__(self, "num", _descending(self.num, "weight num"))
        object.__setattr__(self, "den", _descending(self.den, "weight den"))
        if len(self.num) > len(self.den):
            raise InputError("weight: improper (numerator degree above the denominator's)")
        if np.any(np.real(np.roots(self.den)) >= 0) if len(self.den) > 1 else False:
            raise InputError("weight: its poles must be in the open left half plane (a stable weight)")

    @property
    def ascending(self) -> tuple[np.ndarray, np.ndarray]:
        return np.asarray(self.num[::-1]), np.asarray(self.den[::-1])


def _weighting(w, what: str) -> Weighting | None:
    if w is None or isinstance(w, Weighting):
        return w
    try:
        num, den = w
    except (TypeError, ValueError):
        raise InputError(f"{what}: a weight is (num, den) or None") from None
    return Weighting(tuple(np.atleast_1d(num)), tuple(np.atleast_1d(den)))


def _channel(c, what: str) -> tuple[str, str]:
    try:
        inp, sig = c
    except (TypeError, ValueError):
        raise InputError(f"{what}: a channel is (input, signal), e.g. ('tau_ext', 'q')") from None
    return str(inp), str(sig)


def _number(x, what: str, positive: bool = False) -> float:
    try:
        v = float(x)
    except (TypeError, ValueError):
        raise InputError(f"{what}: a number is needed, got {x!r}") from None
    if not np.isfinite(v) or (positive and v <= 0):
        raise InputError(f"{what}: a {'positive ' if positive else ''}finite number is needed, got {x!r}")
    return v


@dataclass(frozen=True)
class PeakGain:
    """``‖[W_1 T_1, ..., W_k T_k]‖∞``: soft (``bound=None``) or hard (``≤ bound``, absolute gain).

    Parameters
    ----------
    channels : tuple of (str, str)
        (input, signal) pairs, e.g. ("tau_ext", "u").
    weights : tuple of Weighting or None
        One per channel, or () for none (default).
    bound : float or None
        None (default): a soft goal, minimised; a number: a hard goal ≤ bound (absolute gain).
    name : str
        The goal's name in results and proofs (default "peak").

    Raises
    ------
    InputError
        No channel, a malformed channel, a weight count that does not match, a bound that is not a
        positive finite number.
    """

    channels: tuple[tuple[str, str], ...]
    weights: tuple[Weighting | None, ...] = ()
    bound: float | None = None
    name: str = "peak"

    def __post_init__(self):
        chans = tuple(_channel(c, f"PeakGain {self.name} channel") for c in self.channels)
        if not chans:
            raise InputError(f"PeakGain {self.name}: at least one channel is needed")
        weights = tuple(self.weights) or (None,) * len(chans)
        if len(weights) != len(chans):
            raise InputError(f"PeakGain {self.name}: one weight (or None) per channel")
        object.__setattr__(self, "channels", chans)
        object.__setattr__(self, "weights", tuple(_weighting(w, f"PeakGain {self.name}") for w in weights))
        if self.bound is not None:
            object.__setattr__(self, "bound", _number(self.bound, f"PeakGain {self.name} bound", True))

    @property
    def hard(self) -> bool:
        return self.bound is not None


@dataclass(frozen=True)
class Band:
    """``lower ≤ 20 log10|T/T_ref| ≤ upper`` [dB] on ``grid`` [rad/s] (and on ``interval``).

    Parameters
    ----------
    channel : (str, str)
        The (input, signal) pair T.
    reference : Weighting
        T_ref.
    grid : numpy.ndarray
        Positive frequencies [rad/s].
    lower, upper : float or sequence of float or dict
        Bounds [dB], one number, one per grid point, or ``{steps = ...}`` (default −6, 6).
    interval : tuple of float or None
        Also on the continuous [a, b] [rad/s] (constant bounds only; default None).
    inverse : bool
        Bound 20 log10 |T_ref/T| instead (default False).
    name : str
        The goal's name in results and proofs (default "band").

    Raises
    ------
    InputError
        A grid that is not positive and finite, bounds with lower ≥ upper or of the wrong length, a bad
        interval.
    """

    channel: tuple[str, str]
    reference: Weighting
    grid: np.ndarray = field(compare=False)
    lower: object = -6.0
    upper: object = 6.0
    interval: tuple[float, float] | None = None
    inverse: bool = False
    name: str = "band"

    def __post_init__(self):
        object.__setattr__(self, "channel", _channel(self.channel, f"Band {self.name}"))
        object.__setattr__(self, "reference", _weighting(self.reference, f"Band {self.name} reference"))
        grid = np.atleast_1d(np.asarray(self.grid, dtype=np.float64))
        if grid.ndim != 1 or not grid.size or not np.all(np.isfinite(grid) & (grid > 0)):
            raise InputError(f"Band {self.name} grid: positive finite frequencies [rad/s] are needed")
        object.__setattr__(self, "grid", grid)
        lo, hi = (np.broadcast_to(np.asarray(b, dtype=np.float64), grid.shape).copy() for b in (self.lower, self.upper))
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(lo < hi)):
            raise InputError(f"Band {self.name}: finite bounds with lower < upper at every grid point are needed")
        for b in np.concatenate([lo, hi]):
            if Fraction(repr(float(b))).denominator > 1000:
                raise InputError(
                    f"Band {self.name}: bound {float(b)!r} dB has more than 3 decimals (the exact proof reads each "
                    "bound as the decimal it prints: round it, e.g. np.round(bounds, 3))"
                )
        object.__setattr__(self, "lower", lo)
        object.__setattr__(self, "upper", hi)
        if self.interval is not None:
            a, b = (_number(x, f"Band {self.name} interval", True) for x in self.interval)
            if not a < b or np.ptp(lo) or np.ptp(hi):
                raise InputError(f"Band {self.name}: an interval needs a < b and constant bounds")
            object.__setattr__(self, "interval", (a, b))


@dataclass(frozen=True)
class SensitivityPeak:
    """``M_S = ‖S‖∞ ≤ max_db`` [dB], S = u_plant/d_u (the loop broken at the actuator).

    Parameters
    ----------
    max_db : float
        The bound on 20 log10 M_S [dB].
    name : str
        The goal's name in results and proofs (default "M_S").

    Raises
    ------
    Nothing on construction: the bound is read as given.
    """

    max_db: float
    name: str = "M_S"


@dataclass(frozen=True)
class ComplementaryPeak:
    """``M_T = ‖T‖∞ ≤ max_db`` [dB], T = -u/d_u.

    Parameters
    ----------
    max_db : float
        The bound on 20 log10 M_T [dB].
    name : str
        The goal's name in results and proofs (default "M_T").

    Raises
    ------
    Nothing on construction: the bound is read as given.
    """

    max_db: float
    name: str = "M_T"


@dataclass(frozen=True)
class GainMargin:
    """The gain margin at the actuator ``≥ min_db`` [dB] at every phase crossover (module docstring).
    The surrogate enforces it through the M_S bound that guarantees it, ``M_S ≤ g/(g - 1)``
    (g = 10^(min_db/20)); the certificate checks the margin itself.

    Parameters
    ----------
    min_db : float
        The margin [dB].
    name : str
        The goal's name in results and proofs (default "GM").

    Raises
    ------
    InputError
        A margin that is not a positive finite number.
    """

    min_db: float
    name: str = "GM"

    def __post_init__(self):
        object.__setattr__(self, "min_db", _number(self.min_db, "GainMargin min_db", True))

    @property
    def sensitivity_bound(self) -> float:
        g = 10 ** (self.min_db / 20)
        return g / (g - 1)


@dataclass(frozen=True)
class PhaseMargin:
    """The phase margin at the actuator ``≥ min_deg`` [degrees] at every gain crossover. The surrogate
    enforces it through ``M_S ≤ 1/(2 sin(min_deg/2))``, which guarantees it; the certificate checks it.

    Parameters
    ----------
    min_deg : float
        The margin [degrees], below 180.
    name : str
        The goal's name in results and proofs (default "PM").

    Raises
    ------
    InputError
        A margin that is not positive and finite or not below 180.
    """

    min_deg: float
    name: str = "PM"

    def __post_init__(self):
        v = _number(self.min_deg, "PhaseMargin min_deg", True)
        if v >= 180:
            raise InputError(f"PhaseMargin min_deg: below 180 is needed, got {v}")
        object.__setattr__(self, "min_deg", v)

    @property
    def sensitivity_bound(self) -> float:
        return 1 / (2 * np.sin(np.radians(self.min_deg) / 2))


@dataclass(frozen=True)
class DecayRate:
    """Every closed-loop pole with ``Re p ≤ -min_rate`` [1/s].

    Parameters
    ----------
    min_rate : float
        The decay rate [1/s].
    name : str
        The goal's name in results and proofs (default "decay").

    Raises
    ------
    InputError
        A rate that is not a positive finite number.
    """

    min_rate: float
    name: str = "decay"

    def __post_init__(self):
        object.__setattr__(self, "min_rate", _number(self.min_rate, "DecayRate min_rate", True))


@dataclass(frozen=True)
class PoleDamping:
    """Every closed-loop pole with damping ratio ``-Re p/|p| ≥ min_zeta`` (0 < min_zeta < 1).

    Parameters
    ----------
    min_zeta : float
        The damping ratio, in (0, 1).
    name : str
        The goal's name in results and proofs (default "damping").

    Raises
    ------
    InputError
        A ratio outside (0, 1).
    """

    min_zeta: float
    name: str = "damping"

    def __post_init__(self):
        z = _number(self.min_zeta, "PoleDamping min_zeta", True)
        if z >= 1:
            raise InputError(f"PoleDamping min_zeta: below 1 is needed, got {z}")
        object.__setattr__(self, "min_zeta", z)


def peak_goal(goal) -> PeakGain | None:
    """The `PeakGain` a sensitivity goal means (M_S, M_T as hard peaks), the goal itself, or None."""
    if isinstance(goal, PeakGain):
        return goal
    if isinstance(goal, SensitivityPeak):
        return PeakGain((("d_u", "u_plant"),), bound=10 ** (goal.max_db / 20), name=goal.name)
    if isinstance(goal, ComplementaryPeak):
        return PeakGain((("d_u", "u"),), bound=10 ** (goal.max_db / 20), name=goal.name)
    return None
