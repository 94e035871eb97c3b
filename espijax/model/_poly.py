"""Polynomials as fixed-length coefficient arrays.

Convention: a polynomial ``p(s) = sum_k c[k] s**k`` is stored as the array
``c`` in *ascending* powers, padded with exact zeros to a static length.
Padding keeps every shape static, so one jitted/vmapped kernel serves every
ESπ variant; the effective degree is a traced quantity (`degree`).

Products are computed as Toeplitz mat-vecs rather than FFT convolutions, so a
coefficient that is structurally zero stays *exactly* zero (properness is
decided by exact comparisons with 0).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

Array = jax.Array


def stack(*coeffs) -> Array:
    """Ascending coefficient array from scalars ``c0, c1, ...`` (float64; exact zeros stay exact)."""
    return jnp.stack([jnp.asarray(c, dtype=jnp.float64) for c in coeffs])


def pad(c: Array, length: int) -> Array:
    """Pad (with exact zeros) or check ``c[..., :]`` to ``length`` coefficients."""
    c = jnp.asarray(c)
    n = c.shape[-1]
    if n > length:
        raise ValueError(f"polynomial of length {n} does not fit in {length}")
    widths = [(0, 0, 0)] * (c.ndim - 1) + [(0, length - n, 0)]
    return jax.lax.pad(c, jnp.zeros((), c.dtype), widths)  # one primitive (jnp.pad traces several)


def mul(a: Array, b: Array, length: int | None = None) -> Array:
    """Product ``a(s) b(s)``; shapes (la,), (lb,) -> (length or la+lb-1,).

    ``c[k] = sum_i a[i] b[k-i]`` as a Toeplitz mat-vec: zeros stay exact.
    """
    a = jnp.asarray(a)
    b = jnp.asarray(b)
    la, lb = a.shape[-1], b.shape[-1]
    lc = la + lb - 1
    k = np.arange(lc)[:, None] - np.arange(la)[None, :]  # static: the index work is done here, not traced
    toeplitz = jnp.where((k >= 0) & (k < lb), b[..., np.clip(k, 0, lb - 1)], 0.0)
    c = jnp.einsum("...ki,...i->...k", toeplitz, a)
    if length is None:
        return c
    if length < lc:
        return c[..., :length]
    return pad(c, length)


def mul_all(*factors: Array, length: int | None = None) -> Array:
    """Product of several polynomials."""
    out = factors[0]
    for f in factors[1:]:
        out = mul(out, f)
    return out if length is None else fit(out, length)


def fit(c: Array, length: int) -> Array:
    """Pad or truncate to ``length``; truncation is only used where the dropped
    coefficients are structurally zero."""
    n = c.shape[-1]
    return pad(c, length) if n <= length else c[..., :length]


def add(*polys: Array, length: int | None = None) -> Array:
    """Sum of polynomials of possibly different lengths."""
    n = max(p.shape[-1] for p in polys) if length is None else length
    return sum(fit(jnp.asarray(p), n) for p in polys)


def degree(c: Array) -> Array:
    """Effective degree: the largest k with ``c[k] != 0`` (-1 for the zero polynomial)."""
    nz = c != 0
    idx = jnp.arange(c.shape[-1])
    return jnp.max(jnp.where(nz, idx, -1), axis=-1)


def leading(c: Array) -> Array:
    """Leading coefficient ``c[degree(c)]`` (0 for the zero polynomial)."""
    d = jnp.maximum(degree(c), 0)
    return jnp.take_along_axis(c, d[..., None], axis=-1)[..., 0]


def scale_variable(c: Array, omega_ref: Array) -> Array:
    """Coefficients of ``p(omega_ref * t)`` in ``t``: ``c[k] * omega_ref**k``."""
    k = jnp.arange(c.shape[-1])
    return c * jnp.asarray(omega_ref)[..., None] ** k


def horner(c: Array, z: Array) -> Array:
    """``sum_k c[k] z**k`` by Horner's rule; c (L,), z (...) -> (...)."""
    z = jnp.asarray(z)
    acc0 = jnp.zeros(z.shape, dtype=jnp.result_type(c, z))
    # a scan keeps the compiled graph small (this sits inside Newton loops)
    acc, _ = jax.lax.scan(lambda acc, ck: (acc * z + ck, None), acc0, c[::-1])
    return acc


def ratio(num: Array, den: Array, s: Array) -> Array:
    """Overflow-free evaluation of ``num(s) / den(s)`` for complex ``s``.

    num and den share one padded length L. For ``|s| <= 1`` both are evaluated
    by Horner in ``s``; for ``|s| > 1`` by Horner of the reversed polynomials in
    ``u = 1/s``: ``num(s)/den(s) = rev(num)(u) / rev(den)(u)`` (the common factor
    ``s**(L-1)`` cancels). Each branch only ever multiplies by numbers of modulus
    <= 1, so no power of s can overflow, and the relative error is Horner's,
    ``O(L eps sum|c_k||s|^k / |p(s)|)``. Scale s beforehand (`scale_variable`)
    so that the split ``|s| = 1`` falls in the middle of the dynamics.
    """
    return ratios(num[None, :], den, s)[0]


