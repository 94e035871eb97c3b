"""A periodic excitation: the random-phase multisine, and the periodic steady state it drives.

One period of L samples is the inverse DFT of a flat amplitude spectrum with random phases,

    r_n = c Σ_{k=1}^{⌈L/2⌉-1} cos(2π k n / L + φ_k),     φ_k ~ U[0, 2π),

scaled (c) to a standard deviation given; it is repeated over the record. Every DFT bin of a period
but DC (and the Nyquist bin) carries the same power, so the DFT of one period of a linear system in
its periodic steady state is Y_k = H(z_k) U_k exactly: a rectangular window over whole periods
leaks nothing (a Hann window would mix each bin with its neighbours).

The periodic steady state of ``x_{n+1} = F x_n + g r_n`` is the start x_0 that one period maps onto
itself: with x_L^0 the state after one period from rest, ``x_0 = (I - F^L)⁻¹ x_L^0`` (F stable).
"""

from __future__ import annotations

import numpy as np


def multisine(rng: np.random.Generator, period: int, periods: int, std: float) -> np.ndarray:
    """``periods`` repetitions of one random-phase multisine period of ``period`` samples (module
    docstring), of standard deviation ``std``: (period · periods,).

    Parameters
    ----------
    rng : numpy.random.Generator
        The phases' source.
    period : int
        Samples per period.
    periods : int
        Periods.
    std : float
        Standard deviation of the signal.

    Returns
    -------
    numpy.ndarray (period · periods,)
        The excitation.

    Raises
    ------
    Nothing.
    """
    bins = np.arange(1, (period + 1) // 2)
    spectrum = np.zeros(period // 2 + 1, dtype=complex)
    spectrum[bins] = np.exp(2j * np.pi * rng.random(bins.size))
    one = np.fft.irfft(spectrum, n=period)
    one *= std / np.sqrt(np.mean(one**2))
    return np.tile(one, periods)


def periodic_start(f: np.ndarray, x_after_one_period: np.ndarray, period: int) -> np.ndarray:
    """The start x_0 (d,) of the periodic steady state (module docstring) of the stable ``f`` (d, d), from
    the state (d,) one period of ``period`` samples leaves from rest.

    Parameters
    ----------
    f : numpy.ndarray (d, d)
        The stable discrete state matrix.
    x_after_one_period : numpy.ndarray (d,)
        The state one period leaves from rest.
    period : int
        Samples per period.

    Returns
    -------
    numpy.ndarray (d,)
        x_0 = (I − F^P)⁻¹ x_P.

    Raises
    ------
    numpy.linalg.LinAlgError
        F^P with an eigenvalue 1 (not stable).
    """
    return np.linalg.solve(np.eye(f.shape[0]) - np.linalg.matrix_power(f, period), x_after_one_period)
