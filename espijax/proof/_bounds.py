"""The three proofs on one exact loop: stability, the H∞ enclosure and the impedance band.

- **Stability**: the Routh array of χ, exactly (`right_half_plane_roots`); an unstable
  loop with a real right-half-plane root also gets that root isolated by Sturm counts.
- **H∞ enclosure** of ``σ̄² = f/g`` (x = ω²): the lower bound is an exact value,
  ``γ_lo² = f(x*)/g(x*)`` at a rational x* (or the exact limit at ω → ∞); the upper bound
  ``γ_hi² = γ_lo² (1 + 1.9·10⁻¹⁰)`` is proven by showing that ``h = γ_hi² g - f`` has no
  root in (0, ∞) (Sturm) and ``h(0) > 0``, so ``σ̄² < γ_hi²`` at every frequency.
  Floats only *propose* x* (a grid and golden-section search); a wrong proposal makes the
  Sturm count fail and is corrected, never trusted.
- **Band**: ``20 log10 r ≤ b`` with ``r² = n/d`` and b = p/q dB is ``r² ≤ c = 10^(p/(10q))``.
  c is bracketed by rationals ``c_lo < c < c_hi`` (checked by ``c_lo^(10q) < 10^p < c_hi^(10q)``
  in integers); r² outside the bracket decides a point, inside it the integer test
  ``(r²)^(10q)`` against ``10^p`` does. The lower side is the same test on ``1/r² = d/n``.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from fractions import Fraction

from .._errors import InputError
from ._poly import Poly, degree, evaluate, homogeneous, scale, scaled_integer_form, sign_at, sub
from ._sturm import count_roots, integer_form, isolate_roots, right_half_plane_roots

#: relative width of the H∞ enclosure in γ²: γ_hi/γ_lo - 1 ≈ 0.95e-10, below 1e-10 after outward rounding
ENCLOSURE_WIDTH = Fraction(19, 10**11)
#: the thesis grid as the exact decimals it means: 0.1, 0.2, ..., 10, 11, ..., 1000 rad/s
EXACT_GRID = tuple(Fraction(k, 10) for k in range(1, 101)) + tuple(Fraction(k) for k in range(11, 1001))
#: the continuous constraint interval [rad/s]
INTERVAL = (Fraction(1, 10), Fraction(1000))
#: bands are read as decimals p/q; the exact power test needs 10 q ≤ this
MAX_BAND_EXPONENT = 1000


# ---- stability ----


@dataclass(frozen=True)
class StabilityProof:
    """``stable``: every root of χ in the open left half plane, proven either way.

    ``right_half_plane_roots``: Routh's count (None where the array has a zero in its first
    column: a root on or right of the imaginary axis); ``real_root``: an interval (lo, hi]
    holding a real root ≥ 0 of an unstable χ, where there is one.

    Parameters
    ----------
    stable : bool
        As above.
    degree : int
        deg χ.
    right_half_plane_roots : int or None
        As above.
    real_root : tuple of float or None
        As above.

    Raises
    ------
    Nothing.
    """

    stable: bool
    degree: int
    right_half_plane_roots: int | None
    real_root: tuple[float, float] | None


def prove_stability(chi: Poly) -> StabilityProof:
    """Stability of χ by the exact Routh array: stable where degree ≥ 1 and no root is in Re s ≥ 0.

    Parameters
    ----------
    chi : Poly
        The characteristic polynomial, exact rationals, ascending.

    Returns
    -------
    StabilityProof
        The verdict, the degree, Routh's right-half-plane count, and for an unstable χ an interval holding
        a real root ≥ 0 where there is one.

    Raises
    ------
    Nothing.
    """
    rhp = right_half_plane_roots(chi)
    stable = degree(chi) >= 1 and rhp == 0
    real_root = None
    if not stable and chi:
        roots = isolate_roots(chi, Fraction(-1, 10**12), _root_bound(chi), Fraction(1, 10**6))
        if roots:
            lo, hi = roots[-1]
            real_root = (float(lo), float(hi))
    return StabilityProof(stable, degree(chi), rhp, real_root)


def _root_bound(p: Poly) -> Fraction:
    """Cauchy's bound: every root has ``|x| < 1 + max_k |c_k / c_n|``."""
    lead = Fraction(p[-1])
    return 1 + max((abs(Fraction(c) / lead) for c in p[:-1]), default=Fraction(0))


