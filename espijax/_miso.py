"""The implementation-faithful MISO loop: q and θ measured separately (Sections 3.4, 5).

The SISO model (3.19) feeds every derivative of q from the one signal q; the
implementation of Section 3.4 measures q and θ, differentiates them once
numerically, and takes q̈ and the jerk from the link equation fed by an
external-torque estimate τ̂:

    q̈ ≈ (K(θ_n - q_n) + τ̂) / M                       (3.14)
    q⃛ ≈ (K(sθ_n - sq_n) + F(s) τ̂) / M                (3.15), F = ω_f s/(s + ω_f) or s

with q_n = q + n_q, θ_n = θ + n_θ. τ̂ comes from a torque sensor (τ̂ = τ_ext) or a
first-order momentum observer of gain K_O (De Luca et al.),

    (s + K_O) τ̂ = K_O (M s² q_n - K(θ_n - q_n)),

which is K_O/(s + K_O) τ_ext for exact signals. The controller is (2.16)-(2.19):

    u = ū1 + ū2 + (B/K) ü1,   ū2 = -D_η (sθ_n - ū̇1/K),

with ū1 = -K_q q_n - D_q sq_n (ESπ0), -K_m(q_n - q_m) (ESπ1/2) or
-K_q q_n - K_m(q_n - q_m) (ESπ3/4), the virtual coordinate q_m driven by q_n
through (3.8) or its ESπ1/3/4 analogue, and every q̈ (q⃛ for ESπ0) in ū̇1, ü1
replaced by the model above. The closed loop (plant 2.12, 2.13 + controller +
observer) is solved as a 5×5 complex linear system per frequency in the unknowns
(q, θ, q_m, τ̂, u) for the inputs (n_q, n_θ, τ_ext). With exact signals
(n = 0), τ̂ = τ_ext and F = s, (3.14) and (3.15) are exact and the loop is the
SISO loop: u/τ_ext = D and τ_ext/(s q) = Z (tested).

Plain numpy: frequency responses on a grid, not yet polynomials, so no exact H∞ here.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ._model import Controller, Plant


class Sensors(NamedTuple):
    """τ̂ source and filters: ``observer_gain`` K_O [1/s] (None: a torque sensor, τ̂ = τ_ext);
    ``derivative_corner`` ω_f [rad/s] of the τ̇̂ filter (None: an ideal derivative)."""

    observer_gain: float | None = None
    derivative_corner: float | None = None


def miso_responses(
    variant: int, c: Controller, plant: Plant, omega: np.ndarray, sensors: Sensors = Sensors()
) -> dict[str, np.ndarray]:
    """Closed-loop responses at s = jω (ω (n,) rad/s), each complex (n,).

    Keys: ``u_nq`` (u/n_q), ``u_ntheta`` (u/n_θ), ``u_tau`` (u/τ_ext, the MISO D),
    ``Z`` (τ_ext/(s q), the link impedance).
    """
    M, B, K = (float(x) for x in plant)
    Kq, Km, Dq, Deta, m = (float(x) for x in c)
    v = int(variant)
    s = 1j * np.asarray(omega, dtype=float)
    n = s.size
    one = np.ones(n, complex)
    # every signal is a linear form in x = (q, θ, q_m, τ̂, u) and w = (n_q, n_θ, τ_ext): (coeff_x, coeff_w)

    def form(x=(0, 0, 0, 0, 0), w=(0, 0, 0)):
        return np.stack([np.broadcast_to(np.asarray(a, complex), (n,)) for a in x], -1), np.stack(
            [np.broadcast_to(np.asarray(a, complex), (n,)) for a in w], -1
        )

    def lin(*terms):  # Σ coefficient · form
        X = sum(np.asarray(k)[..., None] * f[0] for k, f in terms)
        W = sum(np.asarray(k)[..., None] * f[1] for k, f in terms)
        return X, W

    q_n = form(x=(one, 0, 0, 0, 0), w=(one, 0, 0))
    th_n = form(x=(0, one, 0, 0, 0), w=(0, one, 0))
    q_m = form(x=(0, 0, one, 0, 0))
    tau_hat = form(x=(0, 0, 0, one, 0))
    u = form(x=(0, 0, 0, 0, one))
    F = s if sensors.derivative_corner is None else sensors.derivative_corner * s / (s + sensors.derivative_corner)
    qdd = lin((K / M, th_n), (-K / M, q_n), (1.0 / M, tau_hat))  # (3.14)
    qddd = lin((K * s / M, th_n), (-K * s / M, q_n), (F / M, tau_hat))  # (3.15)

    if v == 0:
        u1 = lin((-Kq - Dq * s, q_n))
        du1 = lin((-Kq * s, q_n), (-Dq, qdd))
        ddu1 = lin((-Kq, qdd), (-Dq, qddd))
        qm_row = lin((1.0, q_m))  # no virtual coordinate: q_m = 0
    elif v in (1, 2):
        mass = m if v == 2 else 0.0
        u1 = lin((-Km, q_n), (Km, q_m))
        du1 = lin((-Km * s, q_n), (Km * s, q_m))
        ddu1 = lin((-Km, qdd), (Km * s**2, q_m))
        qm_row = lin((mass * s**2 + Dq * s + Km + Kq, q_m), (-Km, q_n))  # (3.8)
    else:
        mass = m if v == 4 else 0.0
        u1 = lin((-Kq - Km, q_n), (Km, q_m))
        du1 = lin((-(Kq + Km) * s, q_n), (Km * s, q_m))
        ddu1 = lin((-(Kq + Km), qdd), (Km * s**2, q_m))
        qm_row = lin((mass * s**2 + Dq * s + Km, q_m), (-Km, q_n))
    u2 = lin((-Deta * s, th_n), (Deta / K, du1))
    law = lin((1.0, u), (-1.0, u1), (-1.0, u2), (-B / K, ddu1))  # u - ū1 - ū2 - (B/K) ü1 = 0

    q = form(x=(one, 0, 0, 0, 0))
    th = form(x=(0, one, 0, 0, 0))
    tau = form(w=(0, 0, one))
    link = lin((M * s**2 + K, q), (-K, th), (-1.0, tau))  # (2.12)
    motor = lin((B * s**2 + K, th), (-K, q), (-1.0, u))  # (2.13)
    if sensors.observer_gain is None:
        observer = lin((1.0, tau_hat), (-1.0, tau))
    else:
        KO = sensors.observer_gain
        observer = lin((s + KO, tau_hat), (-KO * M * s**2 - KO * K, q_n), (KO * K, th_n))
    rows = [link, motor, qm_row, observer, law]
    A = np.stack([r[0] for r in rows], axis=1)  # (n, 5, 5)
    Bw = -np.stack([r[1] for r in rows], axis=1)  # (n, 5, 3): A x = -W w
    X = np.linalg.solve(A, Bw)  # (n, 5, 3): response of each unknown to each input
    return {
        "u_nq": X[:, 4, 0],
        "u_ntheta": X[:, 4, 1],
        "u_tau": X[:, 4, 2],
        "Z": 1.0 / (s * X[:, 0, 2]),
    }
