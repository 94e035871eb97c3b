"""The closed loops rebuilt in exact rational arithmetic, from the thesis's equations.

Nothing here shares code with the JAX model: the SISO loop is the thesis's chain of
transfer functions, the MISO loop is the implementation's equations solved as a
linear system over the rational functions. Every input is an exact rational (a
float is the binary rational it is).

SISO (ESπ0–4, Sections 2.1, 3.5): the plant (2.12), (2.13) with its dampers (k = K + dK s)
solved for q, ``G = k/d_G``, ``G_d = (B s² + dθ s + k)/d_G`` with
``d_G = (M s² + dq s + k)(B s² + dθ s + k) - k²``; K1, K2 of
Table 3.3; the 3-DoF law (3.19)

    K_y = D_η M/K s³ + (B/K) K2 s² + D_η (K + K2)/K s + K2,   K_τ = D_η s / K,

and (2.2)–(2.5), (3.24), (3.25): ``L = K_y G``, ``S = 1/(1+L)``, ``T = L S``,
``N = -K_y S``, ``D = K_y S (K_d - G_d)`` with ``K_d = K_τ/K_y``,
``Z = 1/(s (G_d S + K_d T))``. The characteristic polynomial is that of the
interconnection as built, ``χ = d2 d_G + k n_c`` with ``K_y = n_c/d2`` over the Table 3.3
denominator d2 (nothing cancelled, so a hidden controller mode is one of its roots).

MISO (Section 3.4): unknowns (q, θ, q_m, τ̂, u), inputs (n_q, n_θ, τ_ext); the rows are
the link and motor equations, ``g q_m = K_m q_n``, the torque sensor ``τ̂ = τ_ext`` or the
momentum observer ``(s + K_O) τ̂ = K_O (M s V q_n - K(θ_n - q_n))``, and the law
(2.16)–(2.19) with q̈, q⃛ from (3.14), (3.15) (see `espijax.model` for the variables).
Each row is cleared of its denominators; χ is the determinant of the 5×5 polynomial
matrix and every transfer function follows by Cramer's rule.

Both give, in ``x = ω²``: ``σ̄²(ω) = f(x)/g(x)`` of the objective row and
``|Z/Z_V|²(ω) = n(x)/d(x)`` with ``|M s² + D_V s + K_V|² = (K_V - M x)² + 4ζ² K_V M x``
(D_V² is rational even where D_V is not). The law reads the plant's M, B and K; the
dampers are the plant's alone.
"""

from __future__ import annotations

from fractions import Fraction
from typing import NamedTuple

from ._poly import Poly, RationalFunction, abs2_on_axis, add, divmod_poly, gcd, mul, poly, power, scale, sub

RF = RationalFunction
S = (Fraction(0), Fraction(1))  # the polynomial s


class ExactLoop(NamedTuple):
    """One closed loop, exactly: χ in s; ``σ̄² = f/g`` and ``|Z/Z_V|² = n/d`` in x = ω².

    Parameters
    ----------
    characteristic : Poly
        χ, ascending in s.
    objective : tuple of Poly
        (f, g) of σ̄² in x = ω².
    band : tuple of Poly
        (n, d) of |Z/Z_V|² in x.

    Raises
    ------
    Nothing.
    """

    characteristic: Poly
    objective: tuple[Poly, Poly]
    band: tuple[Poly, Poly]


def _table_3_3(variant: int, c: dict) -> tuple[RF, RF, Poly]:
    """``(K1, K2, d2)`` of Table 3.3; d2 is the common denominator as the thesis writes it."""
    Kq, Km, Dq, m = c["Kq"], c["Km"], c["Dq"], c["m"]
    if variant == 0:
        d2 = poly(1)
        return RF.of(poly(Kq)), RF.of(poly(Kq, Dq)), d2
    if variant in (1, 2):
        d2 = poly(Km + Kq, Dq, m if variant == 2 else 0)
        return RF.of(poly(Km * Kq), d2), RF.of(poly(Km * Kq, Dq * Km, Km * m if variant == 2 else 0), d2), d2
    d2 = poly(Km, Dq, m if variant == 4 else 0)
    mass = (Km + Kq) * m if variant == 4 else 0
    return RF.of(poly(Kq)), RF.of(poly(Km * Kq, Dq * Km + Dq * Kq, mass), d2), d2