# ---- H∞ enclosure ----


@dataclass(frozen=True)
class Enclosure:
    """``lo ≤ ‖·‖∞ ≤ hi`` (floats rounded outward from the exact bounds).

    ``witness``: the frequency [rad/s] of the exact lower bound (``math.inf`` for the limit
    ω → ∞); ``proven``: the upper bound is proven (False only if the search gave up).

    Parameters
    ----------
    lo, hi : float
        The bounds, rounded outward.
    witness : float
        The lower bound's frequency [rad/s].
    proven : bool
        Whether the upper bound is proven.
    lo_squared, hi_squared : Fraction
        The exact bounds of ‖·‖∞².

    Raises
    ------
    Nothing.
    """

    lo: float
    hi: float
    witness: float
    proven: bool
    lo_squared: Fraction = field(repr=False)
    hi_squared: Fraction = field(repr=False)


def _floats(p: Poly, unit: Fraction) -> list[float]:
    return [float(Fraction(c) / unit) for c in p]


def _horner(c: list[float], x: float) -> float:
    acc = 0.0
    for a in reversed(c):
        acc = acc * x + a
    return acc


class _FloatRatio:
    """``f/g`` in floats at x = ω² (the reversed form above x = 1, so nothing overflows); hints only."""

    def __init__(self, f: Poly, g: Poly):
        unit = max(abs(Fraction(c)) for c in g)
        self.f, self.g = _floats(f, unit), _floats(g, unit)
        self.shift = degree(f) - degree(g)

    def __call__(self, omega: float) -> float:
        x = omega * omega
        if x <= 1.0:
            gv = _horner(self.g, x)
            return _horner(self.f, x) / gv if gv else math.inf
        y = 1.0 / x
        gv = _horner(self.g[::-1], y)
        return _horner(self.f[::-1], y) / gv * x**self.shift if gv else math.inf


def _golden_max(fun, lo: float, hi: float, iterations: int = 90) -> float:
    """Maximiser of a unimodal ``fun(exp(t))`` on ``[log lo, log hi]`` (golden section)."""
    a, b = math.log(lo), math.log(hi)
    r = (math.sqrt(5.0) - 1.0) / 2.0
    c, d = b - r * (b - a), a + r * (b - a)
    fc, fd = fun(math.exp(c)), fun(math.exp(d))
    for _ in range(iterations):
        if fc > fd:
            b, d, fd = d, c, fc
            c = b - r * (b - a)
            fc = fun(math.exp(c))
        else:
            a, c, fc = c, d, fd
            d = a + r * (b - a)
            fd = fun(math.exp(d))
    return math.exp((a + b) / 2.0)


def _peak_hints(ratio: _FloatRatio) -> list[float]:
    """Frequencies of the local maxima of σ̄² on 1e-3 … 1e7 rad/s (a grid, then golden section)."""
    omegas = [10.0 ** (-3.0 + k / 40.0) for k in range(401)]
    values = [ratio(w) for w in omegas]
    hints = []
    for i, v in enumerate(values):
        left = values[i - 1] if i else -math.inf
        right = values[i + 1] if i + 1 < len(values) else -math.inf
        if v >= left and v >= right and math.isfinite(v):
            lo, hi = omegas[max(i - 1, 0)], omegas[min(i + 1, len(omegas) - 1)]
            hints.append(_golden_max(ratio, lo, hi) if lo < hi else omegas[i])
    return hints


def _exact_value(f: Poly, g: Poly, x: Fraction) -> Fraction:
    return evaluate(f, x) / evaluate(g, x)


def _limit_at_infinity(f: Poly, g: Poly) -> Fraction | None:
    """``lim_{x→∞} f/g`` (None where it is infinite)."""
    if degree(f) > degree(g):
        return None
    return Fraction(f[-1]) / Fraction(g[-1]) if degree(f) == degree(g) else Fraction(0)


