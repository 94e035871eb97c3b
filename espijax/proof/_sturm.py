"""Exact real-root counting (Sturm sequences) and the exact Routh–Hurwitz test.

Sturm's theorem: for a square-free-or-not polynomial p with Sturm sequence
``p_0 = p, p_1 = p', p_{k+1} = -rem(p_{k-1}, p_k)``, the number of *distinct* real roots
in ``(a, b]`` is ``V(a) - V(b)``, V the number of sign changes of the sequence at a
point (a and b not roots of p). Every member is kept as a primitive integer
polynomial scaled by a *positive* factor (pseudo-remainders with the multiplier
``|lc|^(δ+1)``), which leaves every sign, and so every count, unchanged.
"""

from __future__ import annotations

import math
from fractions import Fraction

from ._poly import Poly, degree, divmod_poly, integer_form, positive_pseudo_remainder, primitive, sign_at

INF = math.inf


def _chain(p0: tuple[int, ...]) -> list[tuple[int, ...]]:
    p1 = primitive([k * c for k, c in enumerate(p0)][1:])
    seq = [p0, p1]
    while len(seq[-1]) > 1:
        r = positive_pseudo_remainder(seq[-2], seq[-1])
        if not r:
            break
        seq.append(tuple(-c for c in r))
    return seq


def sturm_sequence(p: Poly) -> list[tuple[int, ...]]:
    """The Sturm sequence of the square-free part of ``p`` (positive multiples of the classical one).

    Square-free, so that an end point that is a root counts as Sturm's theorem says: the
    roots in ``(a, b]`` are ``V(a) - V(b)`` wherever a and b lie.

    Parameters
    ----------
    p : Poly
        Exact, ascending.

    Returns
    -------
    list of tuple of int
        The sequence as integer polynomials.

    Raises
    ------
    Nothing.
    """
    p0 = integer_form(p)
    if len(p0) <= 1:
        return [p0]
    seq = _chain(p0)
    if len(seq[-1]) > 1:  # the last member is gcd(p, p'): divide it out
        quotient, rest = divmod_poly(tuple(Fraction(c) for c in p0), tuple(Fraction(c) for c in seq[-1]))
        assert not rest
        seq = _chain(integer_form(quotient)) if len(quotient) > 1 else [integer_form(quotient)]
    return seq


def _sign_changes(signs) -> int:
    nonzero = [s for s in signs if s]
    return sum(1 for u, v in zip(nonzero, nonzero[1:], strict=False) if u != v)


def variations(seq: list[tuple[int, ...]], x) -> int:
    """Sign changes of the sequence at a rational x, or at ``math.inf``/``-math.inf``."""
    if x == INF:
        return _sign_changes((q[-1] > 0) - (q[-1] < 0) for q in seq)
    if x == -INF:
        return _sign_changes(((q[-1] > 0) - (q[-1] < 0)) * (-1) ** (len(q) - 1) for q in seq)
    x = Fraction(x)
    return _sign_changes(sign_at(q, x) for q in seq)


def count_roots(p: Poly, a, b, seq: list[tuple[int, ...]] | None = None) -> int:
    """Number of distinct real roots of p in ``(a, b]`` (a may be ``-inf``, b may be ``inf``).

    Parameters
    ----------
    p : Poly
        Exact, ascending.
    a, b : Fraction or float
        The interval (a, b] (±inf allowed).
    seq : list or None
        Its Sturm sequence where computed (None: computed here).

    Returns
    -------
    int
        The count.

    Raises
    ------
    RuntimeError
        A count outside [0, deg p]: Sturm's theorem broken (an internal error, never a result).
    """
    seq = seq if seq is not None else sturm_sequence(p)
    n = variations(seq, a) - variations(seq, b)
    if not 0 <= n <= len(seq[0]) - 1:  # a proof checks its own invariants: a wrong count must not loop on
        raise RuntimeError(f"Sturm count {n} of a degree-{len(seq[0]) - 1} polynomial in ({a}, {b}]: inconsistent")
    return n


