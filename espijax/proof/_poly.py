"""Exact polynomials and rational functions over the rationals (standard library only).

A polynomial ``p(s) = Σ_k c_k s^k`` is a tuple of `Fraction` in *ascending* powers,
trimmed (no trailing zeros; the zero polynomial is ``()``). Every operation is exact:
nothing here rounds, so a cancellation found by `gcd` is a true common factor.

Integer forms (`integer_form`) serve the hot loops (Sturm sequences, evaluation at many
rational points): a polynomial times a positive rational scale has integer
coefficients, and the sign of ``p(a/b)`` is that of the homogeneous integer sum
``Σ c_k a^k b^(n-k)``.
"""

from __future__ import annotations

import math
from fractions import Fraction
from typing import NamedTuple

Poly = tuple  # tuple[Fraction, ...] or tuple[int, ...], ascending, trimmed


def poly(*coeffs) -> Poly:
    """``(c0, c1, ...)`` as an exact trimmed polynomial; floats are taken as the binary rationals they are."""
    return trim(tuple(Fraction(c) for c in coeffs))


def trim(p) -> Poly:
    p = tuple(p)
    n = len(p)
    while n and p[n - 1] == 0:
        n -= 1
    return p[:n]


def degree(p: Poly) -> int:
    """Degree; -1 for the zero polynomial."""
    return len(p) - 1


def add(*ps: Poly) -> Poly:
    n = max((len(p) for p in ps), default=0)
    return trim(sum(p[k] for p in ps if k < len(p)) for k in range(n))


def scale(a, p: Poly) -> Poly:
    return trim(a * c for c in p)


def sub(p: Poly, q: Poly) -> Poly:
    return add(p, scale(-1, q))


def mul(*ps: Poly) -> Poly:
    out: Poly = (1,)
    for p in ps:
        if not p or not out:
            return ()
        c = [0] * (len(out) + len(p) - 1)
        for i, a in enumerate(out):
            if a:
                for j, b in enumerate(p):
                    c[i + j] += a * b
        out = trim(c)
    return out


def power(p: Poly, k: int) -> Poly:
    return mul(*([p] * k)) if k else (1,)


def divmod_poly(a: Poly, b: Poly) -> tuple[Poly, Poly]:
    """``(q, r)`` with ``a = q b + r``, ``deg r < deg b`` (exact, over the rationals)."""
    if not b:
        raise ZeroDivisionError("division by the zero polynomial")
    r = [Fraction(c) for c in a]
    q = [Fraction(0)] * max(len(a) - len(b) + 1, 0)
    lead = Fraction(b[-1])
    for k in range(len(a) - len(b), -1, -1):
        f = r[k + len(b) - 1] / lead
        q[k] = f
        if f:
            for j, c in enumerate(b):
                r[k + j] -= f * c
    return trim(q), trim(r[: len(b) - 1])


def monic(p: Poly) -> Poly:
    return scale(1 / Fraction(p[-1]), p) if p else ()


def gcd(a: Poly, b: Poly) -> Poly:
    """Monic greatest common divisor: Euclid on primitive integer pseudo-remainders (exact, and much
    cheaper than Euclid over `Fraction`, whose coefficients grow at every step)."""
    a, b = integer_form(trim(a)), integer_form(trim(b))
    if len(a) < len(b):
        a, b = b, a
    while b:
        a, b = b, positive_pseudo_remainder(a, b)
    return monic(tuple(Fraction(c) for c in a)) if a else ()


