"""The plant's responses to the motor torque u, continuous and sampled, in JAX (traced parameters).

State x = (q, q̇, θ, θ̇) of the joint with its dampers (`Plant`, k = K + dK s)::

    A = [[0, 1, 0, 0], [-K/M, -(dK+dq)/M, K/M, dK/M], [0, 0, 0, 1], [K/B, dK/B, -K/B, -(dK+dθ)/B]],
    b = (0, 0, 0, 1/B),

so that, with ``d_G = (M s² + dq s + k)(B s² + dθ s + k) - k²``,

    q/u = k / d_G,      θ/u = (M s² + dq s + k) / d_G.

Sampled at T, with u held over each sample (zoh) or interpolated linearly between samples (foh,
the triangle hold of ``scipy.signal.lsim``'s default)::

    x_{n+1} = Φ x_n + (Γ - Γ1) u_n + Γ1 u_{n+1},   Φ = e^{AT},  Γ = ∫_0^T e^{At} dt b,
                                                   Γ1 = ∫_0^T e^{A(T-t)} b t/T dt    (Γ1 = 0 for zoh)

so that ``x/u = (zI - Φ)⁻¹ γ(z)`` with ``γ(z) = Γ + (z - 1) Γ1``, at z = e^{jωT}.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from .._aot import kernel
from ..model import PLANT_KEYS

#: how u is reconstructed between samples: held (zoh), linear (foh), or continuous data (none)
HOLDS = ("zoh", "foh", "none")


def physical(z: jax.Array, fitted: jax.Array, fixed: jax.Array, logged: jax.Array) -> jax.Array:
    """The six parameters from a fit's decision vector z (6,): the fitted entries from z, in logarithms
    where ``logged`` (M, B, K) and projected onto ≥ 0 otherwise (the dampers); the others ``fixed``."""
    value = jnp.where(logged, jnp.exp(z), jnp.maximum(z, 0.0))
    return jnp.where(fitted, value, fixed)


def plant_state_space(p: jax.Array) -> tuple[jax.Array, jax.Array]:
    """``(A, b)``, (4, 4) and (4,), for the six parameters ``p = (M, B, K, dK, dθ, dq)`` (module docstring).

    Parameters
    ----------
    p : jax.Array (6,)
        (M, B, K, dK, dθ, dq) [SI units].

    Returns
    -------
    tuple of jax.Array
        (A (4, 4), b (4,)): the states (q, q̇, θ, θ̇), the input u.

    Raises
    ------
    Nothing: traceable, not checked.
    """
    M, B, K, dK, dth, dq = (p[i] for i in range(6))
    zero, one = jnp.zeros_like(M), jnp.ones_like(M)
    A = jnp.stack(
        [
            jnp.stack([zero, one, zero, zero]),
            jnp.stack([-K / M, -(dK + dq) / M, K / M, dK / M]),
            jnp.stack([zero, zero, zero, one]),
            jnp.stack([K / B, dK / B, -K / B, -(dK + dth) / B]),
        ]
    )
    return A, jnp.stack([zero, zero, zero, 1.0 / B])


#: Taylor order of `expm_small`: the remainder of e^X with ‖X‖₁ ≤ 1/2 is below 0.5¹⁷/17! ≈ 2e-20
TAYLOR_ORDER = 16


def expm_small(x: jax.Array) -> jax.Array:
    """``e^X`` by scaling and squaring a Taylor polynomial: ``(Σ_{k≤16} (X/2^s)^k / k!)^(2^s)`` with the
    least s ≥ 0 for which ``‖X/2^s‖₁ ≤ 1/2`` (s ≤ 64; NaN for a non-finite X).

    Small to compile (one Horner loop and one squaring loop), where ``jax.scipy.linalg.expm``'s
    Padé branches make the fits' programs several times larger; accurate to the rounding of the
    squarings for the plant's block matrices (tested against scipy's expm).

    Parameters
    ----------
    x : jax.Array (n, n)
        The matrix.

    Returns
    -------
    jax.Array (n, n)
        e^X (NaN for a non-finite X).

    Raises
    ------
    Nothing: traceable, not checked.
    """
    norm = jnp.max(jnp.sum(jnp.abs(x), axis=0))
    # at most 64 squarings, none for a non-finite X (whose e^X is NaN anyway): a NaN cast to an
    # integer trip count would run the squaring loop for ~2³¹ iterations
    s = jnp.clip(jnp.ceil(jnp.log2(jnp.maximum(norm, 1e-300) / 0.5)), 0.0, 64.0)
    s = jnp.where(jnp.isfinite(norm), s, 0.0)
    y = x / 2.0**s
    eye = jnp.eye(x.shape[0], dtype=x.dtype)
    e = jax.lax.fori_loop(0, TAYLOR_ORDER, lambda i, e: eye + y @ e / (TAYLOR_ORDER - i), eye)
    return jax.lax.fori_loop(0, s.astype(jnp.int32), lambda _, e: e @ e, e)


def discretise(A: jax.Array, b: jax.Array, period: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
    """``(Φ, Γ, Γ1)`` (module docstring) from one block exponential: ``exp([[A, b, 0], [0, 0, 1/T], [0, 0, 0]] T)``
    holds Φ, Γ and Γ1 in its first four rows."""
    block = jnp.zeros((6, 6)).at[:4, :4].set(A).at[:4, 4].set(b).at[4, 5].set(1.0 / period)
    e = expm_small(block * period)
    return e[:4, :4], e[:4, 4], e[:4, 5]


def plant_responses(p: jax.Array, omega: jax.Array) -> tuple[jax.Array, jax.Array]:
    """``(q/u, θ/u)`` (N,) at s = jω, ω (N,) (module docstring).

    Parameters
    ----------
    p : jax.Array (6,)
        (M, B, K, dK, dθ, dq) [SI units].
    omega : jax.Array (N,)
        Frequencies [rad/s].

    Returns
    -------
    tuple of jax.Array
        (q/u, θ/u), complex (N,) [rad/(N m)].

    Raises
    ------
    Nothing: traceable, not checked.
    """
    M, B, K, dK, dth, dq = (p[i] for i in range(6))
    s = 1j * omega
    k = K + dK * s
    link = M * s**2 + dq * s + k
    motor = B * s**2 + dth * s + k
    d = link * motor - k**2
    return k / d, link / d


def resolvent_coefficients(F: jax.Array, vectors: jax.Array, rows: tuple[int, ...] = (0, 2)):
    """The rows of ``(ξI - F)⁻¹ V`` as polynomials in ξ, for F (4, 4) and V (4, K), by Faddeev–LeVerrier::

        (ξI - F)⁻¹ = Σ_{k=0}^{3} ξ^{3-k} N_k / p(ξ),   N_0 = I,  N_k = F N_{k-1} + c_k I,
        c_k = -tr(F N_{k-1}) / k,   p(ξ) = ξ⁴ + c_1 ξ³ + c_2 ξ² + c_3 ξ + c_4.

    Returns ``(den (5,), num (5, R, K))``, real, both in descending powers ξ⁴ … ξ⁰ (``num[0] = 0``):
    ``rows of (ξI - F)⁻¹ V = Σ_i num[i] ξ^{4-i} / Σ_i den[i] ξ^{4-i}``. The bins enter only through
    ξ's powers (`bin_powers`, data), so a fit evaluates its model at N bins as one (N, 5) × (5, ·)
    product (`at_bins`) and no bin ever sees a 4 × 4 matrix. For a sampled plant F is taken in the
    delta form ``(Φ - I)/T`` at ``ξ = (z - 1)/T`` (`hold_coefficients`): its eigenvalues lie next to
    those of A, not clustered at 1, so p(ξ) keeps its digits at every bin.
    """
    eye = jnp.eye(4, dtype=F.dtype)
    n, coeffs = [eye], [jnp.ones((), F.dtype)]
    for k in range(1, 5):
        fn = F @ n[-1]
        c = -jnp.trace(fn) / k
        coeffs.append(c)
        if k < 4:
            n.append(fn + c * eye)
    sel = jnp.stack([nk[jnp.asarray(rows), :] @ vectors for nk in n])  # (4, R, K): ξ³ … ξ⁰
    return jnp.stack(coeffs), jnp.concatenate([jnp.zeros_like(sel[:1]), sel])


def bin_powers(omega: jax.Array, period: jax.Array, flags: jax.Array) -> tuple[jax.Array, jax.Array]:
    """ξ's powers ``[ξ⁴, ξ³, ξ², ξ, 1]`` (N, 5) at the bins ω (N,) and ``z = e^{jωT}`` (N,): ``ξ = (z - 1)/T``
    for sampled data, ``ξ = jω`` and z = 1 where ``flags`` says continuous (`hold_flags`). Data only:
    a fit computes them once, outside its iterations."""
    z = jnp.exp(1j * omega * period)
    continuous = flags[0] > 0
    xi = jnp.where(continuous, 1j * omega, (z - 1.0) / period)
    powers = jnp.stack([xi**4, xi**3, xi**2, xi, jnp.ones_like(xi)], axis=1)
    return powers, jnp.where(continuous, 1.0 + 0j, z)


def at_bins(powers: jax.Array, coefficients: jax.Array) -> jax.Array:
    """Polynomials with real ``coefficients`` (5, ...) in descending powers, at the bins whose ξ-powers are
    ``powers`` (N, 5): (N, ...) complex, as two real products (the coefficients are real)."""
    c = coefficients.reshape(5, -1)
    out = (powers.real @ c) + 1j * (powers.imag @ c)
    return out.reshape(powers.shape[:1] + coefficients.shape[1:])


def _times_xi(c: jax.Array) -> jax.Array:
    """ξ times the polynomial ``c`` (5, ...) in descending powers (its leading coefficient is 0)."""
    return jnp.concatenate([c[1:], jnp.zeros_like(c[:1])])


def hold_coefficients(p: jax.Array, period: jax.Array, flags: jax.Array):
    """The plant's responses as polynomials in ξ (`resolvent_coefficients`): ``(den (5,), forced (5, 2),
    transient (5, 2, 4))`` with, at a bin (`bin_powers`),

        C (zI - Φ)⁻¹ γ(z) = C (ξI - F)⁻¹ (Γ/T + ξ Γ1) = forced(ξ) / den(ξ),
        C (zI - Φ)⁻¹ z    = C (ξI - F)⁻¹ z / T       = transient(ξ) z / (T den(ξ)),

    for the outputs (q, θ): ``F = (Φ - I)/T``, ``γ(z)/T = Γ/T + ξ·foh·Γ1`` (the hold's term
    ``(z - 1) Γ1/T = ξ Γ1``); where ``flags`` says continuous, ``F = A``, ``γ = b``, z = 1 and no 1/T
    (`hold_flags`). The record fit's Δx absorbs the transient's 1/T."""
    A, b = plant_state_space(p)
    f, gamma, gamma1 = delta_form(A, b, period)
    continuous = flags[0] > 0
    g0 = jnp.where(continuous, b, gamma)
    g1 = jnp.where(continuous, 0.0, flags[1] * period * gamma1)
    vectors = jnp.concatenate([g0[:, None], g1[:, None], jnp.eye(4)], axis=1)  # (4, 6)
    den, num = resolvent_coefficients(jnp.where(continuous, A, f), vectors)  # num (5, 2, 6)
    return den, num[:, :, 0] + _times_xi(num[:, :, 1]), num[:, :, 2:]


def delta_form(A: jax.Array, b: jax.Array, period: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
    """``(Φ - I)/T``, ``Γ/T`` and ``Γ1/T`` of the plant ``(A, b)`` sampled at T (module docstring), so that
    at ``ξ = (z - 1)/T``: ``(zI - Φ)⁻¹ γ(z) = (ξI - (Φ - I)/T)⁻¹ (Γ/T + ξ Γ1)``."""
    phi, gamma, gamma1 = discretise(A, b, period)
    return (phi - jnp.eye(4)) / period, gamma / period, gamma1 / period


def hold_flags(hold: str) -> np.ndarray:
    """``(continuous, linear)`` (2,) float, the traced form of ``hold`` in `HOLDS`: one compiled fit
    serves every hold (the responses select by these flags, not by Python branches)."""
    if hold not in HOLDS:
        raise ValueError(f"hold must be one of {HOLDS}, got {hold!r}")
    return np.array([hold == "none", hold == "foh"], dtype=np.float64)  # numpy: no eager program


def sampled_plant_responses(
    p: jax.Array, omega: jax.Array, period: jax.Array, hold: str = "zoh"
) -> tuple[jax.Array, jax.Array]:
    """``(q_n/u_n, θ_n/u_n)`` (N,) at z = e^{jωT}: ``C (zI - Φ)⁻¹ γ(z)`` for ``hold`` zoh or foh (module
    docstring; u_n over [nT, (n+1)T), q_n at nT), evaluated in the delta form (`delta_form`).

    What H1 estimates from a sampled time series: the continuous model would be off by the
    hold's half-sample delay and more near the Nyquist frequency.

    Parameters
    ----------
    p : jax.Array (6,)
        (M, B, K, dK, dθ, dq) [SI units].
    omega : jax.Array (N,)
        Frequencies [rad/s], below π/T.
    period : jax.Array
        The sample period T [s].
    hold : str
        "zoh" (default) or "foh".

    Returns
    -------
    tuple of jax.Array
        (q_n/u_n, θ_n/u_n), complex (N,).

    Raises
    ------
    Nothing: traceable, not checked.
    """
    if hold not in ("zoh", "foh"):
        raise ValueError(f"hold must be 'zoh' or 'foh', got {hold!r}")
    x = responses(p, omega, period, hold_flags(hold))
    return x[0], x[1]


def responses(p: jax.Array, omega: jax.Array, period: jax.Array, flags: jax.Array) -> jax.Array:
    """``(q/u, θ/u)`` (2, N) as the data's hold says (`hold_flags`): continuous (`plant_responses`) or
    sampled at ``period`` (`sampled_plant_responses`). A continuous call still needs a ``period`` at
    which the unused sampled branch is finite (its gradient would turn a NaN there into the result's)."""
    return responses_at(p, bin_powers(omega, period, flags)[0], omega, period, flags)


def continuous_coefficients(p: jax.Array) -> jax.Array:
    """The continuous plant's polynomials in s (module docstring), (5, 3) in descending powers s⁴ … s⁰: the
    columns ``d_G``, ``k`` (the numerator of q/u) and ``M s² + dq s + k`` (of θ/u), expanded exactly
    (``d_G``'s constant term ``K² - K²`` is 0: the rigid-body pole at s = 0)::

        d_G = M B s⁴ + (M (dK + dθ) + B (dK + dq)) s³ + ((M + B) K + (dK + dq)(dK + dθ) - dK²) s² + K (dq + dθ) s.
    """
    M, B, K, dK, dth, dq = (p[i] for i in range(6))
    a, b, zero = dK + dq, dK + dth, jnp.zeros_like(M)
    den = jnp.stack([M * B, M * b + B * a, (M + B) * K + a * b - dK**2, K * (dq + dth), zero])
    return jnp.stack([den, jnp.stack([zero, zero, zero, dK, K]), jnp.stack([zero, zero, M, a, K])], axis=1)


def response_coefficients(p: jax.Array, period: jax.Array, flags: jax.Array) -> jax.Array:
    """``(den, forced q, forced θ)`` (5, 3), the polynomials in ξ whose ratios at a bin's ξ-powers (`bin_powers`,
    `at_bins`) are the plant's responses as the data's hold says (`hold_flags`): `hold_coefficients`'s for
    sampled data, `continuous_coefficients` (ξ = s = jω) for continuous data. Bin-free: a fit differentiates
    these 15 numbers, not every bin (`_fit._linearised`)."""
    den, forced, _ = hold_coefficients(p, period, flags)
    sampled = jnp.concatenate([den[:, None], forced], axis=1)
    return jnp.where(flags[0] > 0, continuous_coefficients(p), sampled)


def responses_at(p: jax.Array, powers: jax.Array, omega: jax.Array, period: jax.Array, flags: jax.Array) -> jax.Array:
    """`responses` at bins whose ξ-powers (`bin_powers`) are given: what a fit's iterations evaluate."""
    den, forced, _ = hold_coefficients(p, period, flags)
    v = at_bins(powers, jnp.concatenate([den[:, None], forced], axis=1))  # (N, 3)
    sampled = (v[:, 1:] / v[:, :1]).T
    return jnp.where(flags[0] > 0, jnp.stack(plant_responses(p, omega)), sampled)


#: the fits' bins are padded to a length ``⌈2^(j/BUCKETS_PER_OCTAVE)⌉`` (at least `MIN_BUCKET`): records of
#: nearby lengths share one compiled program (at most 19 % padding)
BUCKETS_PER_OCTAVE = 4
MIN_BUCKET = 64


def bucket_size(n: int) -> int:
    """The padded length of ``n`` bins: the least ``⌈2^(j/BUCKETS_PER_OCTAVE)⌉`` ≥ n, at least `MIN_BUCKET`."""
    j = math.floor(BUCKETS_PER_OCTAVE * math.log2(max(n, MIN_BUCKET))) - 1
    while math.ceil(2.0 ** (j / BUCKETS_PER_OCTAVE)) < max(n, MIN_BUCKET):
        j += 1
    return math.ceil(2.0 ** (j / BUCKETS_PER_OCTAVE))


#: concrete grids of `fitted_responses` are padded to ``max(RESPONSE_BUCKET, 2^k)`` points: one compiled
#: program for every grid up to that length
RESPONSE_BUCKET = 2048


@kernel
def _responses_kernel(p, omega, period, flags):
    return responses(p, omega, period, flags)


def fitted_responses(params: dict | np.ndarray, omega: np.ndarray, hold: str, rate: float | None) -> np.ndarray:
    """``(q/u, θ/u)`` (2, N) of a fitted plant at concrete frequencies, as its data compares them (`responses`):
    the continuous plant for hold "none", else sampled at ``rate`` under ``hold``. One compiled program for
    every grid up to `RESPONSE_BUCKET` points (ω padded with its last value), so a process that draws a fit
    traces nothing (eager JAX operations would each compile a program of their own).

    Parameters
    ----------
    params : dict or numpy.ndarray
        The six parameters, by name (`PLANT_KEYS`) or as (6,) in that order [SI units].
    omega : numpy.ndarray (N,)
        Frequencies [rad/s] (below π·rate where sampled).
    hold : str
        "zoh", "foh" or "none".
    rate : float or None
        The sample rate [Hz] (unused, may be None, for "none").

    Returns
    -------
    numpy.ndarray (2, N)
        Complex responses of q and θ to u.

    Raises
    ------
    ValueError
        An unknown hold, or a sampled hold without a rate.
    """
    if hold != "none" and rate is None:
        raise ValueError(f"hold {hold!r} needs the sample rate")
    p = np.array([params[k] for k in PLANT_KEYS] if isinstance(params, dict) else params, dtype=np.float64)
    period = 1e-3 if rate is None else 1.0 / rate  # a continuous call: any finite T (`responses`)
    return responses_on_grid(p, omega, period, hold)


def _grid_size(n: int) -> int:
    return max(RESPONSE_BUCKET, 1 << max(n - 1, 0).bit_length())


def prefetch_responses(n: int) -> None:
    """Ask for `responses_on_grid`'s program for ``n`` frequencies on the kernels' background threads."""
    size = _grid_size(n)
    _responses_kernel.prefetch(np.zeros(6), np.zeros(size), np.float64(0.0), np.zeros(2), priority=2)


def responses_on_grid(p: np.ndarray, omega: np.ndarray, period: float, hold: str) -> np.ndarray:
    """`responses` (2, N) of the plant p (6,) at concrete ω (N,), sampled at ``period`` [s] under ``hold``
    (any finite period for "none"): one compiled program for every grid up to `RESPONSE_BUCKET` points (ω
    padded with its last value), the one `fitted_responses` and the fits (their model at the data's bins) run."""
    w = np.asarray(omega, dtype=np.float64).reshape(-1)
    size = _grid_size(w.size)
    padded = np.concatenate([w, np.full(size - w.size, w[-1] if w.size else 1.0)])
    flags = hold_flags(hold)
    return np.asarray(_responses_kernel(np.asarray(p, np.float64), padded, np.float64(period), flags))[:, : w.size]
