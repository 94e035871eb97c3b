"""Independent 50-digit references, written from the thesis's equations only.

Nothing here imports espijax's model code: the controller terms are Table 3.3
verbatim, the closed loop is eqs. (2.2)-(2.5), (3.19)-(3.25) composed as
transfer functions (no polynomial algebra), and the mechanical substitution
models (Section 3.3, appendix) are solved as linear systems at each s.
"""

from __future__ import annotations

import functools

import mpmath as mp
import numpy as np

mp.mp.dps = 50

PLANT = {"M": 1.0, "B": 0.598, "K": 374.0}


def mpf(x):
    return mp.mpf(float(x)) if not isinstance(x, mp.mpf) else x


def k_terms(variant, p, s, num=mpf):
    """Table 3.3: (K1, K2)."""
    Kq, Km, Dq, m = (num(p[k]) for k in ("Kq", "Km", "Dq", "m"))
    if variant == 0:
        return Kq, Dq * s + Kq
    if variant == 1:
        d = Dq * s + Km + Kq
        return Km * Kq / d, (Dq * Km * s + Km * Kq) / d
    if variant == 2:
        d = m * s**2 + Dq * s + Km + Kq
        return Km * Kq / d, (Km * m * s**2 + Dq * Km * s + Km * Kq) / d
    if variant == 3:
        return Kq, ((Dq * Km + Dq * Kq) * s + Km * Kq) / (Dq * s + Km)
    if variant == 4:
        return Kq, ((Km * m + Kq * m) * s**2 + (Dq * Km + Dq * Kq) * s + Km * Kq) / (m * s**2 + Dq * s + Km)
    raise ValueError(variant)


def three_dof(variant, p, s, plant=PLANT, num=mpf):
    """Closed loop of the 3-DoF controller at complex s (eqs. 3.19-3.25, 2.2-2.5).

    ``plant`` may hold the dampers dK, dtheta, dq (absent: 0); they enter G and G_d only, the
    law (3.19) reads M, B, K. ``num=float`` with a numpy array ``s`` evaluates the same formulas
    in float64 on every point at once (`peak` locates its candidate maxima so).
    """
    M, B, K = (num(plant[k]) for k in ("M", "B", "K"))
    dK, dth, dq = (num(plant.get(k, 0.0)) for k in ("dK", "dtheta", "dq"))
    Deta = num(p["Deta"])
    K1, K2 = k_terms(variant, p, s, num)
    Kv = B * K1 * s**2 / K + Deta * K1 * s / K + K1
    Ky = Deta * M * s**3 / K + B * K2 * s**2 / K + (Deta * K + Deta * K2) * s / K + K2
    Kt = Deta * s / K
    # the plant (2.12), (2.13) with its dampers: [[M s² + dq s + k, -k], [-k, B s² + dθ s + k]] (q, θ) = (τ, u)
    k = K + dK * s
    dG = (M * s**2 + dq * s + k) * (B * s**2 + dth * s + k) - k**2
    G = k / dG
    Gd = (B * s**2 + dth * s + k) / dG
    L = Ky * G
    S = 1 / (1 + L)
    T = L * S
    Kr = Kv / Ky
    Kd = Kt / Ky
    return {
        "S": S,
        "T": T,
        "N": -Ky * S,
        "D": Ky * S * (Kd - Gd),
        "R": Kr * T,
        "Z": 1 / (Gd * S * s + Kd * T * s),
        "L": L,
        "G": G,
        "Gd": Gd,
    }