def primitive(p: list[int]) -> tuple[int, ...]:
    """``p`` divided by the positive gcd of its coefficients, trimmed."""
    while p and p[-1] == 0:
        p.pop()
    g = math.gcd(*p) if p else 1
    return tuple(c // g for c in p)


def positive_pseudo_remainder(a: tuple[int, ...], b: tuple[int, ...]) -> tuple[int, ...]:
    """``rem(m a, b)`` with ``m = |lc(b)|^(deg a - deg b + 1) > 0``: integer, and a positive multiple of rem(a, b)."""
    db = len(b) - 1
    delta = len(a) - len(b)
    if delta < 0:
        return primitive(list(a))
    lead = b[-1]
    r = [c * abs(lead) ** (delta + 1) for c in a]
    for k in range(delta, -1, -1):
        top = r[k + db]
        if top:
            f, rest = divmod(top, lead)
            assert rest == 0  # the multiplier makes every quotient coefficient an integer
            for j, c in enumerate(b):
                r[k + j] -= f * c
    return primitive(r[:db])


def evaluate(p: Poly, x) -> Fraction:
    """``p(x)`` exactly (Horner)."""
    acc = Fraction(0)
    for c in reversed(p):
        acc = acc * x + c
    return acc


def abs2_on_axis(p: Poly) -> Poly:
    """``|p(jω)|²`` as a polynomial in ``x = ω²`` (real coefficients, so ``= Re² + ω² Im'²``).

    ``p(jω) = Σ_k c_k j^k ω^k``: the real part is ``Σ_{k even} (-1)^{k/2} c_k x^{k/2}`` and
    the imaginary part is ``ω Σ_{k odd} (-1)^{(k-1)/2} c_k x^{(k-1)/2}``.
    """
    re = trim(c * (-1) ** (k // 2) for k, c in enumerate(p) if k % 2 == 0)
    im = trim(c * (-1) ** (k // 2) for k, c in enumerate(p) if k % 2 == 1)
    return add(mul(re, re), mul((0, 1), im, im))


def integer_form(p: Poly) -> tuple[int, ...]:
    """``p`` times the positive rational that makes its coefficients coprime integers (same signs, same roots)."""
    return scaled_integer_form(p)[0]


def scaled_integer_form(p: Poly) -> tuple[tuple[int, ...], Fraction]:
    """``(ints, scale)`` with ``p = scale · ints``, ``scale > 0`` and ``ints`` coprime integers."""
    if not p:
        return (), Fraction(1)
    fr = [Fraction(c) for c in p]
    den = math.lcm(*(c.denominator for c in fr))
    ints = [int(c * den) for c in fr]
    g = math.gcd(*ints)
    return tuple(c // g for c in ints), Fraction(g, den)


def homogeneous(p: tuple[int, ...], a: int, b: int) -> int:
    """``b^n p(a/b) = Σ_k c_k a^k b^(n-k)`` for an integer polynomial of degree n (Horner; exact)."""
    acc = 0
    b_power = 1
    for c in reversed(p):
        acc = acc * a + c * b_power
        b_power *= b
    return acc


def sign_at(p: tuple[int, ...], x: Fraction) -> int:
    """Sign of an integer polynomial at a rational ``x = a/b`` (b > 0), from `homogeneous`."""
    v = homogeneous(p, x.numerator, x.denominator)
    return (v > 0) - (v < 0)


class RationalFunction(NamedTuple):
    """``num(s)/den(s)`` over the rationals, kept in lowest terms with a monic denominator."""

    num: Poly
    den: Poly

    @staticmethod
    def of(num: Poly, den: Poly = (1,)) -> RationalFunction:
        num, den = trim(num), trim(den)
        if not den:
            raise ZeroDivisionError("rational function with a zero denominator")
        g = gcd(num, den) if num else den
        n, _ = divmod_poly(num, g)
        d, _ = divmod_poly(den, g)
        lead = Fraction(d[-1])
        return RationalFunction(scale(1 / lead, n), scale(1 / lead, d))

    def __add__(self, other: RationalFunction) -> RationalFunction:
        return RationalFunction.of(add(mul(self.num, other.den), mul(other.num, self.den)), mul(self.den, other.den))

    def __sub__(self, other: RationalFunction) -> RationalFunction:
        return self + other.scaled(-1)

    def __mul__(self, other: RationalFunction) -> RationalFunction:
        return RationalFunction.of(mul(self.num, other.num), mul(self.den, other.den))

    def __truediv__(self, other: RationalFunction) -> RationalFunction:
        if not other.num:
            raise ZeroDivisionError("division by the zero rational function")
        return RationalFunction.of(mul(self.num, other.den), mul(self.den, other.num))

    def scaled(self, a) -> RationalFunction:
        return RationalFunction(scale(Fraction(a), self.num), self.den)

    def inverse(self) -> RationalFunction:
        return RationalFunction.of((1,)) / self