def isolate_roots(p: Poly, a: Fraction, b: Fraction, width: Fraction) -> list[tuple[Fraction, Fraction]]:
    """Disjoint intervals ``(lo, hi]``, each holding exactly one distinct real root of p in ``(a, b]``,
    ``hi - lo <= width``: splitting (`_split`) by exact Sturm counts until each interval holds one
    root, then by the sign of the square-free part alone (`_narrow`).

    Parameters
    ----------
    p : Poly
        Exact, ascending.
    a, b : Fraction
        The interval (a, b].
    width : Fraction
        The widest interval returned.

    Returns
    -------
    list of tuple of Fraction
        The isolating intervals, one per distinct root.

    Raises
    ------
    RuntimeError
        Inconsistent Sturm counts (`count_roots`): an internal error, never a result.
    """
    seq = sturm_sequence(p)
    out = []
    stack = [(Fraction(a), Fraction(b), count_roots(p, a, b, seq))]
    while stack:
        lo, hi, n = stack.pop()
        if n == 0:
            continue
        if n == 1:
            out.append(_narrow(seq[0], lo, hi, width))
            continue
        mid = _split(lo, hi)
        left = count_roots(p, lo, mid, seq)
        if left > n:  # the halves' counts must add up: else the splitting would never end
            raise RuntimeError(f"Sturm counts of ({lo}, {mid}] and ({lo}, {hi}]: {left} > {n}")
        stack += [(mid, hi, n - left), (lo, mid, left)]
    return sorted(out)


def _split(lo: Fraction, hi: Fraction) -> Fraction:
    """A point strictly inside ``(lo, hi)``: 0 where the interval holds it; where one end's magnitude
    is more than 4 times the other's (1 for an end at 0), a power of two near their geometric mean,
    so that a root bound of 1e30 comes down to a root at 1e-3 in a few dozen splits where halving
    takes a hundred; else the midpoint."""
    if lo < 0 < hi:
        return Fraction(0)
    a, b = (lo, hi) if lo >= 0 else (-hi, -lo)  # 0 <= a < b
    small = a if a > 0 else Fraction(1)
    if b > 4 * small:
        mid = Fraction(2) ** ((_log2(small) + _log2(b)) // 2) * (1 if lo >= 0 else -1)
        if lo < mid < hi:
            return mid
    return (lo + hi) / 2


def _log2(x: Fraction) -> int:
    """``log2 x`` to within 1, for x > 0."""
    return x.numerator.bit_length() - x.denominator.bit_length()


def _narrow(q: tuple[int, ...], lo: Fraction, hi: Fraction, width: Fraction) -> tuple[Fraction, Fraction]:
    """``(lo', hi'] ⊆ (lo, hi]`` with ``hi' - lo' <= width`` around the one root r of the square-free q
    in ``(lo, hi]``. r is simple, so q has the sign of q(hi) on (r, hi] and the other sign on
    (lo, r): one evaluation of q per split, where a Sturm count evaluates the whole sequence."""
    s_hi = sign_at(q, hi)
    while hi - lo > width:
        if s_hi == 0:  # r = hi
            return max(lo, hi - width), hi
        mid = _split(lo, hi)
        s_mid = sign_at(q, mid)
        if s_mid == 0:  # r = mid
            return max(lo, mid - width), mid
        if s_mid == s_hi:
            hi = mid
        else:
            lo = mid
    return lo, hi


def routh_first_column(p: Poly) -> list[Fraction] | None:
    """First column of the Routh array of p (descending powers), or None where a zero entry
    stops it (then p has a root on or right of the imaginary axis)."""
    c = [Fraction(x) for x in reversed(p)]  # descending
    rows = [c[0::2], c[1::2]]
    n = degree(p)
    while len(rows) < n + 1:
        top, below = rows[-2], rows[-1]
        if not below or below[0] == 0:
            return None
        nxt = []
        for k in range(len(top) - 1):
            b_next = below[k + 1] if k + 1 < len(below) else Fraction(0)
            nxt.append((below[0] * top[k + 1] - top[0] * b_next) / below[0])
        rows.append(nxt if nxt else [Fraction(0)])
    column = [r[0] if r else Fraction(0) for r in rows]
    return None if any(x == 0 for x in column) else column


def right_half_plane_roots(p: Poly) -> int | None:
    """Number of roots with positive real part by Routh's sign changes, or None where the
    array has a zero in its first column (a root on the axis or a degenerate array).

    Parameters
    ----------
    p : Poly
        Exact, ascending.

    Returns
    -------
    int or None
        The count.

    Raises
    ------
    Nothing.
    """
    column = routh_first_column(p)
    if column is None:
        return None
    return _sign_changes((x > 0) - (x < 0) for x in column)


def is_hurwitz(p: Poly) -> bool:
    """Every root in the open left half plane, exactly: a full first column of one sign.

    Parameters
    ----------
    p : Poly
        Exact, ascending.

    Returns
    -------
    bool
        The verdict.

    Raises
    ------
    Nothing.
    """
    return degree(p) >= 1 and right_half_plane_roots(p) == 0