def _mechanical_solve(variant, p, s, plant):
    """Solver (q_d, τ_ext) -> (q, η[, q_m]) of equations (3.6)-(3.8) and their ESπ0/1/3/4 analogues."""
    M, B, K = (mpf(plant[k]) for k in ("M", "B", "K"))
    Kq, Km, Dq, Deta, m = (mpf(p[k]) for k in ("Kq", "Km", "Dq", "Deta", "m"))
    motor = [-K, B * s**2 + Deta * s + K]  # B s² η = -K(η - q) - D_η s η

    def solve(qd, tau):
        if variant == 0:
            A = mp.matrix([[M * s**2 + K + Kq + Dq * s, -K], motor])
            b = mp.matrix([Kq * qd + tau, 0])
            return mp.lu_solve(A, b)
        mass = m * s**2 if variant in (2, 4) else 0
        if variant in (1, 2):  # link: -Km(q - qm); virtual: mass qm = Km(q-qm) - Kq(qm-qd) - Dq s qm
            link = [M * s**2 + K + Km, -K, -Km]
            virt = [-Km, 0, mass + Km + Kq + Dq * s]
            b = mp.matrix([tau, 0, Kq * qd])
        else:  # ESπ3/4: link: -Kq(q-qd) - Km(q-qm); virtual: mass qm = Km(q-qm) - Dq s qm
            link = [M * s**2 + K + Kq + Km, -K, -Km]
            virt = [-Km, 0, mass + Km + Dq * s]
            b = mp.matrix([tau + Kq * qd, 0, 0])
        A = mp.matrix([link, motor + [0], virt])
        return mp.lu_solve(A, b)

    return solve


def mechanical(variant, p, s, plant=PLANT):
    """R_Mech = q/q_d and Z_Mech = τ_ext/(s q) of the mechanical substitution model."""
    solve = _mechanical_solve(variant, p, s, plant)
    return {"R": solve(1, 0)[0], "Z": 1 / (s * solve(0, 1)[0])}


def mechanical_states(variant, p, s, plant=PLANT):
    """(q, η[, q_m]) of the mechanical substitution model for τ_ext = 1, q_d = 0."""
    return list(_mechanical_solve(variant, p, s, plant)(0, 1))


def objective_gain(variant, p, omega, KN=150.0, wc=100.0, plant=PLANT):
    """σ̄([w_N N, D]) at s = jω."""
    s = mp.mpc(0, mpf(omega))
    cl = three_dof(variant, p, s, plant)
    wN = mpf(KN) / (s + mpf(wc)) ** 3
    return mp.sqrt(abs(wN * cl["N"]) ** 2 + abs(cl["D"]) ** 2)


def objective_gain_float64(variant, p, omega, KN=150.0, wc=100.0, plant=PLANT):
    """`objective_gain` on an array of ω in float64 (the same formulas): to locate peaks only."""
    s = 1j * np.asarray(omega, dtype=float)
    cl = three_dof(variant, p, s, plant, num=float)
    wN = KN / (s + wc) ** 3
    return np.sqrt(np.abs(wN * cl["N"]) ** 2 + np.abs(cl["D"]) ** 2)


def peak(func, lo=1e-2, hi=1e6, n=2000, top=3, at_infinity=True, locate=None):
    """Max of a scalar gain function over [lo, hi] (and ω → ∞), to ~40 digits.

    Dense log grid, then Brent's refinement (golden section with parabolic steps) in log ω around
    the best local maxima, to 1e-25 in log ω (the flatness of a maximum in 50 digits);
    ω → ∞ is the value at 1e40 rad/s (the gain tends to a constant with
    O(1/ω) corrections). Returns (value, frequency). ``locate``, the same gain in
    float64 on an array of ω, ranks the grid's points instead of ``func``: it only
    picks where to refine; every value returned is ``func``'s, in 50 digits.
    """
    ws = [mp.mpf(lo) * (mp.mpf(hi) / lo) ** (mp.mpf(k) / (n - 1)) for k in range(n)]
    vals = [func(w) for w in ws] if locate is None else list(locate(np.array([float(w) for w in ws])))
    local = [k for k in range(1, n - 1) if vals[k] >= vals[k - 1] and vals[k] >= vals[k + 1]]
    local = sorted(local, key=lambda k: -vals[k])[:top]
    k_max = max(range(n), key=lambda k: vals[k])
    best = (func(ws[k_max]) if locate is not None else vals[k_max], ws[k_max])
    for k in local:
        u, v = _brent_max(lambda u: func(mp.exp(u)), mp.log(ws[k - 1]), mp.log(ws[k + 1]))
        if v > best[0]:
            best = (v, mp.exp(u))
    if at_infinity:
        v_inf = func(mp.mpf(10) ** 40)
        if v_inf >= best[0]:
            best = (v_inf, mp.inf)
    return best


