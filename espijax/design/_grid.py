"""The surrogate's frequency responses on a fixed grid: one matrix product of precomputed powers of jω.

For a static grid ω_n [rad/s] and its geometric centre ω_s, the table

    P[k, :, n] = (Re, Im) of (j ω_n / ω_s)^k        (j^k = 1, j, -1, -j, ...)

is built once, in numpy, when the program is traced. A polynomial c (ascending, length L) is then

    c(jω_n) = Σ_k (c_k ω_s^k) P[k, :, n]

one real matrix product for every row at once (a matmul under vmap and reverse-mode autodiff, where
Horner is a scan of L complex steps per frequency). In exact arithmetic it is c(jω); in float64 its
relative error is Horner's, O(L ε Σ_k |c_k| |ω_n|^k / |c(jω_n)|), since both sum the same terms. The
gain of a row ``num/den`` is then ``½ (log Σ_i |num_i(jω)|² - log |den(jω)|²)``.

Range: ``|ω_n/ω_s|^k`` and ``ω_s^k`` stay inside float64 while ``(L - 1)·max_n |log10(ω_n/ω_s)|`` and
``(L - 1)·|log10 ω_s|`` are at most `MAX_DECADES`; a longer polynomial on a wider grid is evaluated as
`espijax.freqresp` does it (Horner in jω/ω_ref, reversed above |·| = 1: never overflows), so every
problem gets the same gains, only more slowly. The surrogate only proposes: every point it reaches is
judged by the exact certificate (`certify_design`).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..model import Rational
from ..response import freqresp

Array = jax.Array

__all__ = ["GridTable", "grid_table", "log_gain"]

#: decades of |ω/ω_s|^k (and of ω_s^k) the table may span: far inside float64's ±308
MAX_DECADES = 150.0
#: j^k: the real and the imaginary part, for k mod 4
_J_POWERS = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]])


class GridTable(NamedTuple):
    """A grid and, where the range allows, its table of scaled powers (module docstring).

    Parameters
    ----------
    omega : numpy.ndarray (n,)
        The grid [rad/s].
    scale : float
        ω_s, the grid's geometric centre [rad/s].
    powers : numpy.ndarray (L, 2, n) or None
        ``(Re, Im)`` of ``(jω_n/ω_s)^k``; None where the range does not allow it (Horner then).

    Raises
    ------
    Nothing.
    """

    omega: np.ndarray
    scale: float
    powers: np.ndarray | None


def grid_table(omega, length: int) -> GridTable:
    """The table of a concrete grid for polynomials of at most ``length`` coefficients.

    Parameters
    ----------
    omega : array_like (n,)
        Positive frequencies [rad/s], concrete.
    length : int
        The longest polynomial evaluated (coefficients).

    Returns
    -------
    GridTable
        The grid, ω_s and the powers (None outside `MAX_DECADES`).

    Raises
    ------
    Nothing: a grid is checked where it is made (`Band`, `tune`).
    """
    omega = np.asarray(omega, dtype=np.float64).reshape(-1)
    scale = float(np.exp(0.5 * (np.log(np.min(omega)) + np.log(np.max(omega)))))
    t = omega / scale
    spread = (length - 1) * max(float(np.max(np.abs(np.log10(t)))), abs(np.log10(scale)))
    if spread > MAX_DECADES:
        return GridTable(omega, scale, None)
    k = np.arange(length)
    powers = _J_POWERS[k % 4][:, :, None] * (t[None, None, :] ** k[:, None, None])
    return GridTable(omega, scale, powers)


def _abs2(c: Array, table: GridTable) -> Array:
    """``|c(jω_n)|²`` for every row of c (..., L): (..., n)."""
    L = c.shape[-1]
    scaled = c * table.scale ** np.arange(L)
    parts = jnp.einsum("...k,kcn->...cn", scaled, jnp.asarray(table.powers[:L]))
    return jnp.sum(parts**2, axis=-2)


def log_gain(row: Rational, table: GridTable) -> Array:
    """``log σ̄`` of a row on the table's grid: ``½ log Σ_i |num_i(jω)/den(jω)|²``, traceable.

    Parameters
    ----------
    row : Rational
        num (L,) or (r, L), den (L,), ascending; L at most the table's length.
    table : GridTable
        The grid (`grid_table`).

    Returns
    -------
    array (n,)
        log σ̄(ω_n) (natural log); ``-inf`` at a zero of every numerator, ``+inf`` at a pole.

    Raises
    ------
    Nothing: traceable, not checked.
    """
    num = row.num if row.num.ndim == 2 else row.num[None]
    if table.powers is None:  # out of the table's range: the overflow-free Horner of `freqresp`
        h = freqresp(Rational(num, row.den), jnp.asarray(table.omega))
        return 0.5 * jnp.log(jnp.sum(jnp.abs(h) ** 2, axis=0))
    return 0.5 * (jnp.log(jnp.sum(_abs2(num, table), axis=0)) - jnp.log(_abs2(row.den, table)))
