"""The sampled loop, exactly: the rationalised hold-equivalent joint, the Tustin or held law, the delay, in w.

Nothing here shares code with the JAX model (`espijax.model._sampled`), whose design it
re-derives: with ``w = (2/T)(z - 1)/(z + 1)`` the unit circle is the imaginary axis, the
Tustin law is the continuous law in w, the delay is ``z^{-D} = ((1 - wT/2)/(1 + wT/2))^D``,
and the zero-order-hold joint ``G(z) = C(zI - Φ)^{-1}Γ`` is, in ``δ = (z - 1)/T =
w/(1 - wT/2)``, ``C(δI - Ψ)^{-1}Γ̂`` with ``Ψ = A φ1(AT)``, ``Γ̂ = φ1(AT) B``.

The rationalised plant. ``φ1(AT) = Σ_k (AT)^k/(k+1)!`` is summed exactly over the rationals
(A from the plant's floats, T = 1/rate) until the tail bound ``a^(K+1)/(K+2)! /
(1 - a/(K+3))`` (a = ‖AT‖∞) is below 2^-140, then every entry is rounded to a multiple of
2^-128: the proof is for the joint with that rational φ̃1, whose entries are within
`PHI1_ERROR` of the true φ1(AT) (the rounding plus the tail). Faddeev–LeVerrier gives the
monic ``a(δ) = det(δI - Ψ)`` and the numerators exactly; each is mapped to w with
``p_w = Σ_k p_k w^k (1 - wT/2)^(4-k)``.

The rationalised controller (``discretisation="zoh"``, `zoh_law`). The law's transfer function over
Q(s) (Cramer's rule on its own rows) is realised in the observable canonical form in ``s̃ = sT`` and
held exactly as the joint is: ``φ̃1`` of its companion matrix at period 1 (the same series and rounding,
entries within `PHI1_ERROR` of the true φ1), Faddeev–LeVerrier in ``ζ = z - 1``, then w. The proof is
for the loop with that rationalised controller (and joint); no float matrix exponential enters it. The
model computes the same hold equivalent in floats (a chain realisation, expm), so a result's float
controller and the proven one differ by the model's rounding (measured ≤ 3e-14 relative in σ̄²).

The loop is the MISO system of `_loops` with the joint rows ``a q = N_qu u + N_qτ τ``,
``a θ = N_θu u + N_θτ τ`` and the law row ``p̄ u = p · law``; the determinant of that system
is ``a χ`` (the two joint rows carry a² where the joint has a), so χ is its exact quotient by a
(a nonzero remainder is an error). Stability: χ Hurwitz in w and
of its formal degree ``deg a + deg det(controller rows)`` (a lower degree is a root at
z = -1, which is not Schur stable): then all ``deg χ`` roots of the discrete characteristic
polynomial lie inside the unit circle. The objective (the weight evaluated at w, as in the
model) is ``σ̄² = f/g`` in ``x = ν²``, its peak over ν ∈ [0, ∞) the peak over ω ∈ [0, π/T].

The band at grid point ω_k compares the sampled impedance at ``ν_k = (2/T) tan(ω_k T/2)`` with
the reference at ω_k. ν_k is irrational: it is enclosed in rationals (sin and cos by their
alternating series with the remainder bound) and ``|Z|²`` bounded over the enclosure by the
mean value theorem; a point the enclosure cannot decide is undecided, never inside. The
band on the continuous interval is not proven here (the map ω ↦ ν is transcendental).
"""

from __future__ import annotations

import math
from fractions import Fraction

from ._bounds import BandThreshold, GridBandProof
from ._loops import UNKNOWNS, _abs2, _cleared, _Form, _miso_rows, _weighted_sum, determinant, solve_rows
from ._poly import Poly, RationalFunction, add, degree, divmod_poly, mul, poly, power, scale

RF = RationalFunction
#: the rationalised φ1(AT): entries multiples of 2^-128, within this of the true ones
PHI1_ERROR = Fraction(1, 2**128)
_TAIL = Fraction(1, 2**140)
_GRID_PRECISION = 2**200  # the enclosures of ν_k: rationals of this denominator, rounded outward