def prove_hinf(f: Poly, g: Poly, rounds: int = 8) -> Enclosure:
    """The enclosure of ``sup_ω sqrt(f/g)`` (module docstring); g > 0 on [0, ∞) is assumed
    (it is ``|den(jω)|²`` of a loop proven stable). An improper ratio gives [inf, inf].

    Parameters
    ----------
    f, g : Poly
        σ̄² = f/g in x = ω², exact, g > 0 on [0, ∞).
    rounds : int
        Bisection rounds of the upper bound (default 8).

    Returns
    -------
    Enclosure
        lo ≤ ‖·‖∞ ≤ hi, relative width about `ENCLOSURE_WIDTH`.

    Raises
    ------
    Nothing.
    """
    limit = _limit_at_infinity(f, g)
    if limit is None:
        return Enclosure(math.inf, math.inf, math.inf, True, Fraction(0), Fraction(0))
    ratio = _FloatRatio(f, g)
    candidates = [(limit, math.inf), (_exact_value(f, g, Fraction(0)), 0.0)]
    hints = _peak_hints(ratio)
    for _ in range(rounds):
        candidates += [(_exact_value(f, g, Fraction(w) ** 2), w) for w in hints]
        lo_sq, witness = max(candidates)
        hi_sq = lo_sq * (1 + ENCLOSURE_WIDTH)
        h = sub(scale(hi_sq, g), f)
        if not h or (sign_at(integer_form(h), Fraction(0)) > 0 and count_roots(h, 0, math.inf) == 0):
            return Enclosure(_sqrt_down(lo_sq), _sqrt_up(hi_sq), witness, True, lo_sq, hi_sq)
        hints = _hints_from_roots(h, ratio)  # σ̄² exceeds γ_hi² somewhere: look there
    return Enclosure(_sqrt_down(lo_sq), math.inf, witness, False, lo_sq, Fraction(0))


def _hints_from_roots(h: Poly, ratio: _FloatRatio) -> list[float]:
    """Frequencies where ``h < 0`` (σ̄² above the tried bound): between h's isolated positive roots."""
    roots = isolate_roots(h, Fraction(0), _root_bound(h), Fraction(1, 10**9))
    edges = [Fraction(0)] + [x for pair in roots for x in pair] + [_root_bound(h) * 2]
    ints = integer_form(h)
    hints = []
    for a, b in zip(edges[0::2], edges[1::2], strict=False):
        mid = (a + b) / 2
        if mid > 0 and sign_at(ints, mid) < 0:
            # hints are floats: sqrt by logs, which holds where a root lies beyond float64's range
            root = lambda x: min(_sqrt_guess(x), _FMAX)  # noqa: E731
            lo, hi = root(a) or 1e-300, root(b)
            hints += [root(mid), _golden_max(ratio, lo, hi) if lo < hi else root(mid)]
    return hints


#: the largest finite float64
_FMAX = float.fromhex("0x1.fffffffffffffp+1023")
_MAX = Fraction(_FMAX)


def _sqrt_guess(r: Fraction) -> float:
    """≈ sqrt(r) for any r ≥ 0, also where r itself is beyond float64 (logs of the integers)."""
    if r <= 0:
        return 0.0
    return math.exp((math.log(r.numerator) - math.log(r.denominator)) / 2)


def _sqrt_down(r: Fraction) -> float:
    """The largest float y ≥ 0 with y² ≤ r (the largest finite float where sqrt(r) is beyond it)."""
    if r >= _MAX**2:
        return _FMAX
    y = min(_sqrt_guess(r), _FMAX)
    while y > 0 and Fraction(y) ** 2 > r:
        y = math.nextafter(y, 0.0)
    while y < _FMAX and Fraction(math.nextafter(y, math.inf)) ** 2 <= r:
        y = math.nextafter(y, math.inf)
    return y


def _sqrt_up(r: Fraction) -> float:
    """The smallest float y with y² ≥ r (inf where sqrt(r) is beyond the largest finite float)."""
    if r > _MAX**2:
        return math.inf
    y = min(_sqrt_guess(r), _FMAX)
    while Fraction(y) ** 2 < r:
        y = math.nextafter(y, math.inf)
    while y > 0 and Fraction(math.nextafter(y, 0.0)) ** 2 >= r:
        y = math.nextafter(y, 0.0)
    return y


