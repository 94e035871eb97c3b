"""A plain-numpy baseline of the thesis objective, for the benchmarks only.

Written from Table 3.3 and eqs. (3.19)-(3.25) with numpy's descending-power
polynomial helpers (np.polymul, np.polyval): the "straightforward" way a user
would code the objective before espijax. Not used by the library or its tests.
"""

from __future__ import annotations

import numpy as np

M, B, K = 1.0, 0.598, 374.0
KV, ZETA_V = 200.0, 0.7
KN, WC = 150.0, 100.0
DETA = 0.3 * 2 * np.sqrt(K * B)
THESIS_GRID = np.concatenate([np.arange(1, 101) * 0.1, np.arange(11.0, 1001.0)])


def physical(variant: int, theta: np.ndarray) -> tuple[float, float, float, float]:
    """(Kq, Km, Dq, m) from the thesis parameters (3.26)-(3.31)."""
    if variant in (1, 2):
        X = theta[0]
        Kq, Km = KV * (X + 1) / X, KV * (X + 1)
    else:
        Kq, Km = KV, theta[0]
    m = theta[1] * M if variant in (2, 4) else 0.0
    return Kq, Km, 0.7 * 2 * np.sqrt(Kq * M), m


def polys(variant: int, theta: np.ndarray):
    """Descending coefficients: (P, N_num, D_num, Z_over_ZV num, den)."""
    Kq, Km, Dq, m = physical(variant, theta)
    n2, d2 = {
        1: ([Km * Dq, Km * Kq], [Dq, Km + Kq]),
        2: ([Km * m, Km * Dq, Km * Kq], [m, Dq, Km + Kq]),
        3: ([(Km + Kq) * Dq, Km * Kq], [Dq, Km]),
        4: ([(Km + Kq) * m, (Km + Kq) * Dq, Km * Kq], [m, Dq, Km]),
    }[variant]
    dG = np.array([B * M, 0.0, (B + M) * K, 0.0, 0.0])
    motor = np.array([B, DETA, K])
    nKy = np.polyadd(DETA * np.polymul([M, 0.0, K, 0.0], d2), np.polymul(motor, n2))
    P = K * np.polyadd(np.polymul(dG, d2), nKy)
    N = -np.polymul(nKy, dG)
    D = np.polyadd(-(K**2) * DETA * np.polymul([1.0, 0.0], d2), -np.polymul(np.polymul([B, 0.0, K], motor), n2))
    Dv = 2 * ZETA_V * np.sqrt(KV * M)
    zden = K * np.polymul(np.polymul(d2, motor), [M, Dv, KV])
    return P, N, D, P, zden


def objective_dense(variant: int, theta: np.ndarray, omega: np.ndarray) -> float:
    """max over omega of σ̄([w_N N, D]) plus the ω → ∞ limit, by np.polyval."""
    P, N, D, _, _ = polys(variant, theta)
    s = 1j * omega
    wN = KN / (s + WC) ** 3
    g = np.sqrt(
        np.abs(wN * np.polyval(N, s) / np.polyval(P, s)) ** 2 + np.abs(np.polyval(D, s) / np.polyval(P, s)) ** 2
    )
    lim_N = KN * abs(N[0]) / abs(P[0]) if len(N) - 1 == len(P) - 1 + 3 else 0.0
    D = np.trim_zeros(D, "f")
    lim_D = abs(D[0] / P[0]) if len(D) == len(P) else (np.inf if len(D) > len(P) else 0.0)
    return float(max(g.max(), np.hypot(lim_N, lim_D)))


def margin_grid(variant: int, theta: np.ndarray, band: float = 6.0) -> float:
    """max |20 log10 |Z/Z_V|| - band on the thesis grid."""
    _, _, _, num, den = polys(variant, theta)
    s = 1j * THESIS_GRID
    r = 20 * np.log10(np.abs(np.polyval(num, s) / np.polyval(den, s)))
    return float(np.max(np.abs(r)) - band)
