"""The model-adequacy test of a fit: are its normalised residuals white over frequency?

A model that fits leaves residuals that are noise: independent from bin to bin. A wrong model (a
wrong hold, a missing damper, H1's leakage bias at a lightly damped resonance) leaves a smooth,
systematic residual that neighbouring bins share. The test is Ljung–Box's portmanteau on each
residual series e (n,) ordered by frequency (each measured output's real and imaginary parts)::

    ρ_k = Σ_i e_i e_{i+k} / Σ_i e_i²,       Q = n (n + 2) Σ_{k ∈ lags} ρ_k² / (n - k),

summed over the series: under the hypothesis that the model fits, Q ~ χ²(|lags| · series)
asymptotically (the residuals of independent bins; the few fitted parameters take a negligible
number of degrees of freedom from n ~ 10³ bins). ρ is not centred: a constant offset is a misfit too.

The lags start past the estimator's own correlation between bins: 1 for the record fit (the DFT
of the whole record, whose bins are independent for white sensor noise), 3 for an H1 estimate
(a Hann window spreads each bin over its two neighbours, correlating the errors of bins one and
two apart; bins three apart share nothing). The model is called adequate where the p-value
``P(χ² ≥ Q)`` is at least `LEVEL`; below it, the standard errors, which assume a fitting model,
do not describe the parameters' error.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

#: the test's level: a fitting model is called inadequate in 1 % of records
LEVEL = 0.01
#: the lags tested: `LAGS` of them from the first (1 for independent bins, 3 for H1 of Hann windows)
LAGS = 10
FIRST_LAG = {"record": 1, "h1": 3}


class Adequacy(NamedTuple):
    """The whiteness test of a fit's residuals: Ljung–Box ``statistic`` Q, its degrees of freedom
    ``dof``, the ``p_value`` P(χ²(dof) ≥ Q), ``adequate`` (p ≥ `LEVEL`), the ``lags`` tested
    (first, last) and the residual ``series`` summed.

    Parameters
    ----------
    statistic : float
        The Ljung–Box Q.
    dof : int
        Its degrees of freedom.
    p_value : float
        P(χ²(dof) ≥ Q).
    adequate : bool
        p ≥ `LEVEL`.
    lags : tuple of int
        The first and last lag tested.
    series : int
        The residual series summed.

    Raises
    ------
    Nothing.
    """

    statistic: float
    dof: int
    p_value: float
    adequate: bool
    lags: tuple[int, int]
    series: int

    def as_dict(self) -> dict:
        """The JSON form (``adequacy`` of identify's output)."""
        return {
            "test": "Ljung-Box whiteness of the normalised residuals over frequency",
            "statistic": self.statistic,
            "dof": self.dof,
            "p_value": self.p_value,
            "level": LEVEL,
            "adequate": self.adequate,
            "lags": list(self.lags),
            "series": self.series,
        }


def chi2_sf_even(x: float, dof: int) -> float:
    """``P(χ²(dof) ≥ x)`` for an even ``dof`` = 2m: ``e^{-x/2} Σ_{i<m} (x/2)^i / i!`` (exact), summed
    in logarithms so that no term overflows; 0.0 where it underflows.

    Parameters
    ----------
    x : float
        The statistic.
    dof : int
        Degrees of freedom, positive and even.

    Returns
    -------
    float
        The upper tail probability in [0, 1].

    Raises
    ------
    ValueError
        A dof that is not positive and even.
    """
    if dof <= 0 or dof % 2:
        raise ValueError(f"dof must be a positive even number, got {dof}")
    if x <= 0:
        return 1.0
    h = x / 2.0
    logs = [-h + i * math.log(h) - math.lgamma(i + 1) for i in range(dof // 2)]
    top = max(logs)
    return min(1.0, math.exp(top) * sum(math.exp(v - top) for v in logs))


def whiteness(series: list[np.ndarray], first_lag: int) -> Adequacy:
    """The Ljung–Box test (module docstring) of ``series`` (each (n_j,), ordered by frequency) at the
    `LAGS` lags from ``first_lag``. A series too short for the lags (n ≤ last lag + 1) or all zero
    (an exact fit) adds nothing.

    Parameters
    ----------
    series : list of numpy.ndarray
        Normalised residual series, each ordered by frequency.
    first_lag : int
        The first lag tested (`FIRST_LAG`: 1 for independent bins, 3 for H1 of Hann windows).

    Returns
    -------
    Adequacy
        Q, its dof, the p-value and the verdict.

    Raises
    ------
    Nothing.
    """
    lags = np.arange(first_lag, first_lag + LAGS)
    q, used = 0.0, 0
    for e in series:
        e = np.asarray(e, dtype=float)
        n, energy = e.size, float(e @ e)
        if n <= lags[-1] + 1 or energy == 0.0:
            continue
        rho = np.array([e[:-k] @ e[k:] for k in lags]) / energy
        q += float(n * (n + 2) * np.sum(rho**2 / (n - lags)))
        used += 1
    dof = LAGS * used
    p = chi2_sf_even(q, dof) if dof else 1.0
    return Adequacy(q, dof, p, p >= LEVEL, (int(lags[0]), int(lags[-1])), used)