def plant_matrix(plant) -> tuple[Poly, Poly, Poly]:
    """``(M s² + dq s + k, B s² + dθ s + k, k)`` with ``k = K + dK s``: the plant (2.12), (2.13) with
    its dampers is ``[[link, -k], [-k, motor]] (q, θ) = (τ_ext, u)``."""
    M, B, K, dK, dth, dq = tuple(plant) + (0,) * (6 - len(plant))  # (M, B, K): undamped
    k = poly(K, dK)
    return add(poly(0, dq, M), k), add(poly(0, dth, B), k), k


def plant_terms(plant) -> tuple[Poly, Poly, Poly]:
    """``(d_G, n_Gd, k)``: the plant solved for q by Cramer's rule, ``q = (n_Gd τ + k u)/d_G``,
    ``d_G = link · motor - k²``, ``n_Gd = motor``."""
    link, motor, k = plant_matrix(plant)
    return sub(mul(link, motor), mul(k, k)), motor, k


def reference_abs2(plant, ref) -> Poly:
    """``|M s² + D_V s + K_V|²`` in x with ``D_V² = 4 ζ² K_V M``."""
    M = plant[0]
    Kv, zeta = ref
    return add(mul(poly(Kv, -M), poly(Kv, -M)), poly(0, 4 * zeta * zeta * Kv * M))


def _abs2(f: RF) -> tuple[Poly, Poly]:
    return abs2_on_axis(f.num), abs2_on_axis(f.den)


def _lcm(*ps: Poly) -> Poly:
    out: Poly = (Fraction(1),)
    for p in ps:
        out = divmod_poly(mul(out, p), gcd(out, p))[0]
    return out


def _weighted_sum(terms: list[tuple[int, RF]], weight) -> tuple[Poly, Poly]:
    """``Σ_i |w_i H_i|²`` in x as ``f/g``, ``w_i`` = K_N/(s+ω_c)³ (flag 1) or 1 (flag 0).

    Over the lcm ``p`` of the denominators: ``H_i = a_i/p``, ``f = Σ_i |a_i|² ρ_i`` with
    ``ρ = K_N²`` (weighted) or ``(x + ω_c²)³`` (not), ``g = |p|² (x + ω_c²)³``; nothing is
    reduced in x (the Sturm sequences do not need it).
    """
    KN, wc = weight
    cube_abs2 = power(poly(wc * wc, 1), 3)  # |(jω + ω_c)³|² = (x + ω_c²)³
    p = _lcm(*(h.den for _, h in terms))
    f = add(
        *(
            mul(abs2_on_axis(mul(h.num, divmod_poly(p, h.den)[0])), poly(KN * KN) if weighted else cube_abs2)
            for weighted, h in terms
        )
    )
    return f, mul(abs2_on_axis(p), cube_abs2)


def exact_siso_loop(variant: int, c: dict, plant, ref, weight) -> ExactLoop:
    """The SISO loop of ESπ``variant`` (module docstring), exactly.

    Parameters
    ----------
    variant : int
        The ESπ variant 0..4.
    c : dict
        The exact controller (`exact_controller`).
    plant : tuple of Fraction
        (M, B, K, dK, dtheta, dq).
    ref : tuple of Fraction
        (K_V, ζ).
    weight : tuple of Fraction
        (K_N, ω_c).

    Returns
    -------
    ExactLoop
        χ, the objective and the band ratio, exactly.

    Raises
    ------
    Nothing.
    """
    M, B, K = plant[:3]  # the law (3.19) reads M, B, K: the dampers are the plant's
    Deta = c["Deta"]
    K1, K2, d2 = _table_3_3(variant, c)
    d_G, n_Gd, k = plant_terms(plant)
    G, G_d = RF.of(k, d_G), RF.of(n_Gd, d_G)
    K_y = K2 * RF.of(poly(1, Deta / K, B / K)) + RF.of(poly(0, Deta, 0, Deta * M / K))
    K_tau = RF.of(poly(0, Deta / K))
    one = RF.of(poly(1))
    L = K_y * G
    S_ = (one + L).inverse()
    T = L * S_
    N = (K_y * S_).scaled(-1)
    K_d = K_tau / K_y
    D = K_y * S_ * (K_d - G_d)
    Q = G_d * S_ + K_d * T  # q/τ_ext; Z = 1/(s Q)
    n_c = K_y * RF.of(d2)
    assert len(n_c.den) == 1  # K_y d2 is a polynomial: d2 is K_y's denominator
    chi = add(mul(d2, d_G), scale(1 / n_c.den[0], mul(k, n_c.num)))  # d2 d_G + k (K_y d2)
    q_num, q_den = _abs2(Q)
    # |Z/Z_V|² = |1/(s Q)|² · x/|refp|² = 1/(|Q|² |refp|²)
    band = (q_den, mul(q_num, reference_abs2(plant, ref)))
    return ExactLoop(chi, _weighted_sum([(1, N), (0, D)], weight), band)


