"""One table of ranges per physical quantity and option, shared by the command line, plant files,
sweep configs and `verify` (`check_range`): a value outside its range is refused in one line naming
where it came from, before any compiled work.

The ranges are wide (decades around the thesis's joint, M = 1 kg m², K = 374 N m/rad, the 3 kHz
testbed) but finite: past them float64 loses the loop (1e308 overflows in the first product; a
1e12 Hz controller rounds its spectral radius to 1) or the exact proof takes minutes for one point.

Standard library only (the proof stage checks a document's problem with it).
"""

from __future__ import annotations

import math
from typing import NamedTuple

from ._errors import InputError

__all__ = [
    "CONTROLLER_MAGNITUDE",
    "MAX_PLANTS",
    "MAX_SEED",
    "RANGES",
    "Range",
    "check_plants",
    "check_range",
]


class Range(NamedTuple):
    """``lo ≤ x ≤ hi`` (``lo < x`` where ``open_lo``), or exactly 0 where ``zero``; ``unit`` for messages."""

    lo: float
    hi: float
    unit: str
    zero: bool = False
    open_lo: bool = False

    def text(self) -> str:
        low = f"({self.lo:g}" if self.open_lo else f"[{self.lo:g}"
        return f"{'0 or ' if self.zero else ''}{low}, {self.hi:g}]{' ' + self.unit if self.unit else ''}"


_DAMPER = Range(0.0, 1e6, "N m s/rad")
_CORNER = Range(1e-3, 1e7, "rad/s")

#: quantity or option -> its range
RANGES: dict[str, Range] = {
    # the plant (kg m², kg m², N m/rad) and its dampers
    "M": Range(1e-6, 1e6, "kg m²"),
    "B": Range(1e-6, 1e6, "kg m²"),
    "K": Range(1e-3, 1e9, "N m/rad"),
    "dK": _DAMPER,
    "dtheta": _DAMPER,
    "dq": _DAMPER,
    # the reference ESπV and the weight w_N = KN/(s+wc)³
    "Kv": Range(1e-3, 1e9, "N m/rad"),
    "zeta": Range(1e-3, 1e3, ""),
    "KN": Range(1e-6, 1e12, ""),
    "wc": _CORNER,
    # the impedance band: ±60 dB is a factor of 1000 in |Z/Z_V|, past which it no longer shapes the loop
    "band": Range(0.0, 60.0, "dB", open_lo=True),
    # the MISO sensors
    "observer_gain": Range(1e-3, 1e7, "1/s"),
    "derivative_corner": _CORNER,
    "velocity_corner": _CORNER,
    # the sampled controller and the testbed
    "rate": Range(1.0, 1e6, "Hz"),
    "seconds": Range(1e-3, 1e5, "s"),
    "psd": Range(1e-30, 1e3, "W/Hz"),
    "impact_peak": Range(1e-6, 1e6, "N m"),
    # the testbed's torque limit, sensor resolution, computational delay and set-point rate limit
    "torque_limit": Range(1e-6, 1e6, "N m"),
    "encoder_counts": Range(1, 2**53, "counts/rev"),
    "torque_resolution": Range(1e-12, 1e6, "N m"),
    "delay_samples": Range(0, 1000, "samples"),
    "setpoint_rate": Range(1e-9, 1e9, "rad/s"),
    # the ±σ box of an identified plant
    "robust_sigma": Range(0.0, 100.0, "", open_lo=True),
    # the optimiser (a sweep config's optimizer table)
    "steps": Range(1, 10**6, ""),
    "polish_steps": Range(0, 10**6, ""),
    "learning_rate": Range(0.0, 10.0, "", open_lo=True),
    "max_clusters": Range(1, 1024, ""),
    # measured data (identify's CSVs): past these float64 loses the fit (1e308 dB: the SVD fails)
    "frequency_rad_s": Range(1e-6, 1e9, "rad/s"),
    "mag_db": Range(-400.0, 400.0, "dB"),
    "phase_deg": Range(-1e6, 1e6, "deg"),
    "time_s": Range(-1e9, 1e9, "s"),
    "signal": Range(-1e12, 1e12, ""),
}

#: a controller parameter of a result `verify` reads: 0 or |x| in this range. Past it one exact proof
#: takes tens of seconds to minutes (Kq = 1e300 with Dq = 1e-300: 48 s; 1e150 with 1e-150: 19 s); within
#: it evaluate's documents of extreme points (m/M = 1e100, whose figures float64 cannot compute) still verify
CONTROLLER_MAGNITUDE = Range(1e-100, 1e100, "", zero=True)
#: the most plants of a plant set (optimize, sweep, verify)
MAX_PLANTS = 4096
#: the largest seed (`jax.random.PRNGKey` and numpy's generator take 64-bit integers)
MAX_SEED = 2**63 - 1


def check_plants(rows, where: str) -> None:
    """Every plant of a set (dicts of M, B, K and the dampers, as `plant_rows` gives them) in `RANGES`;
    `InputError` names ``where``, the plant (1 = the first) and the quantity."""
    for i, row in enumerate(rows, start=1):
        for k, v in row.items():
            check_range(k, v, f"{where}: plant {i} {k}")


def _shown(x) -> str:
    text = f"{x:g}" if isinstance(x, float) else repr(x)
    return text if len(text) <= 40 else f"{text[:28]}... ({len(text)} characters)"


def check_range(name: str, value, where: str, rng: Range | None = None) -> float:
    """``value`` as a float if it is a number in ``RANGES[name]`` (or ``rng``); else `InputError`
    ``"{where}: ..."`` naming the range. Booleans and strings are not numbers; NaN, ±∞ and integers
    past float64 are refused as such."""
    r = RANGES[name] if rng is None else rng
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise InputError(f"{where}: a number is needed, got {_shown(value)}")
    try:
        x = float(value)
    except OverflowError:
        raise InputError(f"{where}: {_shown(value)} is past float64") from None
    if not math.isfinite(x):
        raise InputError(f"{where}: a finite number is needed, got {x!r}")
    if x == 0 and r.zero:
        return 0.0
    size = abs(x) if rng is CONTROLLER_MAGNITUDE else x
    if not (r.lo < size if r.open_lo else r.lo <= size) or size > r.hi:
        of = f"|{name}|" if rng is CONTROLLER_MAGNITUDE else name
        raise InputError(f"{where}: {_shown(x)} is outside the range of {of}, {r.text()}")
    return x