def _brent_max(f, a, b, tol=mp.mpf(10) ** -25, max_evaluations=300):
    """``(u, f(u))`` at the maximum of f on [a, b] by Brent's method (Brent 1973, "Algorithms for
    Minimization without Derivatives", ch. 5): golden-section steps, parabolic ones where they fall
    inside the bracket and shrink it; the bracket ends once ``|u - mid| <= 2 tol (1 + |u|) - half``."""
    golden = (3 - mp.sqrt(5)) / 2
    x = w = v = a + golden * (b - a)
    fx = fw = fv = -f(x)
    d = e = mp.mpf(0)
    for _ in range(max_evaluations):
        mid = (a + b) / 2
        tol1 = tol * (1 + abs(x))
        if abs(x - mid) <= 2 * tol1 - (b - a) / 2:
            break
        parabolic = False
        if abs(e) > tol1:  # a parabola through x, w, v
            r = (x - w) * (fx - fv)
            q = (x - v) * (fx - fw)
            p = (x - v) * q - (x - w) * r
            q = 2 * (q - r)
            p = -p if q > 0 else p
            q = abs(q)
            e_before, e = e, d
            if abs(p) < abs(q * e_before / 2) and q * (a - x) < p < q * (b - x):
                d, parabolic = p / q, True
                if (x + d) - a < 2 * tol1 or b - (x + d) < 2 * tol1:
                    d = tol1 if mid >= x else -tol1
        if not parabolic:
            e = (a - x) if x >= mid else (b - x)
            d = golden * e
        u = x + (d if abs(d) >= tol1 else (tol1 if d >= 0 else -tol1))
        fu = -f(u)
        if fu <= fx:
            a, b = (x, b) if u >= x else (a, x)
            v, w, x, fv, fw, fx = w, x, u, fw, fx, fu
        else:
            a, b = (u, b) if u < x else (a, u)
            if fu <= fw or w == x:
                v, w, fv, fw = w, u, fw, fu
            elif fu <= fv or v in (x, w):
                v, fv = u, fu
    return x, -fx


@functools.cache
def _objective_peak(variant, items, n):
    p = dict(items)
    return peak(lambda w: objective_gain(variant, p, w), n=n, locate=lambda w: objective_gain_float64(variant, p, w))


def objective_peak(variant, params, n=600):
    """`peak` of `objective_gain` (‖[w_N N, D]‖∞ to ~40 digits, and where), computed once per case
    in a test session (the peak-search and the proof tests share it)."""
    return _objective_peak(variant, tuple(sorted(params.items())), n)