# ---- MISO: the implementation's equations as a linear system over Q(s) ----

UNKNOWNS = ("q", "theta", "qm", "tauhat", "u")
INPUTS = ("nq", "ntheta", "tau")


def _filter(corner) -> RF:
    """ω s/(s + ω), or exactly s where the corner is None (an ideal derivative)."""
    return RF.of(S) if corner is None else RF.of(poly(0, corner), poly(corner, 1))


class _Form(dict):
    """A linear form: signal name -> rational-function coefficient."""

    def __add__(self, other):
        out = _Form(self)
        for k, v in other.items():
            out[k] = out[k] + v if k in out else v
        return out

    def times(self, f: RF):
        return _Form({k: v * f for k, v in self.items()})


def _const(a) -> RF:
    return RF.of(poly(a))


def _law(variant: int, c: dict, plant, V: RF, F: RF) -> _Form:
    """``u`` of the law (2.16)–(2.19) as a form in q_n, θ_n, q_m, τ̂ (signal names 'qn', 'thn', 'qm', 'tauhat')."""
    M, B, K = plant[:3]  # the controller's model: no dampers
    Kq, Km, Dq, m, Deta = c["Kq"], c["Km"], c["Dq"], c["m"], c["Deta"]
    series = variant in (1, 2)
    Km = 0 if variant == 0 else Km
    Kq_direct = 0 if series else Kq  # K_q' of the unified law
    Dq_direct = Dq if variant == 0 else 0  # D_q'
    mass = m if variant in (2, 4) else 0
    g0 = Km + (Kq if series else 0)  # g(0)
    s = RF.of(S)
    qdd = _Form(thn=_const(K / M), qn=_const(-K / M), tauhat=_const(1 / M))  # (3.14)
    qddd = _Form(thn=V.scaled(K / M), qn=V.scaled(-K / M), tauhat=F.scaled(1 / M))  # (3.15)
    u1 = _Form(qn=_const(-Kq_direct - Km) + V.scaled(-Dq_direct), qm=_const(Km))
    du1 = _Form(qn=V.scaled(-Kq_direct - Km), qm=s.scaled(Km)) + qdd.times(_const(-Dq_direct))
    if mass:
        qm_dd = _Form(qm=(s * s))
    elif variant == 0:
        qm_dd = _Form()
    else:  # the derivative of D_q q̇_m = K_m q_n - g(0) q_m
        qm_dd = _Form(qn=V.scaled(Km / Dq), qm=s.scaled(-g0 / Dq))
    ddu1 = qdd.times(_const(-Kq_direct - Km)) + qddd.times(_const(-Dq_direct)) + qm_dd.times(_const(Km))
    return u1 + _Form(thn=V.scaled(-Deta)) + du1.times(_const(Deta / K)) + ddu1.times(_const(B / K))


def _measured(form: _Form) -> _Form:
    """Substitute q_n = q + n_q and θ_n = θ + n_θ."""
    out = _Form()
    for k, v in form.items():
        targets = {"qn": ("q", "nq"), "thn": ("theta", "ntheta")}.get(k, (k,))
        out = out + _Form({t: v for t in targets})
    return out