def _matmul(X, Y):
    return [[sum(X[i][k] * Y[k][j] for k in range(len(Y))) for j in range(len(Y[0]))] for i in range(len(X))]


def plant_state_space(plant) -> tuple[list, list]:
    """``(A, B)`` of the joint with its dampers, state (q, q̇, θ, θ̇), inputs (u, τ_ext), as rationals."""
    M, B, K, dK, dth, dq = tuple(Fraction(x) for x in plant) + (Fraction(0),) * (6 - len(plant))
    A = [
        [0, 1, 0, 0],
        [-K / M, -(dK + dq) / M, K / M, dK / M],
        [0, 0, 0, 1],
        [K / B, dK / B, -K / B, -(dK + dth) / B],
    ]
    Bm = [[0, 0], [0, 1 / M], [0, 0], [1 / B, 0]]
    return [[Fraction(x) for x in r] for r in A], [[Fraction(x) for x in r] for r in Bm]


def _round(x: Fraction) -> Fraction:
    return Fraction(round(x * 2**128), 2**128)


def phi1(A: list, T: Fraction) -> list:
    """``φ̃1(AT)``: the series summed exactly to a tail below 2^-140, rounded to 2^-128 (module docstring)."""
    n = len(A)
    X = [[a * T for a in row] for row in A]
    norm = max(sum(abs(x) for x in row) for row in X)
    term = [[Fraction(int(i == j)) for j in range(n)] for i in range(n)]  # X^k/(k+1)! at k = 0
    total = [row[:] for row in term]
    k = 0
    while True:
        k += 1
        term = [[x / (k + 1) for x in row] for row in _matmul(X, term)]
        total = [[a + b for a, b in zip(r, s, strict=True)] for r, s in zip(total, term, strict=True)]
        if k + 3 > 2 * norm:
            tail = norm ** (k + 1) / _factorial(k + 2) / (1 - norm / (k + 3))
            if tail < _TAIL:
                return [[_round(x) for x in row] for row in total]


def _factorial(n: int) -> int:
    out = 1
    for i in range(2, n + 1):
        out *= i
    return out


def faddeev(A: list) -> tuple[Poly, list]:
    """``det(δI - A)`` (ascending, monic) and ``adj(δI - A)`` as a matrix of polynomials, exactly."""
    n = len(A)
    eye = [[Fraction(int(i == j)) for j in range(n)] for i in range(n)]
    c = [Fraction(1)]  # descending
    mats = []
    Mk = eye
    for k in range(1, n + 1):
        if k > 1:
            Mk = [[x + (c[-1] if i == j else 0) for j, x in enumerate(row)] for i, row in enumerate(_matmul(A, Mk))]
        mats.append(Mk)  # the coefficient of δ^(n-k)
        AM = _matmul(A, Mk)
        c.append(-sum(AM[i][i] for i in range(n)) / k)
    adj = [[poly(*(mats[n - 1 - p][i][j] for p in range(n))) for j in range(n)] for i in range(n)]
    return poly(*reversed(c)), adj


def delta_to_w(p: Poly, T: Fraction, m: int = 4) -> Poly:
    """``(1 - wT/2)^m p(w/(1 - wT/2))`` for ``deg p ≤ m``."""
    lag = poly(1, -T / 2)
    return add(*(scale(c, mul(poly(*([0] * k + [1])), power(lag, m - k))) for k, c in enumerate(p)))