# ---- the band ----


@dataclass(frozen=True)
class BandThreshold:
    """``c = 10^(p/(10q))`` for the band b = p/q dB, bracketed: ``lo < c < hi`` (proven)."""

    p: int
    q: int
    lo: Fraction
    hi: Fraction

    @staticmethod
    @functools.cache  # one bracket per band: every loop of every point proves against the same one
    def of(band_db: float) -> BandThreshold:
        b = Fraction(repr(float(band_db)))  # the decimal the band means (6.0 -> 6)
        p, q = b.numerator, b.denominator
        n = 10 * q
        if q > 1000:
            raise InputError(f"band {band_db!r} dB has too many decimals for an exact proof (at most 3)")
        centre = Fraction(10.0 ** (float(b) / 10.0))
        for k in range(40, 0, -4):  # widen until the bracket is proven (the first try always is)
            lo, hi = centre * (1 - Fraction(1, 2**k)), centre * (1 + Fraction(1, 2**k))
            if lo**n < Fraction(10) ** p < hi**n:
                return BandThreshold(p, q, lo, hi)
        raise ArithmeticError(f"could not bracket 10^({b}/10)")

    def at_most(self, r2: Fraction) -> bool | None:
        """``r² ≤ c`` exactly: True, False, or None (undecidable within MAX_BAND_EXPONENT)."""
        if r2 < self.lo:
            return True
        if r2 > self.hi:
            return False
        if 10 * self.q > MAX_BAND_EXPONENT:
            return None
        return r2 ** (10 * self.q) <= Fraction(10) ** self.p


@dataclass(frozen=True)
class GridBandProof:
    """``inside``: every grid point within ±b (None: some point undecided, none proven outside).

    ``first_outside`` and ``worst_outside``: (ω [rad/s], excess [dB], side) of the first point
    proven outside and of the one with the largest excess (the float margin's point).

    Parameters
    ----------
    inside : bool or None
        As above.
    points : int
        Grid points checked.
    first_outside, worst_outside : tuple or None
        As above.
    undecided : int
        Points neither proven inside nor outside.

    Raises
    ------
    Nothing.
    """

    inside: bool | None
    points: int
    first_outside: tuple[float, float, str] | None
    worst_outside: tuple[float, float, str] | None
    undecided: int


def _ratio_values(n: Poly, d: Poly, xs) -> list[tuple[int, int]]:
    """Exact ``n(x)/d(x)`` at rational points as integer pairs ``(num, den)``, den ≥ 0 (0 where d(x) = 0)."""
    (ni, ns), (di, ds) = scaled_integer_form(n), scaled_integer_form(d)
    shift = degree(d) - degree(n)
    alpha = ns / ds
    out = []
    for x in xs:
        a, b = x.numerator, x.denominator
        num, den = homogeneous(ni, a, b) * alpha.numerator, homogeneous(di, a, b) * alpha.denominator
        if shift >= 0:
            num *= b**shift
        else:
            den *= b**-shift
        out.append((-num, -den) if den < 0 else (num, den))
    return out


def _db(num: int, den: int) -> float:
    if den == 0:
        return math.inf
    if num == 0:
        return -math.inf
    return 10.0 * (math.log10(num) - math.log10(den))


def _within(num: int, den: int, t: BandThreshold) -> tuple[bool | None, bool | None]:
    """``(r² ≤ c, r² ≥ 1/c)`` for ``r² = num/den`` (den ≥ 0), each True, False or None (undecided);
    the bracket decides in integer products, the exact power test only inside it."""
    if den == 0:
        return False, True
    lo, hi = t.lo, t.hi
    if num * lo.denominator < lo.numerator * den:
        upper = True
    elif num * hi.denominator > hi.numerator * den:
        upper = False
    else:
        upper = t.at_most(Fraction(num, den))
    if num * lo.numerator >= lo.denominator * den:  # r² c_lo ≥ 1: r² ≥ 1/c_lo > 1/c
        lower = True
    elif num * hi.numerator < hi.denominator * den:  # r² c_hi < 1: r² < 1/c
        lower = False
    else:
        lower = None if num == 0 else t.at_most(Fraction(den, num))
    return upper, lower


