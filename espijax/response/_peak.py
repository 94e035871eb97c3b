"""Exact peak search: H∞ norms of SISO functions and 1×r rows.

For ``H = [num_1, ..., num_r] / den`` the squared gain is a rational function
of ``x = ω²``::

    σ̄²(ω) = f(x) / g(x),   f = Σ_i |num_i(jω)|²,   g = |den(jω)|².

Every interior maximum is a real positive root of ``h = f' g - f g'``. We take
all roots of h (companion eigenvalues, after scaling ω by a reference
frequency ω_ref so the coefficients are balanced), use the real part of every
root in the right half plane as a candidate, polish each candidate by guarded
Newton steps on ``log σ̄²`` in ``log ω`` evaluated directly (not through the
x-polynomials), and compare with the end points (ω = 0 or ω_lo, and ω → ∞
from the exact degrees, or ω_hi). No peak between grid points can be missed:
there is no grid.

Gradients follow the envelope theorem: the peak frequency is held fixed
(``stop_gradient``) and the value is recomputed from the traced coefficients.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp

from ..model import poly

Array = jax.Array


class Peak(NamedTuple):
    """``value = max |H(jω)|`` (σ̄ for a row) attained at ``frequency`` [rad/s].

    ``frequency`` is ``inf`` for a peak at infinity, ``nan`` where the norm is
    infinite because the denominator is not Hurwitz.

    Parameters
    ----------
    value : array
        The peak gain (σ̄ for a row; ``inf`` for an unstable or improper function).
    frequency : array
        Where it is attained [rad/s].

    Raises
    ------
    Nothing.
    """

    value: Array
    frequency: Array


def reference_frequency(den: Array) -> Array:
    """Geometric mean of the root moduli of ``den``: ``|c_lo / c_hi|^(1/(hi-lo))``, with c_lo and c_hi its
    lowest and highest non-zero coefficients; the scale of s that balances the coefficients.

    Parameters
    ----------
    den : array (..., L)
        Ascending coefficients.

    Returns
    -------
    array (...)
        ω_ref [rad/s]; 1 for a constant or zero polynomial. Held constant under differentiation.

    Raises
    ------
    Nothing.
    """
    L = den.shape[-1]
    idx = jnp.arange(L)
    nz = den != 0
    hi = jnp.max(jnp.where(nz, idx, -1))
    lo = jnp.min(jnp.where(nz, idx, L))
    c_hi = jnp.abs(jnp.take(den, jnp.clip(hi, 0, L - 1)))
    c_lo = jnp.abs(jnp.take(den, jnp.clip(lo, 0, L - 1)))
    span = hi - lo
    safe = (span > 0) & (c_hi > 0) & (c_lo > 0)
    w = jnp.exp((jnp.log(jnp.where(safe, c_lo, 1.0)) - jnp.log(jnp.where(safe, c_hi, 1.0))) / jnp.where(safe, span, 1))
    return jax.lax.stop_gradient(jnp.where(safe, w, 1.0))


def routh_first_column(c: Array, omega_ref: Array | None = None) -> tuple[Array, Array]:
    """First column of the Routh array of ``c`` (dynamic degree n), sign-normalised.

    Returns ``(first, valid)`` of static length L: ``first[k]`` for rows
    ``k <= n`` (``valid``), divided by the sign of the leading coefficient; the
    polynomial is Hurwitz iff all valid entries are > 0. The variable is scaled
    by `reference_frequency` and the coefficients by their max first, so the
    entries are O(1) for well-balanced polynomials. Pass a fixed ``omega_ref`` to
    differentiate the entries (the automatic scale is held constant under grad).

    Parameters
    ----------
    c : array (L,)
        Ascending coefficients, zero-padded.
    omega_ref : array or None
        The scale of s (None: `reference_frequency` of ``c``).

    Returns
    -------
    tuple of array (L,), array (L,)
        ``(first, valid)`` as above.

    Raises
    ------
    Nothing: a zero pivot gives a non-finite entry (not Hurwitz).
    """
    c = poly.scale_variable(c, reference_frequency(c) if omega_ref is None else omega_ref)
    c = c / jnp.max(jnp.abs(c))
    L = c.shape[-1]
    n = poly.degree(c)
    i = jnp.arange(L)
    desc = jnp.where(i <= n, c[jnp.clip(n - i, 0, L - 1)], 0.0)
    width = (L + 1) // 2 + 1
    prev = poly.pad(desc[0::2], width)
    cur = poly.pad(desc[1::2], width)

    def row(carry, _):  # one row of the Routh array from the two above it
        prev, cur = carry
        pivot = jnp.where(cur[0] == 0, 1.0, cur[0])  # a zero pivot already fails the test
        nxt = poly.pad((cur[0] * prev[1:] - prev[0] * cur[1:]) / pivot, width)
        return (cur, nxt), nxt[0]

    # a scan, not a Python loop: the compiled program does not grow with L
    _, rest = jax.lax.scan(row, (prev, cur), None, length=L - 2)
    first = jnp.concatenate([jnp.stack([prev[0], cur[0]]), rest])
    return first * jnp.sign(first[0]), i <= n


@jax.jit
def is_hurwitz(c: Array) -> Array:
    """Routh–Hurwitz test: all roots of ``c`` (dynamic degree) in Re s < 0.

    A zero or non-finite first-column entry, i.e. a root on or across the
    imaginary axis, gives False.

    Parameters
    ----------
    c : array (L,)
        Ascending coefficients, zero-padded.

    Returns
    -------
    array of bool
        Whether every root has a negative real part (False for the zero polynomial).

    Raises
    ------
    Nothing.
    """
    first, valid = routh_first_column(c)
    ok = (first > 0) & jnp.isfinite(first)
    return (poly.degree(c) >= 0) & jnp.all(jnp.where(valid, ok, True))


def _gain2(nums: Array, den: Array, omega_scaled: Array) -> Array:
    """``Σ_i |num_i(j t)|² / |den(j t)|²`` at scaled frequencies t; nums (r, L)."""
    vals = poly.ratios(nums, den, 1j * omega_scaled)
    return jnp.sum(jnp.abs(vals) ** 2, axis=0)


def _limit2(nums: Array, den: Array) -> Array:
    lim = jax.vmap(lambda n: poly.limit_at_infinity(n, den))(nums)
    return jnp.sum(lim**2)


def _scaled(num: Array, den: Array) -> tuple[Array, Array, Array]:
    """``(ω_ref, nums(ω_ref t), den(ω_ref t))`` with nums as rows (r, L)."""
    nums = num[None, :] if num.ndim == 1 else num
    w_ref = reference_frequency(den)
    return w_ref, poly.scale_variable(nums, w_ref), poly.scale_variable(den, w_ref)


def _stationary_candidates(nums: Array, den: Array) -> tuple[Array, Array]:
    """Scaled frequencies ``t = sqrt(Re x)`` for every root x of ``f'g - fg'`` with Re x > 0."""
    f = jnp.sum(jax.vmap(poly.abs2_in_x)(nums), axis=0)
    g = poly.abs2_in_x(den)
    fn = f / jnp.maximum(jnp.max(jnp.abs(f)), jnp.finfo(f.dtype).tiny)
    gn = g / jnp.maximum(jnp.max(jnp.abs(g)), jnp.finfo(g.dtype).tiny)
    h = poly.add(poly.mul(poly.derivative(fn), gn), -poly.mul(fn, poly.derivative(gn)))
    # f and g of one degree n (a biproper row, as the sampled model's in w): h's x^(2n-1)
    # coefficient is n f_n g_n - f_n n g_n = 0 exactly; rounded, it is noise that the companion
    # matrix turns into a huge spurious root, spoiling every eigenvalue
    df, dg = poly.degree(fn), poly.degree(gn)
    h = jnp.where((df == dg) & (jnp.arange(h.shape[-1]) == df + dg - 1), 0.0, h)
    h = h / jnp.maximum(jnp.max(jnp.abs(h)), jnp.finfo(h.dtype).tiny)
    r, valid = poly.roots(h)
    x = jnp.real(r)
    ok = valid & (x > 0) & jnp.isfinite(x)
    return jnp.sqrt(jnp.where(ok, x, 1.0)), ok


def _log_gain2_derivatives(nums: Array, den: Array, t: Array) -> tuple[Array, Array]:
    """First and second derivatives of ``φ(u) = log σ̄²(e^u)`` at scaled ``t = e^u``.

    Analytic, from ``a_i = n_i/d``, ``b_i = n_i'/d``, ``c_i = n_i''/d``, ``δ_k = d^(k)/d``
    evaluated overflow-free at ``s = j t`` (``d/dt p(jt) = j p'(jt)``)::

        f'/f = Σ 2 Re(conj(a_i) j b_i) / Σ|a_i|²,  f''/f = Σ 2(|b_i|² - Re(conj(a_i) c_i)) / Σ|a_i|²
        g'/g = -2 Im δ_1,  g''/g = 2(|δ_1|² - Re δ_2)
        φ_t = f'/f - g'/g,  φ_tt = f''/f - (f'/f)² - g''/g + (g'/g)²
        φ_u = t φ_t,  φ_uu = t φ_t + t² φ_tt
    """
    r = nums.shape[0]
    d1, d2 = poly.derivative(nums), poly.derivative(poly.derivative(nums))
    dens = jnp.stack([poly.derivative(den), poly.derivative(poly.derivative(den))])
    # every ratio over den in one evaluation (one small program)
    vals = poly.ratios(jnp.concatenate([nums, d1, d2, dens]), den, 1j * t)
    a, b, c = vals[:r], vals[r : 2 * r], vals[2 * r : 3 * r]
    e1, e2 = vals[3 * r], vals[3 * r + 1]
    f0 = jnp.sum(jnp.abs(a) ** 2, axis=0)
    f1 = jnp.sum(2.0 * jnp.real(jnp.conj(a) * 1j * b), axis=0) / f0
    f2 = jnp.sum(2.0 * (jnp.abs(b) ** 2 - jnp.real(jnp.conj(a) * c)), axis=0) / f0
    g1 = -2.0 * jnp.imag(e1)
    g2 = 2.0 * (jnp.abs(e1) ** 2 - jnp.real(e2))
    phi_t = f1 - g1
    phi_tt = f2 - f1**2 - g2 + g1**2
    return t * phi_t, t * phi_t + t**2 * phi_tt


def _polish(nums: Array, den: Array, t: Array, lo: Array, hi: Array, steps: int) -> Array:
    """Guarded Newton on ``φ(u) = log σ̄²(e^u)``: a step is kept only if σ̄² grows."""

    def newton(_, t):
        g1, g2 = _log_gain2_derivatives(nums, den, t)
        step = jnp.where(g2 < 0, -g1 / jnp.where(g2 < 0, g2, -1.0), 0.0)
        step = jnp.clip(jnp.nan_to_num(step), -0.5, 0.5)
        trial = jnp.clip(t * jnp.exp(step), lo, hi)
        better = _gain2(nums, den, trial) > _gain2(nums, den, t)
        return jnp.where(better, trial, t)

    return jax.lax.fori_loop(0, steps, newton, t)


@functools.partial(jax.jit, static_argnames="newton_steps")
def peak_gain(
    num: Array,
    den: Array,
    lo: float | Array = 0.0,
    hi: float | Array = jnp.inf,
    newton_steps: int = 4,
) -> Peak:
    """``max_{lo <= ω <= hi} σ̄(H(jω))`` without any stability check.

    The exact peak search (module docstring): the interior maxima are real positive roots of
    h = f'g − fg' in x = ω², polished by Newton steps, compared with the end points. No grid.

    Parameters
    ----------
    num : array (L,) or (r, L)
        Numerator(s), ascending, one padded length L with ``den``.
    den : array (L,)
        Denominator, ascending.
    lo, hi : float or array
        The frequency interval [rad/s]; ``hi = inf`` (default) includes the limit ω → ∞ (exact, from the
        degrees), ``lo = 0`` (default) includes ω = 0.
    newton_steps : int
        Newton steps of each candidate (default 4).

    Returns
    -------
    Peak
        The largest gain on [lo, hi] and its frequency [rad/s].

    Raises
    ------
    Nothing: no stability check; an unbounded function gives ``inf``.
    """
    w_ref, ns, ds = _scaled(num, den)
    lo = jnp.asarray(lo, dtype=jnp.float64)
    hi = jnp.asarray(hi, dtype=jnp.float64)
    t_lo, t_hi = lo / w_ref, hi / w_ref

    t, ok = _stationary_candidates(jax.lax.stop_gradient(ns), jax.lax.stop_gradient(ds))
    t = jnp.where(ok, jnp.clip(t, t_lo, jnp.where(jnp.isfinite(t_hi), t_hi, jnp.inf)), t_lo)
    t_fin_hi = jnp.where(jnp.isfinite(t_hi), t_hi, jnp.finfo(t.dtype).max)
    t = _polish(jax.lax.stop_gradient(ns), jax.lax.stop_gradient(ds), t, t_lo, t_fin_hi, newton_steps)
    t = jax.lax.stop_gradient(t)

    # end points: lo (0 is exact through forward Horner) and hi or infinity
    t_hi_fin = jnp.where(jnp.isfinite(t_hi), t_hi, 1.0)
    cand = jnp.concatenate([t, t_lo[None], t_hi_fin[None]])
    vals = _gain2(ns, ds, cand)
    vals = vals.at[-1].set(jnp.where(jnp.isfinite(t_hi), vals[-1], _limit2(ns, ds)))
    vals = jnp.where(jnp.isnan(vals), -jnp.inf, vals)
    k = jnp.argmax(vals)
    freq = jnp.where((k == cand.shape[0] - 1) & ~jnp.isfinite(t_hi), jnp.inf, cand[k] * w_ref)
    return Peak(value=jnp.sqrt(vals[k]), frequency=freq)


@functools.partial(jax.jit, static_argnames="newton_steps")
def hinf_norm(num: Array, den: Array, newton_steps: int = 4) -> Peak:
    """H∞ norm ``sup_ω σ̄(H(jω))`` of a stable SISO function or 1×r row.

    ``inf`` (frequency nan) if ``den`` is not Hurwitz, i.e. the function is
    unstable or marginally stable; ``inf`` (frequency inf) if some numerator
    has a higher degree than ``den`` (improper). Otherwise the exact peak over
    ``[0, ∞]`` (`peak_gain`).

    Parameters
    ----------
    num : array (L,) or (r, L)
        Numerator(s), ascending, one padded length L with ``den``.
    den : array (L,)
        Denominator, ascending.
    newton_steps : int
        Newton steps of each candidate (default 4).

    Returns
    -------
    Peak
        ‖H‖∞ and the frequency [rad/s] where it is attained.

    Raises
    ------
    Nothing: instability and improperness are the value ``inf``.
    """
    return guarded_peak(num, den, peak_gain(num, den, newton_steps=newton_steps))


def guarded_peak(num: Array, den: Array, pk: Peak) -> Peak:
    """`hinf_norm` from `peak_gain`'s peak ``pk`` over ``[0, ∞]`` of ``num/den``: ``inf``
    (frequency nan) where ``den`` is not Hurwitz, ``inf`` (frequency inf) where some numerator
    has a higher degree than ``den``, else ``pk`` (a caller that runs several peak searches as one
    loop guards each afterwards).

    Parameters
    ----------
    num, den : array
        As `hinf_norm` takes them.
    pk : Peak
        `peak_gain`'s peak of ``num/den`` over ``[0, ∞]``.

    Returns
    -------
    Peak
        ‖H‖∞ and its frequency [rad/s], as `hinf_norm` returns them.

    Raises
    ------
    Nothing: instability and improperness are the value ``inf``.
    """
    nums = num[None, :] if num.ndim == 1 else num
    stable = is_hurwitz(den)
    proper = jnp.all(poly.degree(nums) <= poly.degree(den))
    value = jnp.where(stable, jnp.where(proper, pk.value, jnp.inf), jnp.inf)
    freq = jnp.where(stable, jnp.where(proper, pk.frequency, jnp.inf), jnp.nan)
    return Peak(value=value, frequency=freq)


class Stationary(NamedTuple):
    """Interior stationary points of ``σ̄(H(jω))`` (padded; use ``valid``).

    frequency (n,) [rad/s], value (n,) = σ̄ there, curvature (n,) =
    ``d² log σ̄² / d(log ω)²`` (< 0: local maximum, > 0: local minimum), valid (n,).

    Parameters
    ----------
    frequency, value, curvature, valid : array (n,)
        As above.

    Raises
    ------
    Nothing.
    """

    frequency: Array
    value: Array
    curvature: Array
    valid: Array


@functools.partial(jax.jit, static_argnames="newton_steps")
def stationary_points(num: Array, den: Array, newton_steps: int = 8) -> Stationary:
    """Every ω > 0 with ``d σ̄(H(jω))/dω = 0``: resonances and anti-resonances.

    The candidates are the real positive roots of ``h = f'g - fg'`` (module
    docstring), refined by Newton steps on ``φ_u = d log σ̄² / d log ω = 0``
    (unguarded, so minima converge too; each step clipped to a factor e^±0.5).
    A candidate is valid if ``|φ_u|`` ends below 1e-6 and its root of h was
    (numerically) real; duplicates are marked invalid.

    Parameters
    ----------
    num : array (L,) or (r, L)
        Numerator(s), ascending, one padded length L with ``den``.
    den : array (L,)
        Denominator, ascending.
    newton_steps : int
        Newton steps of each candidate (default 8).

    Returns
    -------
    Stationary
        Padded frequency, value, curvature and valid arrays.

    Raises
    ------
    Nothing.
    """
    w_ref, ns, ds = _scaled(num, den)
    t, ok = _stationary_candidates(ns, ds)

    def newton(_, t):
        g1, g2 = _log_gain2_derivatives(ns, ds, t)
        step = jnp.clip(jnp.nan_to_num(-g1 / jnp.where(g2 == 0, 1.0, g2)), -0.5, 0.5)
        return t * jnp.exp(step)

    t = jax.lax.fori_loop(0, newton_steps, newton, jnp.where(ok, t, 1.0))
    g1, g2 = _log_gain2_derivatives(ns, ds, t)
    ok = ok & (jnp.abs(g1) < 1e-6) & jnp.isfinite(t)
    # one representative per cluster of equal frequencies
    same = jnp.abs(jnp.log(t[:, None] / t[None, :])) < 1e-7
    earlier = jnp.tril(same & ok[None, :] & ok[:, None], k=-1)
    ok = ok & ~jnp.any(earlier, axis=1)
    return Stationary(frequency=t * w_ref, value=jnp.sqrt(_gain2(ns, ds, t)), curvature=g2, valid=ok)