def hold_joint(plant, rate, delay=0) -> tuple[Poly, list]:
    """``(a, N)`` in w: a (degree 4) and N[i][j], rows (q, θ), columns (u, τ_ext), of the rationalised joint.

    A fractional ``delay`` D: with ``c = ⌈D⌉``, ``τ = (1 - c + D)T`` the torque's column is
    ``C adj(δI - Ψ)(Γ̂0 + Γ̂1 + Tδ Γ̂0)``, ``Γ0 = (T - τ) φ̃1(A(T - τ)) B``, ``Γ1 = (I + A(T - τ)φ̃1(A(T - τ)))
    τ φ̃1(Aτ) B`` (hats: over T; every φ̃1 rationalised as above), the factor z^{-c} the caller's."""
    T = 1 / Fraction(rate)
    D = Fraction(delay)
    tau = (1 - math.ceil(D) + D) * T
    late = T - tau
    A, Bm = plant_state_space(plant)
    p1 = phi1(A, T)
    psi, gam = _matmul(A, p1), _matmul(p1, Bm)
    bu = [[row[0]] for row in Bm]
    p_late, p_tau = phi1(A, late), (p1 if tau == T else phi1(A, tau))  # a whole delay: Γ0 = 0, Γ1 = Γ
    g0 = [[late / T * x[0]] for x in _matmul(p_late, bu)]
    e_late = [[int(i == j) + late * x for j, x in enumerate(row)] for i, row in enumerate(_matmul(A, p_late))]
    g1 = [[tau / T * x[0]] for x in _matmul(e_late, _matmul(p_tau, bu))]
    a, adj = faddeev(psi)
    N = []
    for i in (0, 2):
        n_u = add(*(mul(adj[i][k], poly(g0[k][0] + g1[k][0])) for k in range(4)))
        n_u = add(n_u, *(mul(adj[i][k], poly(0, T * g0[k][0])) for k in range(4)))
        n_tau = add(*(mul(adj[i][k], poly(gam[k][1])) for k in range(4)))
        N.append([n_u, n_tau])
    return delta_to_w(a, T), [[delta_to_w(x, T) for x in row] for row in N]


def _controller_law(variant: int, c: dict, plant, sensors: dict) -> tuple[list[Poly], Poly]:
    """The continuous law ``u = (n_q q_n + n_θ θ_n + n_τ τ_meas) / den`` over Q[s], by Cramer's rule on the
    law's own rows (q_m, τ̂, u) of `_loops._miso_rows`."""
    rows = [_cleared(r) for r in _miso_rows(variant, c, plant, sensors)[2:]]
    unknowns = ("qm", "tauhat", "u")
    M = [[row.get(x, ()) for x in unknowns] for row in rows]
    den = determinant(M)
    nums = []
    for inp in ("q", "theta", "tau"):  # q_n's coefficient is q's (and θ_n's θ's) in the measured rows
        nums.append(
            determinant(
                [[scale(-1, row.get(inp, ())) if x == "u" else row.get(x, ()) for x in unknowns] for row in rows]
            )
        )
    return nums, den


def zoh_law(variant: int, c: dict, plant, sensors: dict, rate) -> tuple[list[Poly], Poly]:
    """The rationalised zero-order-hold equivalent of the law in w: ``(nums (q, θ, τ), den)``.

    The law ``N/den`` (degree n) in ``s̃ = sT`` is realised in the observable canonical form over Q (the
    monic ``den(s̃/T)`` and ``N(s̃/T)`` scaled alike), its hold at period 1 is ``Ψ = A φ̃1(A)``,
    ``Γ̂ = φ̃1(A) B`` in ``ζ = z - 1`` with `phi1` (entries within `PHI1_ERROR` of φ1(A)), Faddeev–LeVerrier
    gives ``den_ζ`` and ``N_ζ = C adj(ζI - Ψ) Γ̂ + D den_ζ`` exactly, and ``ζ = Tw/(1 - wT/2)`` maps them to
    w. The proof is for this rationalised controller."""
    T = 1 / Fraction(rate)
    nums, den = _controller_law(variant, c, plant, sensors)
    n = degree(den)
    if any(degree(x) > n for x in nums):
        raise ArithmeticError("the law is not proper: it has no hold equivalent")
    lead = den[n]
    mono = [den[k] * T ** (n - k) / lead for k in range(n + 1)]
    scaled = [[(x[k] if k < len(x) else 0) * T ** (n - k) / lead for k in range(n + 1)] for x in nums]
    feed = [x[n] for x in scaled]
    A = [[Fraction(int(i == j + 1)) for j in range(n)] for i in range(n)]
    for i in range(n):
        A[i][n - 1] = -mono[i]
    Bm = [[x[k] - f * mono[k] for x, f in zip(scaled, feed, strict=True)] for k in range(n)]
    p1 = phi1(A, Fraction(1))
    psi, gam = _matmul(A, p1), _matmul(p1, Bm)
    den_z, adj = faddeev(psi)
    out = []
    for j, f in enumerate(feed):
        nz = add(*(mul(adj[n - 1][k], poly(gam[k][j])) for k in range(n)), scale(f, den_z))
        out.append(delta_to_w(tuple(x * T**k for k, x in enumerate(nz)), T, n))
    return out, delta_to_w(tuple(x * T**k for k, x in enumerate(den_z)), T, n)


