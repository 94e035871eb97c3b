"""The record fit of a time series: the plant and the record's transient, fitted on the DFT of the
whole record.

H1 averages windowed segments, which biases it near a lightly damped resonance (leakage) and
leaves out the lowest bins, where the frictions show. The DFT of the whole record,
``U_k = Σ_n u_n z_k⁻ⁿ`` with ``z_k = e^{jω_k T}``, ``ω_k = 2πk/(NT)``, of the sampled plant
(`sampled_plant_responses`) satisfies *exactly*, since ``z_kᴺ = 1``,

    X_k = (z_k I - Φ)⁻¹ (γ(z_k) U_k + z_k Δx),

with ``Δx = x_0 - x_N`` (for foh plus ``Γ1 (u_N - u_0)``): the difference of the record's first
and last states, the transient that leaks into every bin of a non-periodic record. It is four
more real unknowns, fitted with the plant. For continuous data (hold none) the same holds for the
Fourier integral, which the DFT approximates below the Nyquist frequency:
``z → jω, Φ → A, γ → b, z Δx → Δx``.

Residuals, real and imaginary parts, for each measured output y ∈ {q, θ} and bin k = 1 … k_max
(``ω_k ≤ max_frequency``)::

    r_{y,k} = (Y_{y,k} - X_{y,k}) / σ_y

the output-error form: the maximum-likelihood estimate for white sensor noise on y with u known.
σ_y is estimated in two passes: the RMS of |Y_y| first (scale-free), then the RMS of y's
residual after the first pass. Start points: the best `RECORD_STARTS` end points of the H1 fit,
with Δx from the linear least squares at that plant. The solver is `levenberg_marquardt`; the
standard errors are ``σ² (JᵀJ)⁻¹`` over the plant and Δx, ``σ² = ‖r‖²/(n - p)``, which is right
for white noise; coloured noise leaves the estimate consistent and the standard errors approximate.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .._aot import kernel
from ._adequacy import FIRST_LAG, Adequacy, whiteness
from ._data import OUTPUTS, TimeSeries
from ._lm import RUN_DOMINATED, levenberg_marquardt
from ._model import at_bins, bin_powers, bucket_size, hold_coefficients, hold_flags, physical, responses_on_grid

#: the H1 fit's end points the record fit starts from, and its iterations per start
RECORD_STARTS = 2
ITERATIONS = 200


class RecordSpectra(NamedTuple):
    """The record's DFT over the bins fitted: ``omega`` (N,) [rad/s], ``u`` (N,), ``y`` (2, N)
    (q, θ; zeros where not measured), ``present`` (2,), the sample ``period`` [s] and the hold.

    Parameters
    ----------
    omega : numpy.ndarray (N,)
        The bins [rad/s].
    u : numpy.ndarray (N,)
        The input's DFT.
    y : numpy.ndarray (2, N)
        The outputs' DFTs.
    present : numpy.ndarray (2,)
        Which outputs were measured.
    period : float
        The sample period [s].
    hold : str
        The hold.

    Raises
    ------
    Nothing.
    """

    omega: np.ndarray
    u: np.ndarray
    y: np.ndarray
    present: np.ndarray
    period: float
    hold: str


class RecordFit(NamedTuple):
    """The record fit's plant ``params`` (6,), standard errors ``stderr`` (6,; 0 where not fitted),
    its cost ‖r‖², the real residuals n, the bins, the plant's ``responses`` (2, M) of q and θ at
    the frequencies asked for, each output's residual RMS ``sigma`` (2,; the noise estimate σ̂_y,
    per real part of a bin, 0 where not measured), the ``score`` ``Σ_y n_y log σ̂_y²`` and the
    whiteness test of the normalised residuals (`whiteness`, lags from 1: the bins are independent).

    Parameters
    ----------
    params, stderr : numpy.ndarray (6,)
        The plant and its standard errors.
    cost : float
        ‖r‖².
    residuals : int
        Real residuals n.
    bins : int
        Bins fitted.
    responses : numpy.ndarray (2, M)
        The fitted plant's q/u, θ/u.
    sigma : numpy.ndarray (2,)
        Each output's σ̂_y.
    score : float
        Σ_y n_y log σ̂_y² (lower is better).
    adequacy : Adequacy or None
        The whiteness test of the normalised residuals.

    Raises
    ------
    Nothing.
    """

    params: np.ndarray
    stderr: np.ndarray
    cost: float
    residuals: int
    bins: int
    responses: np.ndarray
    sigma: np.ndarray
    score: float
    adequacy: Adequacy


def record_spectra(series: TimeSeries, hold: str) -> RecordSpectra:
    """The DFT of the whole record over the bins 1 … k_max with ``ω_k ≤ series.max_frequency``, for
    the record's ``hold`` (one of `HOLDS`).

    Parameters
    ----------
    series : TimeSeries
        The record.
    hold : str
        "zoh", "foh" or "none".

    Returns
    -------
    RecordSpectra
        The DFT over the bins.

    Raises
    ------
    Nothing: the series was checked when it was read.
    """
    n = series.u.size
    omega = 2.0 * np.pi * np.fft.rfftfreq(n, 1.0 / series.rate)
    keep = (omega > 0) & (omega <= series.max_frequency)
    u = np.fft.rfft(series.u)[keep]
    present = np.array([y in series.outputs for y in OUTPUTS])
    y = np.stack([np.fft.rfft(series.outputs[o])[keep] if o in series.outputs else np.zeros(u.size) for o in OUTPUTS])
    return RecordSpectra(omega[keep], u, y.astype(complex), present, 1.0 / series.rate, hold)


def _terms(p, powers, z, u, period, flags):
    """The forced response ``C (zI - Φ)⁻¹ γ U`` (2, N) and the transient basis ``C (zI - Φ)⁻¹ z`` (2, N, 4)
    of q and θ (module docstring) at the bins (`bin_powers`), from the plant's polynomials in ξ
    (`hold_coefficients`: the basis is scaled by T, which Δx absorbs); for a continuous record
    ``C (jωI - A)⁻¹ b U`` and ``C (jωI - A)⁻¹``."""
    den, forced, transient = hold_coefficients(p, period, flags)
    d = at_bins(powers, den)
    basis = jnp.moveaxis(at_bins(powers, transient), 0, 1) * (z / d)[None, :, None]
    return (at_bins(powers, forced) * (u / d)[:, None]).T, basis


def _coefficients(z, fitted, fixed, logged, period, hold):
    """The record model's polynomials in ξ at z (10,): the plant and Δx (module docstring), (5, 5): the
    columns den, forced q, θ, transient q, θ (`hold_coefficients`, Δx contracted before the bins)."""
    p = physical(z[:6], fitted, fixed, logged)
    den, forced, transient = hold_coefficients(p, period, hold)
    return jnp.concatenate([den[:, None], forced, transient @ z[6:]], axis=1)


def _linearised(z, fitted, fixed, logged, powers, zb, u, y, w, period, hold):
    """The record's weighted residuals (module docstring) at z (10,) and their Jacobian (n, 10), ``w`` (2, N) each
    output's 1/σ_y at each bin (0 where not measured, and at a bin that pads the record to its bucket). The model
    ``X_y/D = (F_y U + T_y z)/D`` is one product of ξ's powers P with the polynomials of `_coefficients`
    (`at_bins`); its derivative is in closed form over the bins,

        D ∂(X_y/D)/∂z_j = Σ_k (P_k U ∂F_yk/∂z_j + P_k z ∂T_yk/∂z_j - P_k (X_y/D) ∂D_k/∂z_j),

    one product of the bins' (N, 15) terms with the polynomials' derivatives (15, 10) per output: only the
    polynomials' 25 numbers are differentiated (forward mode), not each bin's complex arithmetic."""
    coefficients = lambda z: _coefficients(z, fitted, fixed, logged, period, hold)  # noqa: E731
    c, dc = coefficients(z), jax.jacfwd(coefficients)(z)  # (5, 5), (5, 5, 10)
    v = at_bins(powers, c)  # (N, 5): den, forced q, θ, transient q, θ
    model = (v[:, 1:3] * u[:, None] + v[:, 3:5] * zb[:, None]) / v[:, :1]
    e = (y - model.T) * w
    scale = -w.T / v[:, :1]  # (N, 2): e's derivative is -w ∂(X_y/D)
    driven = (powers * u[:, None], powers * zb[:, None])  # data (P_k U, P_k z): hoisted out of the iterations
    de = []
    for k in range(2):
        terms = jnp.concatenate([*driven, powers * model[:, k : k + 1]], axis=1)  # (N, 15)
        derivatives = jnp.concatenate([dc[:, 1 + k], dc[:, 3 + k], -dc[:, 0]])  # (15, 10)
        de.append((terms.real @ derivatives + 1j * (terms.imag @ derivatives)) * scale[:, k : k + 1])
    de = jnp.stack(de)  # (2, N, 10)
    r = jnp.concatenate([e.real, e.imag], axis=1).reshape(-1)
    return r, jnp.concatenate([de.real, de.imag], axis=1).reshape(-1, z.shape[0])


def _transient(p, powers, zb, u, y, w, period, hold):
    """Δx (4,) of the linear least squares at the plant p (6,), the bins weighted by ``w`` (2, N)."""
    forced, basis = _terms(p, powers, zb, u, period, hold)
    e = ((y - forced) * w).reshape(-1)
    a = (basis * w[:, :, None]).reshape(-1, 4)
    return jnp.linalg.lstsq(jnp.concatenate([a.real, a.imag]), jnp.concatenate([e.real, e.imag]))[0]


@kernel(cpu_options=RUN_DOMINATED)
def _record_lm(coords, fitted, fixed, logged, omega, u, y, w, period, hold):
    """`levenberg_marquardt` from each start (S, 6) in plant coordinates, with its Δx (`_transient`).

    Returns the end points (S, 10) and costs (S,), and at the best one the plant (6,), the residuals
    (n,) and their Jacobian (n, 10) (the solver's, carried): one compiled program for the whole pass."""
    powers, zb = bin_powers(omega, period, hold)  # data: once, outside the iterations
    args = (powers, zb, u, y, w, period, hold)
    lin = lambda z: _linearised(z, fitted, fixed, logged, *args)  # noqa: E731
    free = jnp.concatenate([fitted, jnp.ones(4, bool)])
    projected = jnp.concatenate([~logged, jnp.zeros(4, bool)])
    p0 = jax.vmap(lambda c: physical(c, fitted, fixed, logged))(coords)
    dx = jax.vmap(lambda p: _transient(p, *args))(p0)
    z_end, costs, _, r, J = jax.vmap(lambda z: levenberg_marquardt(lin, z, free, projected, ITERATIONS))(
        jnp.concatenate([coords, dx], axis=1)
    )
    best = jnp.argmin(jnp.where(jnp.isnan(costs), jnp.inf, costs))
    return z_end, costs, physical(z_end[best, :6], fitted, fixed, logged), r[best], J[best]


def fit_record(
    spectra: RecordSpectra,
    starts: np.ndarray,
    fitted: np.ndarray,
    fixed: np.ndarray,
    model_omega: np.ndarray | None = None,
) -> RecordFit:
    """The record fit (module docstring) from the start plants ``starts`` (S, 6); ``fitted`` (6,) bool,
    ``fixed`` (6,) the values of the others; the fitted plant's responses are given at ``model_omega``
    (M,) [rad/s] (default: the record's bins).

    Parameters
    ----------
    spectra : RecordSpectra
        The record's DFT (`record_spectra`).
    starts : numpy.ndarray (S, 6)
        The start plants.
    fitted : numpy.ndarray (6,) of bool
        Which parameters are fitted.
    fixed : numpy.ndarray (6,)
        The others' values.
    model_omega : numpy.ndarray or None
        Where the fitted plant's responses are given [rad/s] (None: the bins).

    Returns
    -------
    RecordFit
        The best start's fit.

    Raises
    ------
    Nothing.
    """
    logged = np.arange(6) < 3
    bins = int(spectra.omega.size)
    # numpy, not jnp.asarray: an eager JAX operation compiles a program of its own per shape; the bins padded
    # to their bucket (`bucket_size`: weight 0, the last bin's frequency, no input), so that records of nearby
    # lengths share one program; the padding's residuals and Jacobian rows are exactly 0 and are cut off
    pad = bucket_size(bins) - bins
    masks = tuple(np.asarray(a) for a in (fitted, fixed, logged))
    data = (
        np.concatenate([spectra.omega, np.full(pad, spectra.omega[-1])]),
        np.concatenate([spectra.u, np.zeros(pad, complex)]),
        np.concatenate([spectra.y, np.zeros((2, pad), complex)], axis=1),
    )
    valid = np.concatenate([np.ones(bins), np.zeros(pad)])
    period, hold = np.float64(spectra.period), hold_flags(spectra.hold)
    # pass 1: σ_y from the data's scale; pass 2: from pass 1's residual of each output
    rms = np.sqrt(np.mean(np.abs(spectra.y) ** 2, axis=1))
    inv_sigma = np.where(spectra.present & (rms > 0), 1.0 / np.where(rms > 0, rms, 1.0), 0.0)
    coords = np.where(logged, np.log(np.maximum(starts, 1e-300)), starts)
    for first in (True, False):
        out = _record_lm(coords, *masks, *data, inv_sigma[:, None] * valid, period, hold)
        z_end, p, r, J = (np.asarray(a) for a in (out[0], *out[2:]))
        r, J = r.reshape(2, 2, -1)[..., :bins].reshape(-1), J.reshape(2, 2, -1, 10)[:, :, :bins].reshape(-1, 10)
        if first:  # σ_y = RMS of y's residual (r is e/σ_y: rescaled by the σ_y used)
            sigma = np.sqrt(np.mean(r.reshape(2, -1) ** 2, axis=1)) / np.where(inv_sigma > 0, inv_sigma, 1.0)
            inv_sigma = np.where(spectra.present & (sigma > 0), 1.0 / np.where(sigma > 0, sigma, 1.0), 0.0)
            coords = z_end[:, :6]
    free = np.concatenate([fitted, np.ones(4, bool)])
    J = J[:, free]  # an output not measured has zero rows: no effect on JᵀJ
    n = 2 * spectra.omega.size * int(spectra.present.sum())
    cov = float(r @ r) / max(n - int(free.sum()), 1) * np.linalg.pinv(J.T @ J)
    se_free = np.sqrt(np.maximum(np.diag(cov), 0.0))
    se = np.zeros(6)
    se[fitted] = se_free[: int(fitted.sum())]
    used = np.where(inv_sigma > 0, inv_sigma, 1.0)
    sigma = np.where(spectra.present, np.sqrt(np.mean(r.reshape(2, -1) ** 2, axis=1)) / used, 0.0)
    # an exact fit (σ̂ = 0) scores lowest, not 0
    score = float(np.sum(np.where(spectra.present, r.size / 2 * np.log(np.maximum(sigma, 1e-300) ** 2), 0.0)))
    parts = r.reshape(2, 2, bins)  # (output, real/imaginary, bin)
    adequacy = whiteness([part for y in range(2) if spectra.present[y] for part in parts[y]], FIRST_LAG["record"])
    model = responses_on_grid(p, spectra.omega if model_omega is None else model_omega, spectra.period, spectra.hold)
    return RecordFit(p, np.where(logged, p * se, se), float(r @ r), n, bins, model, sigma, score, adequacy)