def _miso_rows(variant: int, c: dict, plant, sensors: dict, joint=None, lag=None) -> list[_Form]:
    """The five equations ``Σ coeff · signal = 0`` (unknowns and inputs together).

    ``joint`` replaces the link and motor rows (the sampled loop's hold-equivalent joint);
    ``lag = (p, p̄)`` makes the law row ``p̄ u = p · law`` (a computational delay)."""
    M, B, K = plant[:3]
    Km = 0 if variant == 0 else c["Km"]
    series = variant in (1, 2)
    mass = c["m"] if variant in (2, 4) else 0
    g = poly(1) if variant == 0 else poly(Km + (c["Kq"] if series else 0), c["Dq"], mass)
    V = _filter(sensors.get("velocity_corner"))
    F = _filter(sensors.get("derivative_corner"))
    link_p, motor_p, k_p = (RF.of(x) for x in plant_matrix(plant))
    link = _Form(q=link_p, theta=k_p.scaled(-1), tau=_const(-1))  # M q'' + dq q' + k(q - θ) - τ = 0
    motor = _Form(theta=motor_p, q=k_p.scaled(-1), u=_const(-1))  # B θ'' + dθ θ' + k(θ - q) - u = 0
    virtual = _Form(qm=RF.of(g), qn=_const(-Km)) if variant else _Form(qm=_const(1))
    KO = sensors.get("observer_gain")
    if KO is None:
        torque = _Form(tauhat=_const(1), tau=_const(-1))
    else:  # (s + K_O) τ̂ - K_O (M s V q_n - K (θ_n - q_n)) = 0
        torque = _Form(
            tauhat=RF.of(poly(KO, 1)), qn=(RF.of(S) * V).scaled(-KO * M) + _const(-KO * K), thn=_const(KO * K)
        )
    if lag is None:
        law = _Form(u=_const(1)) + _law(variant, c, plant, V, F).times(_const(-1))
    else:
        law = _Form(u=RF.of(lag[1])) + _law(variant, c, plant, V, F).times(RF.of(scale(-1, lag[0])))
    if joint is not None:
        link, motor = joint
    return [_measured(r) for r in (link, motor, virtual, torque, law)]


def _cleared(row: _Form) -> dict[str, Poly]:
    """A row times the lcm of its denominators: polynomial coefficients."""
    lcm = _lcm(*(v.den for v in row.values()))
    out = {}
    for k, v in row.items():
        q, r = divmod_poly(mul(v.num, lcm), v.den)
        assert not r
        out[k] = q
    return out


def determinant(matrix: list[list[Poly]]) -> Poly:
    """Determinant of a square polynomial matrix by expansion along columns, with the minors of
    each row subset computed once (2^n of them) and zero entries skipped."""
    n = len(matrix)
    memo: dict[tuple[int, ...], Poly] = {(): (Fraction(1),)}

    def minor(rows: tuple[int, ...]) -> Poly:
        # rows: the rows still free; the column is n - len(rows)
        if rows in memo:
            return memo[rows]
        col = n - len(rows)
        terms = []
        for i, r in enumerate(rows):
            entry = matrix[r][col]
            if entry:
                sub_det = minor(rows[:i] + rows[i + 1 :])
                terms.append(scale((-1) ** i, mul(entry, sub_det)))
        memo[rows] = add(*terms) if terms else ()
        return memo[rows]

    return minor(tuple(range(n)))


def exact_miso_loop(variant: int, c: dict, plant, ref, weight, sensors: dict) -> ExactLoop:
    """The MISO loop of ESπ``variant`` with ``sensors`` (keys observer_gain, derivative_corner,
    velocity_corner; None for a torque sensor or an ideal derivative), exactly.

    Parameters
    ----------
    variant : int
        The ESπ variant 0..4.
    c : dict
        The exact controller (`exact_controller`).
    plant : tuple of Fraction
        (M, B, K, dK, dtheta, dq).
    ref : tuple of Fraction
        (K_V, ζ).
    weight : tuple of Fraction
        (K_N, ω_c).
    sensors : dict
        As above (exact values or None).

    Returns
    -------
    ExactLoop
        χ, the MISO objective and the band ratio, exactly.

    Raises
    ------
    Nothing.
    """
    chi, cramer = solve_rows(_miso_rows(variant, c, plant, sensors))
    u_nq, u_nth, u_tau, q_tau = cramer("u", "nq"), cramer("u", "ntheta"), cramer("u", "tau"), cramer("q", "tau")
    objective = _weighted_sum([(1, u_nq), (1, u_nth), (0, u_tau)], weight)
    q_num, q_den = _abs2(q_tau)
    band = (q_den, mul(q_num, reference_abs2(plant, ref)))
    return ExactLoop(chi, objective, band)


def solve_rows(forms: list[_Form]):
    """χ (the determinant of the cleared 5×5 system in `UNKNOWNS`) and ``cramer(unknown, input)``,
    the closed-loop function from an input of `INPUTS` to an unknown, by Cramer's rule."""
    rows = [_cleared(r) for r in forms]
    A = [[row.get(x, ()) for x in UNKNOWNS] for row in rows]
    E = [[scale(-1, row.get(w, ())) for w in INPUTS] for row in rows]  # A x = E w
    chi = determinant(A)

    def cramer(unknown: str, inp: str) -> RF:
        i, j = UNKNOWNS.index(unknown), INPUTS.index(inp)
        replaced = [[E[r][j] if k == i else A[r][k] for k in range(5)] for r in range(5)]
        return RF.of(determinant(replaced), chi)

    return chi, cramer