def miso_linear_solve(variant, p, omega, plant=PLANT, observer_gain=None, derivative_corner=None, velocity_corner=None):
    """The MISO loop of Section 3.4 solved as a 5×5 linear system at each s = jω, in 50 digits.

    Written from (2.12), (2.13), (2.16)-(2.19), (3.8), (3.14), (3.15) directly, one
    variant at a time, with the filters as rational factors (no polynomial
    clearing, no elimination): unknowns x = (q, θ, q_m, τ̂, u), inputs
    w = (n_q, n_θ, τ_ext). Returns complex lists u/n_q, u/n_θ, u/τ_ext, τ_ext/(s q), det A.
    """
    M, B, K = (mpf(plant[k]) for k in ("M", "B", "K"))
    dK, dth, dq = (mpf(plant.get(k, 0.0)) for k in ("dK", "dtheta", "dq"))
    Kq, Km, Dq, Deta, m = (mpf(p[k]) for k in ("Kq", "Km", "Dq", "Deta", "m"))
    out = {k: [] for k in ("u_nq", "u_ntheta", "u_tau", "Z", "det")}
    for w in omega:
        s = mp.mpc(0, mpf(w))

        def form(x=(0, 0, 0, 0, 0), nw=(0, 0, 0)):
            return [mp.mpc(a) for a in x], [mp.mpc(a) for a in nw]

        def lin(*terms):  # Σ coefficient · form
            X = [sum(k * f[0][i] for k, f in terms) for i in range(5)]
            W = [sum(k * f[1][i] for k, f in terms) for i in range(3)]
            return X, W

        def deriv(corner, s=s):
            return s if corner is None else mpf(corner) * s / (s + mpf(corner))

        V, F = deriv(velocity_corner), deriv(derivative_corner)
        q_n = form(x=(1, 0, 0, 0, 0), nw=(1, 0, 0))
        th_n = form(x=(0, 1, 0, 0, 0), nw=(0, 1, 0))
        q_m = form(x=(0, 0, 1, 0, 0))
        tau_hat = form(x=(0, 0, 0, 1, 0))
        u = form(x=(0, 0, 0, 0, 1))
        qdd = lin((K / M, th_n), (-K / M, q_n), (1 / M, tau_hat))  # (3.14)
        qddd = lin((K * V / M, th_n), (-K * V / M, q_n), (F / M, tau_hat))  # (3.15)
        if variant == 0:
            u1 = lin((-Kq - Dq * V, q_n))
            du1 = lin((-Kq * V, q_n), (-Dq, qdd))
            ddu1 = lin((-Kq, qdd), (-Dq, qddd))
            qm_row = lin((1, q_m))  # no virtual coordinate: q_m = 0
        elif variant in (1, 2):
            mass = m if variant == 2 else 0
            stiff = Km + Kq
            u1 = lin((-Km, q_n), (Km, q_m))
            du1 = lin((-Km * V, q_n), (Km * s, q_m))
            qm_row = lin((mass * s**2 + Dq * s + stiff, q_m), (-Km, q_n))  # (3.8)
        else:
            mass = m if variant == 4 else 0
            stiff = Km
            u1 = lin((-Kq - Km, q_n), (Km, q_m))
            du1 = lin((-(Kq + Km) * V, q_n), (Km * s, q_m))
            qm_row = lin((mass * s**2 + Dq * s + stiff, q_m), (-Km, q_n))
        if variant != 0:
            # q̈_m: s² q_m with a virtual mass; without one the time derivative of
            # D_q q̇_m + stiff q_m = K_m q_n, whose q̇_n is the filtered V q_n
            qm_dd = lin((s**2, q_m)) if variant in (2, 4) else lin((Km * V / Dq, q_n), (-stiff * s / Dq, q_m))
            ddu1 = lin((-(Km if variant in (1, 2) else Kq + Km), qdd), (Km, qm_dd))
        u2 = lin((-Deta * V, th_n), (Deta / K, du1))
        law = lin((1, u), (-1, u1), (-1, u2), (-B / K, ddu1))  # u - ū1 - ū2 - (B/K) ü1 = 0
        q = form(x=(1, 0, 0, 0, 0))
        th = form(x=(0, 1, 0, 0, 0))
        tau = form(nw=(0, 0, 1))
        k = K + dK * s  # the spring and its damper; dq, dθ: viscous friction of link and motor
        link = lin((M * s**2 + dq * s + k, q), (-k, th), (-1, tau))  # (2.12)
        motor = lin((B * s**2 + dth * s + k, th), (-k, q), (-1, u))  # (2.13)
        if observer_gain is None:
            observer = lin((1, tau_hat), (-1, tau))
        else:
            KO = mpf(observer_gain)  # momentum observer: (s + K_O) τ̂ = K_O (M s q̇_n - K(θ_n - q_n))
            observer = lin((s + KO, tau_hat), (-KO * M * s * V - KO * K, q_n), (KO * K, th_n))
        rows = [link, motor, qm_row, observer, law]
        x, det = _solve_columns(mp.matrix([r[0] for r in rows]), [[-r[1][j] for r in rows] for j in range(3)])
        for j, key in enumerate(("u_nq", "u_ntheta", "u_tau")):  # A x = -W w, one column per input
            out[key].append(complex(x[j][4]))
        out["Z"].append(complex(1 / (s * x[2][0])))
        out["det"].append(complex(det))
    return out


def _solve_columns(A, columns):
    """``(solutions, det A)`` from one LU factorisation of A (partial pivoting), 20 guard digits:
    ``det A = ±Π U_ii``, the sign that of the row permutation."""
    with mp.extradps(20):
        lu, perm = mp.mp.LU_decomp(A)  # a copy: A itself is kept
        solutions = [mp.mp.U_solve(lu, mp.mp.L_solve(lu, mp.matrix(b), perm)) for b in columns]
        det = mp.fprod(lu[i, i] for i in range(A.rows)) * (-1) ** sum(i != k for i, k in enumerate(perm))
    return solutions, det