def _zoh_rows(variant: int, c: dict, plant, sensors: dict, rate, lag) -> list[_Form]:
    """The controller's rows with its hold equivalent: ``q_m = 0``, ``τ̂ = 0`` (unused) and
    ``p̄ den_w u = p (n_q q_n + n_θ θ_n + n_τ τ)``, measured (q_n = q + n_q, θ_n = θ + n_θ)."""
    (n_q, n_th, n_tau), den = zoh_law(variant, c, plant, sensors, rate)
    p, pb = lag
    law = _Form(
        u=RF.of(mul(pb, den)),
        q=RF.of(scale(-1, mul(p, n_q))),
        nq=RF.of(scale(-1, mul(p, n_q))),
        theta=RF.of(scale(-1, mul(p, n_th))),
        ntheta=RF.of(scale(-1, mul(p, n_th))),
    )
    if n_tau:
        law["tau"] = RF.of(scale(-1, mul(p, n_tau)))
    return [_Form(qm=RF.of(poly(1))), _Form(tauhat=RF.of(poly(1))), law]


def exact_sampled_loop(variant: int, c: dict, plant, weight, sensors: dict, sampling: dict):
    """``(χ, formal degree, (f, g), (n, d))``: χ in w, σ̄² = f/g and ``|Z|²``-terms ``n/d = |χ|²/|q_tau num|²``
    in x = ν² (without the reference, which the band reads at ω_k)."""
    T = 1 / Fraction(sampling["rate"])
    D = math.ceil(Fraction(sampling["delay"]))  # whole samples of z^{-1}; a fraction is in the joint's N
    a, N = hold_joint(plant, sampling["rate"], sampling["delay"])
    joint = (
        _Form(q=RF.of(a), u=RF.of(scale(-1, N[0][0])), tau=RF.of(scale(-1, N[0][1]))),
        _Form(theta=RF.of(a), u=RF.of(scale(-1, N[1][0])), tau=RF.of(scale(-1, N[1][1]))),
    )
    lag = (power(poly(1, -T / 2), D), power(poly(1, T / 2), D))
    forms = _miso_rows(variant, c, plant, sensors, joint=joint, lag=lag)
    if sampling.get("discretisation") == "zoh":
        forms = forms[:2] + _zoh_rows(variant, c, plant, sensors, sampling["rate"], lag)
    full, cramer = solve_rows(forms)
    chi, rest = divmod_poly(full, a)  # the joint rows a q = N (u, τ) bring one factor a too many: a χ
    if rest:
        raise ArithmeticError("the sampled loop's determinant is not divisible by the joint's a(w)")
    rows = [_cleared(r) for r in forms[2:]]
    controller = determinant([[row.get(x, ()) for x in UNKNOWNS[2:]] for row in rows])
    u_nq, u_nth, u_tau, q_tau = cramer("u", "nq"), cramer("u", "ntheta"), cramer("u", "tau"), cramer("q", "tau")
    objective = _weighted_sum([(1, u_nq), (1, u_nth), (0, u_tau)], weight)
    q_num, q_den = _abs2(q_tau)
    return chi, degree(a) + degree(controller), objective, (q_den, q_num)


# ---- the band at the grid's physical frequencies ----


