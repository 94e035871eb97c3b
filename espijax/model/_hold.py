"""Hold equivalents in the delta form: the joint's, and the controller's zero-order-hold equivalent.

With ``δ = (z - 1)/T`` a zero-order-hold discretisation ``Φ = e^{AT}``, ``Γ = ∫_0^T e^{At} dt B`` is
``Φ = I + TΨ``, ``Γ = TΓ̂``, ``Ψ = A φ1(AT)``, ``Γ̂ = φ1(AT) B``, ``φ1(X) = Σ X^k/(k+1)!`` (one matrix
exponential of ``[[AT, I], [0, 0]]``), and ``C(zI - Φ)^{-1}Γ = C(δI - Ψ)^{-1}Γ̂``: its monic
denominator and numerators come from Faddeev–LeVerrier, and ``δ = w/(1 - wT/2)`` maps a polynomial of
degree ≤ m in δ to ``p_w(w) = Σ_k p_k w^k (1 - wT/2)^{m-k}`` in ``w = (2/T)(z - 1)/(z + 1)``. As T → 0,
Ψ → A and Γ̂ → B: nothing cancels at high rates.

The controller's zero-order-hold (step-invariant) equivalent ``K_d(z) = (1 - z^{-1}) Z{K(s)/s}``: its
inputs (q_n, θ_n, τ_meas) held over a sample, the law ``u = (r_q q_n + r_θ θ_n + c τ)/d`` (proper, of
degree n ≤ `LAW_DEGREE`) is realised in the observable canonical form in the scaled variable ``s̃ = sT``
(coefficients ``d_k T^{n-k}/d_n``, so the companion's entries are of the size of the poles times T,
whatever the rate), padded to `LAW_DEGREE` by the factor ``(1 + s̃)^{LAW_DEGREE - n}`` in numerators and
denominator (the same transfer function: one stable mode at z = e^{-1} that no input reaches, a
closed-loop root there, so that one compiled program serves every variant's degree), discretised at
period 1 in ``ζ = z - 1 = Tδ``, and mapped to w. The result is scaled by ``d_n T^{-n}`` so that it tends
to the continuous law's polynomials evaluated at w as T → 0.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import jax.scipy.linalg

from . import _poly as poly
from ._miso import _switches
from ._types import Plant

Array = jax.Array

#: the highest degree of the implemented law's denominator (filters, observer, q_m)
LAW_DEGREE = 6


def phi1(X: Array) -> Array:
    """``φ1(X) = Σ_k X^k/(k+1)!`` of a square X (one matrix exponential of ``[[X, I], [0, 0]]``)."""
    n = X.shape[0]
    block = jnp.zeros((2 * n, 2 * n), X.dtype).at[:n, :n].set(X).at[:n, n:].set(jnp.eye(n, dtype=X.dtype))
    return jax.scipy.linalg.expm(block)[:n, n:]


def plant_state_space(plant: Plant) -> tuple[Array, Array]:
    """Continuous ``(A, B)`` of the joint with its dampers, state (q, q̇, θ, θ̇), inputs (u, τ_ext)."""
    M, B, K, dK, dth, dq = (jnp.asarray(x, dtype=jnp.float64) for x in plant)
    z, one = jnp.zeros_like(K), jnp.ones_like(K)
    A = jnp.stack(
        [
            jnp.stack([z, one, z, z]),
            jnp.stack([-K / M, -(dK + dq) / M, K / M, dK / M]),
            jnp.stack([z, z, z, one]),
            jnp.stack([K / B, dK / B, -K / B, -(dK + dth) / B]),
        ]
    )
    Bm = jnp.stack([jnp.stack([z, z]), jnp.stack([z, one / M]), jnp.stack([z, z]), jnp.stack([one / B, z])])
    return A, Bm


def hold_delta(plant: Plant, period) -> tuple[Array, Array]:
    """The hold equivalent in the delta form: ``(Ψ, Γ̂)`` with ``Φ = I + TΨ``, ``Γ = TΓ̂`` (module docstring)."""
    A, Bm = plant_state_space(plant)
    p1 = phi1(A * jnp.asarray(period, dtype=jnp.float64))
    return A @ p1, p1 @ Bm


def faddeev(A: Array) -> tuple[Array, Array]:
    """``det(δI - A)`` (ascending, monic, (n+1,)) and ``adj(δI - A)`` as (n, n, n) coefficients (ascending in δ)."""
    n = A.shape[0]
    Mk = jnp.eye(n)
    c = [jnp.ones(())]  # descending: c_n = 1
    mats = []
    for k in range(1, n + 1):
        if k > 1:
            Mk = A @ Mk + c[-1] * jnp.eye(n)
        mats.append(Mk)  # coefficient of δ^(n-k)
        c.append(-jnp.trace(A @ Mk) / k)
    return jnp.stack(c[::-1]), jnp.stack(mats[::-1], axis=-1)


def hold_plant(plant: Plant, period, delay=0.0) -> tuple[Array, Array, Array]:
    """``(a, N, Δ)`` of the hold-equivalent joint in δ: a (5,) monic, N (2, 2, 5) with rows (q, θ) and
    columns (u, τ_ext), Δ (4,) = (N_qu N_θτ - N_qτ N_θu)/a (module docstring).

    A fractional ``delay`` D (samples) moves the torque's column: with ``c = ⌈D⌉`` and ``τ = (1 - c + D)T``
    (0 < τ ≤ T) the command of c samples ago acts over the first τ of a sample and the next one over the
    rest, ``x_{k+1} = Φ x_k + Γ1 u_{k-c} + Γ0 u_{k-c+1}``, ``Γ0 = ∫_0^{T-τ} e^{As} ds B``, ``Γ1 =
    e^{A(T-τ)} ∫_0^τ e^{As} ds B`` (the modified z-transform of the held plant): ``N_u`` is
    ``C adj(δI - Ψ) (Γ̂0 + Γ̂1 + Tδ Γ̂0)`` (hats: over T), the factor z^{-c} the caller's. A whole D is
    τ = T: Γ0 = 0 and Γ1 = Γ exactly."""
    A, Bm = plant_state_space(plant)
    T = jnp.asarray(period, dtype=jnp.float64)
    D = jnp.asarray(delay, dtype=jnp.float64)
    tau = (1.0 - jnp.ceil(D) + D) * T
    psi, gam = hold_delta(plant, T)
    late = T - tau  # the part of the sample the newer command acts over
    p_late, p_tau = phi1(A * late), phi1(A * tau)
    g0 = late / T * (p_late @ Bm[:, :1])  # Γ0 / T
    g1 = (jnp.eye(4) + late * A @ p_late) @ (tau / T * (p_tau @ Bm[:, :1]))  # Γ1 / T
    a, adj = faddeev(psi)
    rows = jnp.stack([adj[0], adj[2]])  # C selects q and θ
    N_tau = poly.pad(jnp.einsum("ijk,j->ik", rows, gam[:, 1]), 5)
    N_u = poly.pad(jnp.einsum("ijk,j->ik", rows, (g0 + g1)[:, 0]), 5)
    N_u = N_u + T * poly.pad(poly.mul(jnp.einsum("ijk,j->ik", rows, g0[:, 0]), poly.stack(0.0, 1.0)), 5)
    N = jnp.stack([N_u, N_tau], axis=1)  # (2, 2, 5): δ^4 at most
    minor = poly.mul(N[0, 0], N[1, 1]) - poly.mul(N[0, 1], N[1, 0])  # (9,), degree <= 7
    return a, N, _divide_monic(minor, a, 4)


def _divide_monic(num: Array, den: Array, quotient_length: int) -> Array:
    """Quotient of ``num`` by the monic ``den`` (synthetic division; the remainder is dropped)."""
    n = den.shape[-1] - 1
    r = num
    q = []
    for k in range(quotient_length - 1, -1, -1):
        qk = r[k + n]
        q.append(qk)
        r = r - qk * jnp.zeros_like(r).at[k : k + n + 1].set(den)
    return jnp.stack(q[::-1])


def delta_to_w(p: Array, period, m: int) -> Array:
    """``(1 - wT/2)^m p(w/(1 - wT/2))`` for p of degree ≤ m in δ: ascending (..., m+1) in w."""
    T = jnp.asarray(period, dtype=jnp.float64)
    lag = poly.stack(1.0, -T / 2)
    out = 0.0
    for k in range(m + 1):
        term = poly.stack(*([0.0] * k), 1.0)
        for _ in range(m - k):
            term = poly.mul(term, lag)
        out = out + p[..., k, None] * poly.pad(term, m + 1)
    return out


def law_poles(variant, c, sensors) -> tuple[Array, Array]:
    """The roots of the law's denominator ``d = v_d f_d g o`` (`_miso._miso_law`) from its factors, (LAW_DEGREE,)
    complex [rad/s], and which are present (a bool mask; absent ones are 0 and padded by the caller).

    -ω_v; -ω_f (with the jerk filter); g's roots (m s² + D_q s + g(0): the stable quadratic formula; ESπ1/3
    -g(0)/D_q; ESπ0 none); with the observer -K_O and -ω_v again."""
    _, _, _, g, massive = _switches(variant, c)
    v = jnp.asarray(variant)
    g0, g1, g2 = g[0], g[1], g[2]
    sq = jnp.sqrt(jnp.asarray(g1 * g1 - 4.0 * g2 * g0, dtype=jnp.complex128))
    q = -(g1 + sq)  # no cancellation: g1 > 0 and Re sq >= 0
    safe_m = jnp.where(massive, g2, 1.0)
    safe_d = jnp.where(v == 0, 1.0, g1)
    r1 = jnp.where(massive, q / (2.0 * safe_m), -g0 / safe_d)
    r2 = 2.0 * g0 / jnp.where(massive, q, 1.0)
    obs = sensors.observer > 0
    roots = jnp.stack(
        [-sensors.velocity_corner, -sensors.derivative_corner, r1, r2, -sensors.observer_gain, -sensors.velocity_corner]
    ).astype(jnp.complex128)
    present = jnp.stack([v == v, sensors.jerk_filter > 0, v != 0, massive, obs, obs])
    return jnp.where(present, roots, 0.0), present


def _newton_coefficients(p: Array, roots: Array) -> Array:
    """``β`` with ``p(s) = Σ_k β_k Π_{i>k} (s - r_i)`` (deg p < n = len(roots)): repeated synthetic division."""
    n = roots.shape[0]
    beta = []
    for k in range(n - 1, -1, -1):
        # p = β_k + (s - r_k) p'  (the basis polynomials of index < k all carry (s - r_k))
        quotient, acc = [], jnp.zeros(p.shape[:-1], dtype=p.dtype)
        for j in range(p.shape[-1] - 1, -1, -1):
            acc = acc * roots[k] + p[..., j]
            quotient.append(acc)
        beta.append(quotient[-1])  # p(r_k)
        if k:
            p = jnp.stack(quotient[-2::-1], axis=-1)  # the quotient, ascending
    return jnp.stack(beta[::-1], axis=-1)


def zoh_law(nums: Array, d: Array, poles: Array, present: Array, period) -> tuple[Array, Array]:
    """The zero-order-hold equivalent of the law ``u = Σ_i nums_i y_i / d`` in w (module docstring).

    Parameters
    ----------
    nums : array (k, L)
        The numerators (ascending in s), of degree at most that of d.
    d : array (L,)
        The denominator (ascending in s), of degree 1..`LAW_DEGREE` (higher coefficients zero).
    poles, present : array (LAW_DEGREE,)
        d's roots [rad/s] (complex) and which are present (`law_poles`): the realisation's diagonal.
    period : float or array
        T [s].

    Returns
    -------
    tuple of arrays
        ``(nums_w (k, LAW_DEGREE + 1), d_w (LAW_DEGREE + 1,))``, ascending in w: the step-invariant
        equivalent ``K_d(z) = nums_w(w)/d_w(w)`` at ``w = (2/T)(z - 1)/(z + 1)``.

    Raises
    ------
    Nothing: traceable; a zero d gives non-finite output.
    """
    m = LAW_DEGREE
    T = jnp.asarray(period, dtype=jnp.float64)
    d, nums = poly.fit(d, m + 1), poly.fit(nums, m + 1)
    n = poly.degree(d)
    k = jnp.arange(m + 1)
    lead = jnp.take(d, n)
    scale = jnp.where(k <= n, T ** jnp.maximum(n - k, 0), 0.0) / lead  # s̃ = sT, monic in s̃
    den, num = d * scale, nums * scale
    one_plus = poly.stack(1.0, 1.0)
    for i in range(m):  # pad to degree m by (1 + s̃)^(m - n)
        on = i < m - n
        den = jnp.where(on, poly.fit(poly.mul(den, one_plus), m + 1), den)
        num = jnp.where(on, poly.fit(poly.mul(num, one_plus), m + 1), num)
    lam = jnp.where(present, poles * T, -1.0 + 0j)  # the roots in s̃, the padding's at -1
    D0 = num[:, m]
    beta = _newton_coefficients((num[:, :m] - D0[:, None] * den[None, :m]).astype(jnp.complex128), lam)
    # the chain of first-order lags: upper bidiagonal, C = e_1, K = D0 + e_1 (s̃I - A)^{-1} β
    A = jnp.diag(lam) + jnp.diag(jnp.ones(m - 1, dtype=jnp.complex128), 1)
    p1 = phi1(A)  # the hold at period 1 in s̃'s time; upper triangular
    psi, gam = A @ p1, p1 @ beta.T  # (m, m), (m, k)
    num_z, den_z = _triangular_resolvent(psi, gam)
    num_z = jnp.real(num_z) + D0[:, None] * den_z
    to_delta = T ** jnp.arange(m + 1)  # ζ = z - 1 = T δ
    back = lead * T ** (-n.astype(jnp.float64))  # the size of the continuous law's polynomials
    return back * delta_to_w(num_z * to_delta, T, m), back * delta_to_w(den_z * to_delta, T, m)


def _triangular_resolvent(psi: Array, gam: Array) -> tuple[Array, Array]:
    """``(e_1 adj(ζI - Ψ) Γ (k, n+1) complex, det(ζI - Ψ) (n+1,) real)`` of an upper triangular Ψ, ascending in
    ζ, by back substitution over the polynomials ``Q_i = Π_{j≥i} (ζ - Ψ_jj) x_i``: products of linear
    factors only (Faddeev–LeVerrier's power sums lose the small roots' digits near ζ = 0)."""
    n = psi.shape[0]
    lin = [jnp.stack([-psi[i, i], jnp.ones((), psi.dtype)]) for i in range(n)]

    def prod(lo, hi):  # Π_{lo <= j < hi} (ζ - Ψ_jj), length n + 1
        out = poly.pad(jnp.ones((1,), psi.dtype), n + 1)
        for j in range(lo, hi):
            out = poly.fit(poly.mul(out, lin[j]), n + 1)
        return out

    Q = [None] * n
    for i in range(n - 1, -1, -1):
        q = gam[i][:, None] * prod(i + 1, n)[None, :]
        for j in range(i + 1, n):
            q = q + psi[i, j] * poly.fit(poly.mul(Q[j], prod(i + 1, j)), n + 1)
        Q[i] = q
    return Q[0], jnp.real(prod(0, n))