def ratios(nums: Array, den: Array, s: Array) -> Array:
    """`ratio` of every row of ``nums`` (R, L) over one ``den`` (L,) at s (...) -> (R, ...).

    The same arithmetic as ``vmap(ratio)``, but ``den`` is evaluated once and the
    rows share one Horner scan: one small program however many rows there are.
    """
    if nums.shape[-1] != den.shape[-1]:
        raise ValueError("num and den must have the same padded length")
    s = jnp.asarray(s)
    small = jnp.abs(s) <= 1.0
    s_in = jnp.where(small, s, 0.0)
    u_in = jnp.where(small, 0.0, 1.0 / jnp.where(small, 1.0, s))
    # the branch not taken may divide by zero (a padded leading 0 at u = 0, or a
    # root at s = 0): give it a safe denominator so gradients stay finite
    den_f = jnp.where(small, horner(den, s_in), 1.0)
    den_b = jnp.where(small, 1.0, horner(den[..., ::-1], u_in))
    expand = (slice(None),) + (None,) * s.ndim

    def rows(c, z):  # Horner of each row of c (R, L) at z (...) -> (R, ...)
        acc0 = jnp.zeros(c.shape[:1] + z.shape, dtype=jnp.result_type(c, z))
        acc, _ = jax.lax.scan(lambda acc, ck: (acc * z + ck[expand], None), acc0, c.T[::-1])
        return acc

    forward = rows(nums, s_in) / den_f
    backward = rows(nums[:, ::-1], u_in) / den_b
    return jnp.where(small, forward, backward)


def limit_at_infinity(num: Array, den: Array) -> Array:
    """``lim_{|s|->inf} |num(s)/den(s)|``: 0, ``|lead ratio|`` or ``inf``.

    Decided exactly from the effective degrees.
    """
    dn, dd = degree(num), degree(den)
    lead = jnp.abs(leading(num)) / jnp.abs(jnp.where(dd >= 0, leading(den), 1.0))
    return jnp.where(dn > dd, jnp.inf, jnp.where(dn == dd, lead, 0.0))


def even_odd_parts(c: Array) -> tuple[Array, Array]:
    """Split ``p(j w) = E(x) + j w O(x)`` with ``x = w**2``.

    ``E[i] = (-1)**i c[2i]`` and ``O[i] = (-1)**i c[2i+1]``; c (..., L) ->
    E, O of length ceil(L/2) each (zero-padded).
    """
    L = c.shape[-1]
    half = (L + 1) // 2
    cp = pad(c, 2 * half)
    sign = (-1.0) ** np.arange(half)  # static
    return cp[..., 0::2] * sign, cp[..., 1::2] * sign


def abs2_in_x(c: Array) -> Array:
    """Coefficients in ``x = w**2`` of ``|p(j w)|**2 = E(x)**2 + x O(x)**2``.

    c (..., L) -> (..., L); the result has degree <= L - 1 in x.
    """
    L = c.shape[-1]
    e, o = even_odd_parts(c)
    e2 = mul(e, e)
    xo2 = jnp.concatenate([jnp.zeros(o.shape[:-1] + (1,)), mul(o, o)], axis=-1)
    return add(e2, xo2, length=L)


def derivative(c: Array) -> Array:
    """Coefficients of ``p'(x)`` (same padded length, last entry 0)."""
    k = jnp.arange(1, c.shape[-1])
    return pad(c[..., 1:] * k, c.shape[-1])


def roots(c: Array) -> tuple[Array, Array]:
    """All roots of ``p`` (dynamic degree n) in a static-size array.

    Returns ``(r, valid)``, both of shape (L-1,): ``r[valid]`` are the n roots.
    Roots at 0 are divided out first (and reported as exact zeros); the
    companion matrix of the remaining normalised polynomial sits in the leading
    block of an (L-1) x (L-1) matrix whose trailing block is ``-I``
    (placeholders, masked by ``valid``). Eigenvalues come from LAPACK's balanced
    QR via ``jnp.linalg.eigvals`` (CPU).
    """
    L = c.shape[-1]
    m = L - 1
    idx = jnp.arange(L)
    nz = c != 0
    low = jnp.min(jnp.where(nz, idx, L))
    low = jnp.where(low >= L, 0, low)
    shifted = jnp.where(idx < L - low, jnp.roll(c, -low), 0.0)
    n = degree(shifted)
    lead = jnp.take(shifted, jnp.maximum(n, 0))
    monic = shifted / jnp.where(lead == 0, 1.0, lead)
    i = jnp.arange(m)[:, None]
    j = jnp.arange(m)[None, :]
    a = jnp.where((i == j + 1) & (i < n), 1.0, 0.0)
    a = jnp.where((j == n - 1) & (i < n), -monic[jnp.clip(i, 0, m - 1)], a)
    a = jnp.where((i == j) & (i >= n), -1.0, a)
    r = jnp.linalg.eigvals(a)
    k = jnp.arange(m)
    zero_slot = (k >= n) & (k < n + low)
    r = jnp.where(zero_slot, 0.0 + 0.0j, r)
    return r, k < n + low