def _sin_cos(y: Fraction) -> tuple[Fraction, Fraction, Fraction, Fraction]:
    """``(sin_lo, sin_hi, cos_lo, cos_hi)`` for 0 < y < 2 from the alternating series (terms decrease
    from the first, so each partial sum brackets the value with the next term)."""
    s, c = Fraction(0), Fraction(0)
    term_s, term_c = y, Fraction(1)
    k = 0
    while True:
        s += term_s
        c += term_c
        term_s = -term_s * y * y / ((2 * k + 2) * (2 * k + 3))
        term_c = -term_c * y * y / ((2 * k + 1) * (2 * k + 2))
        k += 1
        if abs(term_s) < Fraction(1, 2**220) and abs(term_c) < Fraction(1, 2**220):
            return min(s, s + term_s), max(s, s + term_s), min(c, c + term_c), max(c, c + term_c)


def frequency_enclosure(omega: Fraction, T: Fraction) -> tuple[Fraction, Fraction]:
    """Rationals ``x_lo ≤ ν² ≤ x_hi`` for ``ν = (2/T) tan(ωT/2)`` (0 < ωT/2 < π/2), rounded outward."""
    s_lo, s_hi, c_lo, c_hi = _sin_cos(omega * T / 2)
    if c_lo <= 0:
        raise ArithmeticError("ωT/2 is not below π/2")
    lo, hi = 2 / T * s_lo / c_hi, 2 / T * s_hi / c_lo
    P = _GRID_PRECISION
    lo = Fraction((lo * P).__floor__(), P)
    hi = Fraction(-((-hi * P).__floor__()), P)
    return lo * lo, hi * hi


def _range_on(p: Poly, lo: Fraction, hi: Fraction) -> tuple[Fraction, Fraction]:
    """``p`` on [lo, hi] ⊂ [0, ∞): ``p(lo) ± (hi - lo) Σ k |p_k| hi^(k-1)`` (mean value theorem)."""
    v = Fraction(0)
    for coeff in reversed(p):
        v = v * lo + coeff
    slope = sum(k * abs(coeff) * hi ** (k - 1) for k, coeff in enumerate(p) if k)
    e = (hi - lo) * slope
    return v - e, v + e


def prove_sampled_grid_band(n: Poly, d: Poly, ref_abs2: Poly, band_db: float, rate, grid) -> GridBandProof:
    """``|20 log10 |Z(e^{jω_kT}) / Z_V(jω_k)|| ≤ b`` at every grid point, ``|Z|² = n(ν_k²)/d(ν_k²)``,
    ``|r_V|²`` at ω_k² (module docstring): a point is decided from rational bounds only."""
    t = BandThreshold.of(band_db)
    T = 1 / Fraction(rate)
    outside, undecided = [], 0
    for omega in grid:
        x_lo, x_hi = frequency_enclosure(omega, T)
        n_lo, n_hi = _range_on(n, x_lo, x_hi)
        d_lo, d_hi = _range_on(d, x_lo, x_hi)
        r = sum(cf * (omega * omega) ** k for k, cf in enumerate(ref_abs2))
        if d_lo <= 0 or n_lo <= 0 or r <= 0:
            undecided += 1
            continue
        r_lo, r_hi = n_lo / (d_hi * r), n_hi / (d_lo * r)  # |Z/Z_V|² ∈ [r_lo, r_hi]
        side = None
        if r_lo > t.hi:
            side, level = "upper", r_lo
        elif r_hi * t.hi < 1:
            side, level = "lower", r_hi
        if side is not None:
            db = 10 * _log10(level)
            outside.append((float(omega), (db if side == "upper" else -db) - float(band_db), side))
        elif not (r_hi < t.lo and r_lo * t.lo >= 1):
            undecided += 1
    inside = False if outside else (None if undecided else True)
    worst = max(outside, key=lambda o: o[1]) if outside else None
    return GridBandProof(inside, len(grid), outside[0] if outside else None, worst, undecided)


def _log10(x: Fraction) -> float:
    return math.log10(x.numerator) - math.log10(x.denominator)