def prove_grid_band(n: Poly, d: Poly, band_db: float, grid=EXACT_GRID) -> GridBandProof:
    """``|20 log10 r(ω_k)| ≤ b`` at every grid frequency, exactly (module docstring).

    Parameters
    ----------
    n, d : Poly
        |Z/Z_V|² = n/d in x = ω², exact.
    band_db : float
        The band b [dB] (the decimal it means).
    grid : tuple of Fraction
        The frequencies [rad/s] (default the thesis grid, `EXACT_GRID`).

    Returns
    -------
    GridBandProof
        The verdict and the points outside.

    Raises
    ------
    Nothing.
    """
    threshold = BandThreshold.of(band_db)
    undecided = 0
    outside = []
    for omega, (num, den) in zip(grid, _ratio_values(n, d, [w * w for w in grid]), strict=True):
        upper, lower = _within(num, den, threshold)
        if upper is False or lower is False:
            side = "upper" if upper is False else "lower"
            level = _db(num, den)
            outside.append((float(omega), (level if side == "upper" else -level) - float(band_db), side))
        elif upper is None or lower is None:
            undecided += 1
    inside = False if outside else (None if undecided else True)
    worst = max(outside, key=lambda o: o[1]) if outside else None
    return GridBandProof(inside, len(grid), outside[0] if outside else None, worst, undecided)


@dataclass(frozen=True)
class ContinuousBandProof:
    """The band on the whole interval: ``inside`` True (proven), False (proven outside on
    ``outside_on`` = (ω_lo, ω_hi), ``side``), or None (undecided within the bracket of c).

    Parameters
    ----------
    inside : bool or None
        As above.
    outside_on : tuple of float or None
        (ω_lo, ω_hi) [rad/s] where it is proven outside.
    side : str or None
        "upper" or "lower".

    Raises
    ------
    Nothing.
    """

    inside: bool | None
    outside_on: tuple[float, float] | None
    side: str | None


def _below_on(num: Poly, den: Poly, threshold: BandThreshold, a: Fraction, b: Fraction):
    """``num/den ≤ c`` on [a, b]: (True, None), (False, (x_lo, x_hi)) or (None, None)."""
    inside = sub(num, scale(threshold.lo, den))  # < 0 on [a, b] proves num/den < c_lo < c
    if sign_at(integer_form(inside), a) < 0 and count_roots(inside, a, b) == 0:
        return True, None
    outside = sub(num, scale(threshold.hi, den))  # > 0 somewhere proves num/den > c_hi > c
    roots = isolate_roots(outside, a, b, (b - a) / 10**12)
    edges = [a] + [x for pair in roots for x in pair] + [b]
    ints = integer_form(outside)
    for lo, hi in zip(edges[0::2], edges[1::2], strict=False):
        if lo < hi and sign_at(ints, (lo + hi) / 2) > 0:
            return False, (lo, hi)  # no root of `outside` strictly inside (lo, hi): positive throughout
    return None, None


def prove_continuous_band(n: Poly, d: Poly, band_db: float, interval=INTERVAL) -> ContinuousBandProof:
    """``|20 log10 r(ω)| ≤ b`` for every ω in ``interval``, exactly (module docstring).

    Parameters
    ----------
    n, d : Poly
        |Z/Z_V|² = n/d in x = ω², exact.
    band_db : float
        The band b [dB] (the decimal it means).
    interval : tuple of Fraction
        [a, b] [rad/s] (default [1/10, 1000]).

    Returns
    -------
    ContinuousBandProof
        Inside, outside (with where and which side), or undecided.

    Raises
    ------
    Nothing.
    """
    threshold = BandThreshold.of(band_db)
    a, b = interval[0] ** 2, interval[1] ** 2
    for side, (num, den) in (("upper", (n, d)), ("lower", (d, n))):
        inside, where = _below_on(num, den, threshold, a, b)
        if inside is False:
            return ContinuousBandProof(False, (_sqrt_up(where[0]), _sqrt_down(where[1])), side)
        if inside is None:
            return ContinuousBandProof(None, None, side)
    return ContinuousBandProof(True, None, None)
