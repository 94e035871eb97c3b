"""Frequency-response estimation from measured signals (Section 2.6): H1 and coherence.

For an excitation e and a response a cut into N segments of L samples, each
multiplied by a window w and transformed (E_n = FFT(w e_n), A_n = FFT(w a_n)):

    H1(ω)  = Σ_n A_n E_n* / Σ_n E_n E_n*                                (2.23)
    γ²(ω)  = |Σ_n A_n E_n*|² / (Σ_n A_n A_n* · Σ_n E_n E_n*)            (2.24)

Windows over a segment of L samples, n = 0 … L-1:

    Hann          w_H(n) = 0.5 (1 - cos(2π n / L))                       (2.25)
    exponential   w_E(n) = exp(-n / (L τ))                               (2.26)

(2.25) is the periodic form: its n = L end point, 0, is the n = 0 point of the
next segment. The thesis used Hann windows for noise and exponential windows
for impacts. With N = 1 segment γ² ≡ 1 whatever the data (Cauchy–Schwarz is an
equality for one term), which is why coherence needs averaging.

Plain numpy: the estimator works on measured or simulated data, outside JAX.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .._errors import InputError


def hann(length: int) -> np.ndarray:
    """Periodic Hann window (2.25) of ``length`` samples.

    Parameters
    ----------
    length : int
        Samples.

    Returns
    -------
    numpy.ndarray (length,)
        0.5 (1 − cos(2π n/length)).

    Raises
    ------
    Nothing.
    """
    n = np.arange(length)
    return 0.5 * (1.0 - np.cos(2.0 * np.pi * n / length))


def exponential(length: int, tau: float) -> np.ndarray:
    """Exponential window (2.26) ``exp(-n / (length τ))``; τ is a fraction of the segment.

    Parameters
    ----------
    length : int
        Samples.
    tau : float
        The time constant as a fraction of the segment, > 0.

    Returns
    -------
    numpy.ndarray (length,)
        The window.

    Raises
    ------
    InputError
        A non-positive ``tau``.
    """
    if not tau > 0:
        raise InputError(f"exponential window: tau must be positive, got {tau!r}")
    n = np.arange(length)
    return np.exp(-n / (length * tau))


class FRFEstimate(NamedTuple):
    """H1 estimate: ``omega`` [rad/s] (L//2+1,), ``h1`` complex, ``coherence`` in [0, 1], ``segments`` N.

    Parameters
    ----------
    omega : numpy.ndarray
        The bins [rad/s].
    h1 : numpy.ndarray
        The complex H1 estimate.
    coherence : numpy.ndarray
        γ² in [0, 1].
    segments : int
        The segments averaged.

    Raises
    ------
    Nothing.
    """

    omega: np.ndarray
    h1: np.ndarray
    coherence: np.ndarray
    segments: int


def h1_estimate(
    excitation: np.ndarray,
    response: np.ndarray,
    rate: float,
    segment: int,
    window: np.ndarray | None = None,
    overlap: float = 0.0,
) -> FRFEstimate:
    """H1 (2.23) and coherence (2.24) of ``response/excitation`` sampled at ``rate`` [Hz].

    Segments of ``segment`` samples, advanced by ``segment·(1 - overlap)``;
    ``window`` defaults to `hann`. Frequencies are the FFT bins ``2π k rate / L``.

    H1 = Ĝ_ue/Ĝ_ee (averaged cross- over auto-spectrum), γ² = |Ĝ_ue|²/(Ĝ_ee Ĝ_uu).

    Parameters
    ----------
    excitation, response : numpy.ndarray (n,)
        The two signals, sampled together.
    rate : float
        Their sampling rate [Hz].
    segment : int
        Samples per segment, 2..n.
    window : numpy.ndarray or None
        The window (``segment`` samples; None: `hann`).
    overlap : float
        The segments' overlap in [0, 1) (default 0).

    Returns
    -------
    FRFEstimate
        The bins, H1, γ² and the segment count.

    Raises
    ------
    InputError
        Signals not 1-D of one length, a segment out of range, a window of the wrong length, an overlap outside
        [0, 1).
    """
    e = np.asarray(excitation, dtype=float)
    a = np.asarray(response, dtype=float)
    if e.shape != a.shape or e.ndim != 1:
        raise InputError(f"excitation and response must be 1-D of equal length, got {e.shape} and {a.shape}")
    if not 0 <= overlap < 1:
        raise InputError(f"overlap must be in [0, 1), got {overlap!r}")
    if segment < 2 or segment > e.size:
        raise InputError(f"segment must be between 2 and the signal length {e.size}, got {segment}")
    w = hann(segment) if window is None else np.asarray(window, dtype=float)
    if w.shape != (segment,):
        raise InputError(f"window must have {segment} samples, got {w.shape}")
    step = max(1, int(round(segment * (1.0 - overlap))))
    starts = np.arange(0, e.size - segment + 1, step)
    E = np.fft.rfft(np.stack([w * e[k : k + segment] for k in starts]), axis=1)
    A = np.fft.rfft(np.stack([w * a[k : k + segment] for k in starts]), axis=1)
    cross = np.sum(A * np.conj(E), axis=0)
    auto_e = np.sum(np.abs(E) ** 2, axis=0)
    auto_a = np.sum(np.abs(A) ** 2, axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        h1 = cross / auto_e
        coherence = np.abs(cross) ** 2 / (auto_a * auto_e)
    omega = 2.0 * np.pi * np.fft.rfftfreq(segment, d=1.0 / rate)
    return FRFEstimate(omega, h1, np.clip(coherence, 0.0, 1.0), int(starts.size))
