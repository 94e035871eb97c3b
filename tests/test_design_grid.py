"""The design surrogate's grid evaluation (`espijax.design._grid`) against mpmath at 40 digits.

Reference, independent of espijax's code: the rational evaluated at s = jω in mpmath (`mp.polyval`) from
its coefficients. The rationals are a loop-like one (a flexible joint's lightly damped resonance near
40 rad/s, a link mode at 7 rad/s, poles from 0.3 to 3000 rad/s: coefficients spanning about 30
decades), on the surrogate's default grid and on the thesis grid (the band's).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mpmath as mp
import numpy as np
import pytest

from espijax.design import DESIGN_GRID
from espijax.design._grid import grid_table, log_gain
from espijax.model import Rational
from espijax.response import THESIS_GRID

mp.mp.dps = 40


def _ascending(roots) -> np.ndarray:
    return np.real(np.poly(roots))[::-1].copy()


def _rational():
    """num (2, 12), den (12,), ascending: two channels over one denominator, like a goal's row."""
    pair = lambda w, zeta: [w * (-zeta + 1j * np.sqrt(1 - zeta**2)), w * (-zeta - 1j * np.sqrt(1 - zeta**2))]  # noqa: E731
    den = _ascending([*pair(40.0, 0.02), *pair(7.0, 0.3), -0.3, -3000.0, -100.0, -100.0, -100.0, -20.0, -5.0])
    n1 = _ascending([*pair(38.0, 0.05), -2.0, -150.0, -0.7])
    n2 = _ascending([*pair(41.0, 0.01), -9.0, -400.0, -60.0, -60.0, -1.0, 0.0])
    pad = lambda c: np.concatenate([c, np.zeros(12 - c.size)])  # noqa: E731
    return np.stack([pad(n1) * 1e3, pad(n2) * 7.5]), den


def _reference(num, den, omega) -> np.ndarray:
    """½ log Σ_i |num_i(jω)/den(jω)|² in mpmath."""
    out = []
    for w in omega:
        s = mp.mpc(0, w)
        ev = lambda c, s=s: mp.polyval([mp.mpf(float(x)) for x in c[::-1]], s)  # noqa: E731
        d = ev(den)
        out.append(float(0.5 * mp.log(sum(abs(ev(n) / d) ** 2 for n in num))))
    return np.array(out)


@pytest.mark.parametrize("grid", [DESIGN_GRID, THESIS_GRID], ids=["design", "thesis"])
def test_the_table_of_powers_is_the_rational_at_j_omega(grid):
    """The table's gains agree with mpmath to 1e-12 in log σ̄ (measured: 1e-14), one channel and a row
    of two, on every 7th grid point (the resonance's neighbourhood included)."""
    num, den = _rational()
    table = grid_table(grid, den.size)
    assert table.powers is not None  # inside the range: the matrix product, not the Horner fallback
    f = jax.jit(lambda n, d: log_gain(Rational(n, d), table))
    idx = np.arange(0, grid.size, 7)
    for rows in (num[:1], num):
        got = np.asarray(f(jnp.asarray(rows), jnp.asarray(den)))[idx]
        np.testing.assert_allclose(got, _reference(rows, den, grid[idx]), rtol=0, atol=1e-12)


def test_out_of_range_grids_are_evaluated_by_horner():
    """Where (L - 1)·decades exceeds the table's range the table is not built, and the gains are still
    mpmath's (the overflow-free Horner of `freqresp`)."""
    num, den = _rational()
    grid = np.logspace(-3, 6, 40)
    table = grid_table(grid, 40)  # 39 × 4.5 decades: beyond MAX_DECADES
    assert table.powers is None
    got = np.asarray(jax.jit(lambda n, d: log_gain(Rational(n, d), table))(jnp.asarray(num), jnp.asarray(den)))
    np.testing.assert_allclose(got, _reference(num, den, grid), rtol=0, atol=1e-12)
