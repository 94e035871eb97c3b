"""The plant fitted to measured responses: weighted least squares on the complex logarithm
(``method="h1"``), refined for a time series on the whole record (``method="record"``, `fit_record`).

Model (`Plant`, `plant_responses`, k = K + dK s): with ``d_G = (M s² + dq s + k)(B s² + dθ s + k) - k²``,

    q/u = k / d_G,      θ/u = (M s² + dq s + k) / d_G.

Residuals, for each measured output y and frequency ω_i::

    r = sqrt(w_i) · log(H_y,model(jω_i) / H_y,data(ω_i)),   split into real (log-magnitude)
                                                            and imaginary (phase, wrapped) parts

with ``w_i = γ²/(1 - γ²)`` where a coherence is given (the inverse of the H1 estimate's
log-variance, up to a constant; γ² is capped at 1 - 1e-9; bins with γ² < 0.9 (`MIN_COHERENCE`) are dropped,
where that approximation fails and sensor noise, not the plant, is measured) and 1 otherwise. Data from a
time series is compared with the *sampled* plant (`sampled_plant_responses`: the series' hold,
zoh or foh, at its rate), which is what H1 estimates; a frequency-response CSV with the
continuous one.

The fit is Levenberg–Marquardt in JAX (`levenberg_marquardt`, vmapped over the starts): a screen of
30 iterations from every start on at most 256 of the bins (`_screen_arrays`: evenly spaced, padded to
that length, so one compiled program screens every data set), then up to 200 more on every bin from
the 4 lowest (only the screen where the record fit follows, which needs starts, not an optimum). M, B, K are fitted in
logarithms; the dampers linearly and projected onto ≥ 0 (a damper may be 0). Starts:
the low-frequency asymptote gives ``M + B`` (|H| ≈ 1/((M+B) ω²)), the peak of |q/u| ω²
the resonance ω_r² = K (M+B)/(M B); the split M/(M+B) runs over 12 values and the
dampers start at 0 and at 1 % of √(K M).

Standard errors from the Jacobian J of the weighted residuals at the optimum:
``cov = σ² (JᵀJ)⁻¹`` with ``σ² = ‖r‖²/(n - p)`` (n residuals, p fitted parameters),
mapped to physical units (``se(p) = p · se(log p)`` for M, B, K).

For a time series the record fit starts from the best end points of this one and replaces its
parameters and standard errors; the residual figures stay those against the H1 estimate.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import jax
import jax.numpy as jnp
import numpy as np

from .._aot import kernel
from .._errors import InputError
from ..model import DAMPERS, PLANT_KEYS, Plant
from ._adequacy import FIRST_LAG, Adequacy, whiteness
from ._data import FRFData
from ._lm import RUN_DOMINATED, levenberg_marquardt
from ._model import (
    HOLDS,
    at_bins,
    bin_powers,
    bucket_size,
    hold_flags,
    plant_responses,
    prefetch_responses,
    response_coefficients,
    responses_on_grid,
)
from ._model import physical as _physical
from ._record import RECORD_STARTS, RecordFit, _record_lm, fit_record, record_spectra

#: LM iterations: every start for the first, the polished ones for the second; the starts polished
SCREEN_ITERATIONS = 30
ITERATIONS = 200
POLISHED = 4
#: the bins the screen (every start, `SCREEN_ITERATIONS`) is run on: at most this many, evenly spaced
SCREEN_BINS = 256
SPLITS = 12
COHERENCE_CAP = 1.0 - 1e-9
#: bins whose coherence is below this carry no weight (the log-variance approximation fails there)
MIN_COHERENCE = 0.9
#: the fits `identify` runs (its ``method``)
METHODS = ("h1", "record")


def model_of(data: FRFData) -> str:
    """How ``data`` is compared with the plant: "none" (continuous) for an FRF CSV or a continuous
    series, else the series' hold ("zoh" or "foh") for the sampled plant."""
    if data.hold not in HOLDS:
        raise ValueError(f"the hold of {data.source} is {data.hold!r}: resolve it to one of {HOLDS} first")
    return data.hold


def _linearised(z, fitted, fixed, logged, omega, powers, data, sqrt_w, present, period, hold):
    """The weighted residuals r (module docstring) at z (6,) and their Jacobian (n, 6), the latter in closed
    form over the bins: each output's model is ``F_y(ξ)/D(ξ)`` with the polynomials c(z) of
    `response_coefficients`, so ``∂ log(F_y/D)/∂z = (P ∂F_y/∂z)/F_y - (P ∂D/∂z)/D`` at the bins' ξ-powers
    P (one product of the bins' (N, 10) terms with the derivatives (10, 6) per output); only c's 15 numbers
    are differentiated (forward mode), not each bin's complex arithmetic. The
    residuals themselves are those of `responses_at` (the continuous plant's from `plant_responses`)."""
    coefficients = lambda z: response_coefficients(_physical(z, fitted, fixed, logged), period, hold)  # noqa: E731
    c, dc = coefficients(z), jax.jacfwd(coefficients)(z)  # (5, 3), (5, 3, 6)
    v = at_bins(powers, c)  # (N, 3)
    continuous = jnp.stack(plant_responses(_physical(z, fitted, fixed, logged), omega))
    model = jnp.where(hold[0] > 0, continuous, (v[:, 1:] / v[:, :1]).T)  # `responses_at`
    ratio = jnp.log(model / data)  # (2, N) complex: log-magnitude and wrapped phase
    # per output, ∂ log(F_y/D)/∂z = [P/F_y, -P/D] (N, 10) times [∂F_y/∂z; ∂D/∂z] (10, 6): one product
    inv = 1.0 / v
    dlog = []
    for k in (1, 2):
        terms = jnp.concatenate([powers * inv[:, k : k + 1], -powers * inv[:, :1]], axis=1)
        derivatives = jnp.concatenate([dc[:, k], dc[:, 0]])
        dlog.append(terms.real @ derivatives + 1j * (terms.imag @ derivatives))
    dlog = jnp.stack(dlog)  # (2, N, 6)
    # (output, re/im, frequency): each output's weights and presence on both of its parts
    scale = sqrt_w[:, None, :] * present[:, None, None]
    r = scale * jnp.stack([ratio.real, ratio.imag], axis=1)
    J = scale[..., None] * jnp.stack([dlog.real, dlog.imag], axis=1)
    return r.reshape(-1), J.reshape(-1, z.shape[0])


@kernel(cpu_options=RUN_DOMINATED)
def _lm(z0, iterations, fitted, fixed, logged, omega, data, sqrt_w, present, period, hold):
    """Levenberg–Marquardt (`levenberg_marquardt`) from each start z0 (S, 6), for at most ``iterations``
    (traced: the screening and the polishing pass share this program).

    Returns the end points (S, 6) and costs (S,), and at the best one the plant (6,), the residuals and
    their Jacobian (the solver's, carried: the program holds the model's polynomials and their derivatives
    twice, at the start and in the iteration, which sets its compile and load time)."""
    powers = bin_powers(omega, period, hold)[0]  # data: once, outside the iterations
    lin = lambda z: _linearised(z, fitted, fixed, logged, omega, powers, data, sqrt_w, present, period, hold)  # noqa: E731
    z_end, costs, _, r, J = jax.vmap(lambda z: levenberg_marquardt(lin, z, fitted, ~logged, iterations))(z0)
    best = jnp.argmin(jnp.where(jnp.isnan(costs), jnp.inf, costs))
    return z_end, costs, _physical(z_end[best], fitted, fixed, logged), r[best], J[best]


def _padded(args: tuple, idx: np.ndarray, size: int) -> tuple:
    """`_problem_arrays`'s ``args`` on the bins ``idx``, padded to ``size`` bins with weightless copies of the
    last one (√w = 0: a residual and Jacobian row of exactly 0)."""
    omega, measured, sqrt_w = (np.asarray(a) for a in args[3:6])
    pad = size - idx.size
    w = np.concatenate([omega[idx], np.full(pad, omega[-1])])
    m = np.concatenate([measured[:, idx], np.ones((2, pad), complex)], axis=1)
    sw = np.concatenate([sqrt_w[:, idx], np.zeros((2, pad))], axis=1)
    return (*args[:3], w, m, sw, *args[6:])


def _screen_arrays(args: tuple) -> tuple:
    """`_problem_arrays`'s ``args`` on the screen's bins: at most `SCREEN_BINS` of them, evenly spaced in
    index (every bin where there are fewer), padded to exactly `SCREEN_BINS` (`_padded`), so that every data
    set's screen runs one compiled program, and the screen's cost does not grow with the record."""
    n = np.asarray(args[3]).size
    return _padded(args, np.unique(np.round(np.linspace(0, n - 1, min(n, SCREEN_BINS))).astype(int)), SCREEN_BINS)


def _screen_and_polish(z0, args, hold, polish: bool):
    """`_lm` from every start for `SCREEN_ITERATIONS` on the screen's bins (`_screen_arrays`), then, if
    ``polish``, on every bin from the `POLISHED` lowest for up to `ITERATIONS`, the bins padded to their bucket
    (`bucket_size`: data sets of nearby lengths share one program), the padding's residuals and Jacobian
    rows cut off. The record fit needs only the screened points as its starts."""
    out = _lm(z0, SCREEN_ITERATIONS, *_screen_arrays(args), hold=hold)
    if not polish:
        return out
    c_mid = np.asarray(out[1])
    keep = np.argsort(np.where(np.isnan(c_mid), np.inf, c_mid))[:POLISHED]
    n = np.asarray(args[3]).size
    padded = _padded(args, np.arange(n), bucket_size(n))
    z_end, costs, p, r, J = _lm(np.asarray(out[0])[keep], ITERATIONS, *padded, hold=hold)
    r, J = np.asarray(r).reshape(2, 2, -1)[..., :n].reshape(-1), np.asarray(J).reshape(2, 2, -1, 6)[:, :, :n]
    return z_end, costs, p, r, J.reshape(-1, 6)


def _prefetch_screen() -> None:
    """Ask for the screen's program (`_lm` on `SCREEN_BINS` bins from every start: its shapes are fixed) on
    the kernels' background threads (`espijax.Kernel.prefetch`), once the input is checked. A no-op where it
    is made already; a failed prefetch leaves the work to the call."""
    bins = (np.zeros(SCREEN_BINS), np.ones((2, SCREEN_BINS), complex), np.zeros((2, SCREEN_BINS)))
    masks = (np.ones(6, bool), np.zeros(6), np.arange(6) < 3)
    starts = np.zeros((2 * SPLITS, 6))
    _lm.prefetch(starts, SCREEN_ITERATIONS, *masks, *bins, np.zeros(2), np.float64(1e-3), np.zeros(2))


def _prefetch(data: FRFData, method: str) -> None:
    """Ask for the fit's later programs while the screen runs: the record fit's (its bucket of the record's
    bins) or the H1 polish's (the bucket of the data's bins), and the model's responses at the data's bins."""
    masks = (np.ones(6, bool), np.zeros(6), np.arange(6) < 3)
    if method == "record":
        series = data.series
        omega = 2.0 * np.pi * np.fft.rfftfreq(series.u.size, 1.0 / series.rate)
        n = bucket_size(int(np.count_nonzero((omega > 0) & (omega <= series.max_frequency))))
        arrays = (np.zeros(n), np.zeros(n, complex), np.zeros((2, n), complex), np.zeros((2, n)))
        _record_lm.prefetch(np.zeros((RECORD_STARTS, 6)), *masks, *arrays, np.float64(0.0), np.zeros(2), priority=1)
    else:
        n = bucket_size(data.omega.size)
        bins = (np.zeros(n), np.ones((2, n), complex), np.zeros((2, n)))
        _lm.prefetch(np.zeros((POLISHED, 6)), ITERATIONS, *masks, *bins, np.zeros(2), np.float64(0.0), np.zeros(2))
    prefetch_responses(data.omega.size)


@dataclass(frozen=True)
class Identification:
    """A fitted plant: ``params`` (all six), ``stderr`` (the fitted ones), residual figures per output.

    Parameters
    ----------
    params : dict
        All six plant parameters by name [SI units].
    stderr : dict
        Standard errors of the fitted ones.
    fitted : tuple of str
        The fitted names.
    residual_db, residual_deg : dict
        Output -> RMS magnitude [dB] and phase [deg] error over its fitted bins.
    cost : float
        The weighted least-squares cost at the optimum.
    points : int
        Complex data points fitted.
    starts : int
        Levenberg–Marquardt starts.
    source : str
        The data's file.
    method : str
        "h1" or "record".
    hold : str
        The hold the data was compared under (zoh, foh, none).
    hold_scores : dict or None
        Hold -> score where several were tried (lower is better).
    adequacy : Adequacy or None
        The whiteness test of the fit's residuals.

    Raises
    ------
    Nothing.
    """

    params: dict
    stderr: dict
    fitted: tuple[str, ...]
    residual_db: dict  # output -> RMS of the magnitude error over its fitted bins [dB]
    residual_deg: dict  # output -> RMS of the phase error over its fitted bins [deg]
    cost: float
    points: int
    starts: int
    source: str
    method: str = "h1"  # "h1" (the frequency response) or "record" (the whole record: `fit_record`)
    hold: str = "none"  # the hold the data was compared under (`HOLDS`)
    #: hold -> the fit's score where several were tried (``hold="auto"``): lower is better (`_score`)
    hold_scores: dict | None = None
    #: the whiteness test of the fit's residuals (`whiteness`): where it fails, the model does not fit
    #: the data and the standard errors do not describe the parameters' error
    adequacy: Adequacy | None = None

    @property
    def adequate(self) -> bool:
        """Whether the model passed its adequacy test (True where none was run)."""
        return self.adequacy is None or self.adequacy.adequate

    @property
    def plant(self) -> Plant:
        return Plant(**self.params)

    def plant_json(self) -> dict:
        """``plant.json``: M, B, K, dK, dtheta, dq, ``<name>_stderr`` of each fitted one and the adequacy
        test's verdict (``model_adequate``, ``adequacy_p_value``): where it is false, `sigma_box` refuses
        the standard errors."""
        out = dict(self.params)
        out.update({f"{k}_stderr": v for k, v in self.stderr.items()})
        if self.adequacy is not None:
            out.update(model_adequate=self.adequacy.adequate, adequacy_p_value=self.adequacy.p_value)
        return out


def _physical_np(z: np.ndarray, fitted, fixed, logged) -> np.ndarray:
    """`physical` in numpy for end points z (S, 6) (an eager JAX call would compile programs of its own)."""
    return np.where(fitted, np.where(logged, np.exp(z), np.maximum(z, 0.0)), fixed)


def _coherent(data: FRFData) -> FRFData:
    """``data`` without the bins where every given coherence is below `MIN_COHERENCE` (the others get
    weight 0 there, through their coherence)."""
    given = [g for g in data.coherence.values() if g is not None]
    if not given:
        return data
    keep = np.any(np.stack([g >= MIN_COHERENCE for g in given]), axis=0)
    coherence = {
        y: None if g is None else np.where(g >= MIN_COHERENCE, g, 0.0)[keep] for y, g in data.coherence.items()
    }
    responses = {y: h[keep] for y, h in data.responses.items()}
    return data._replace(omega=data.omega[keep], responses=responses, coherence=coherence)


def _starts(data: FRFData, fitted_mask, fixed_values) -> np.ndarray:
    """Start points (S, 6) in decision coordinates (module docstring)."""
    w = data.omega
    y = "q" if "q" in data.responses else "theta"
    h = data.responses[y]
    total = float(np.median(1.0 / (np.abs(h[:3]) * w[:3] ** 2)))  # M + B, from the lowest bins
    wr = float(w[int(np.argmax(np.abs(h) * w**2))])  # the resonance: the peak of |H| ω²
    starts = []
    for phi in np.linspace(0.08, 0.92, SPLITS):
        M, B = phi * total, (1 - phi) * total
        K = wr**2 * M * B / total
        for frac in (0.0, 0.01):
            d = frac * math.sqrt(K * M)
            p = np.array([M, B, K, d, d, d])
            p = np.where(fitted_mask, p, fixed_values)
            starts.append(np.where(np.arange(6) < 3, np.log(np.maximum(p, 1e-300)), p))
    return np.array(starts)


def _check_fit(fit: tuple[str, ...], fixed: dict) -> None:
    """The names to fit and the fixed values, before any work."""
    unknown = (set(fit) | set(fixed)) - set(PLANT_KEYS)
    if unknown:
        raise InputError(f"identify: unknown plant parameter {sorted(unknown)[0]!r} (use {', '.join(PLANT_KEYS)})")
    both = set(fit) & set(fixed)
    if both:
        raise InputError(f"identify: {sorted(both)[0]} is both fitted (--fit) and fixed (--fix)")
    if not fit:
        raise InputError("identify: --fit names no parameter")
    for k in ("M", "B", "K"):
        if k not in fit and k not in fixed:
            raise InputError(f"identify: {k} is neither fitted nor fixed: add it to --fit or give --fix {k}=VALUE")
    for k, v in fixed.items():
        if not (math.isfinite(v) and (v >= 0 if k in DAMPERS else v > 0)):
            raise InputError(f"identify: --fix {k}={v!r} must be {'non-negative' if k in DAMPERS else 'positive'}")


def _problem_arrays(data: FRFData, fit: tuple[str, ...], fixed: dict) -> tuple:
    """The traced inputs of `_lm`: masks, fixed values, frequencies, data, √weights, outputs, period."""
    fitted_mask = np.array([k in fit for k in PLANT_KEYS])
    fixed_values = np.array([fixed.get(k, 0.0) for k in PLANT_KEYS], dtype=np.float64)
    present = np.array([y in data.responses for y in ("q", "theta")], dtype=np.float64)
    ones = np.ones_like(data.omega, dtype=complex)
    measured = np.stack([data.responses.get(y, ones) for y in ("q", "theta")])
    weights = []
    for y in ("q", "theta"):
        g = data.coherence.get(y)
        capped = None if g is None else np.minimum(g, COHERENCE_CAP)
        weights.append(np.ones_like(data.omega) if g is None else capped / (1 - capped))
    # continuous data: any finite T (`responses`); a continuous series keeps its own
    period = 1e-3 if data.sample_rate is None else 1.0 / data.sample_rate
    arrays = (
        fitted_mask,
        fixed_values,
        np.arange(6) < 3,
        data.omega,
        measured,
        np.sqrt(np.stack(weights)),
        present,
        period,
    )
    return tuple(np.asarray(a) for a in arrays)  # numpy: an eager jnp.asarray compiles a program per shape


def _standard_errors(p, r, J, fitted_mask, points: int, names: list[str]) -> dict:
    """``σ² (JᵀJ)⁻¹`` at the optimum (module docstring), in physical units."""
    J = J[:, fitted_mask]
    if not (np.all(np.isfinite(J)) and np.all(np.isfinite(r))):  # a fit that ran off the plant's domain
        return {k: math.nan for k in names}  # no standard errors; the ranges check then refuses the fit
    dof = 2 * points - int(fitted_mask.sum())  # the real and imaginary residuals of the measured outputs
    cov = float(r @ r) / max(dof, 1) * np.linalg.pinv(J.T @ J)
    se_z = np.sqrt(np.maximum(np.diag(cov), 0.0))
    out = {}
    for k, s in zip(names, se_z, strict=True):
        i = PLANT_KEYS.index(k)
        out[k] = float(p[i] * s) if i < 3 else float(s)  # M, B, K are fitted in logarithms
    return out


def _method(data: FRFData, method: str | None) -> str:
    """The fit to run: "record" (the default for a time series) or "h1"; "record" needs the series."""
    if method is None:
        return "h1" if data.series is None else "record"
    if method not in METHODS:
        raise InputError(f"--method must be one of {', '.join(METHODS)}, got {method!r}")
    if method == "record" and data.series is None:
        raise InputError(f"--method record: {data.source} is not a time series (time_s,u,q,theta)")
    return method


def identify(
    data: FRFData,
    fit: tuple[str, ...] = PLANT_KEYS,
    fixed: dict | None = None,
    method: str | None = None,
    progress: Callable[[str], None] | None = None,
) -> Identification:
    """Fit the plant to ``data`` (module docstring); the names in ``fit`` are fitted, ``fixed`` gives the
    others' values (a damper not fitted and not given is 0; M, B, K not fitted must be given).

    ``method``: "h1" fits the frequency response (an FRF CSV, or a series' H1 estimate); "record",
    the default for a time series, then refines that fit on the DFT of the whole record with its
    transient (`fit_record`), which is free of H1's leakage and reaches the lowest bins.

    A series whose hold is "auto" is fitted under each of `HOLDS` and the best score wins
    (`_score`): the same plant, so the same parameter count, and the maximum likelihood.
    A wrong hold is no small bias here: zoh fitted to foh data (scipy's ``lsim``) ends far from
    the plant, where foh recovers it to 1e-10.

    ``progress`` (a callable of one line, or None) hears of each fit as it starts and ends.

    Parameters
    ----------
    data : FRFData
        The measurements (`read_measurements`: a frequency-response CSV, or a time series's H1 estimate
        with its record and hold).
    fit : tuple of str
        The parameters fitted, names of M, B, K, dK, dtheta, dq (default: all six).
    fixed : dict or None
        Values of the parameters not fitted [SI units] (None: none).
    method : str or None
        "h1" or "record" (None: "record" for a time series, "h1" for a frequency-response CSV).
    progress : callable or None
        Called with one line as each fit starts and ends (None: silent).

    Returns
    -------
    Identification
        ``params`` (all six [kg m², kg m², N m/rad, N m s/rad ×3]), ``stderr`` (the fitted ones), the RMS
        residuals per output [dB, deg], the cost, the hold and, for ``hold="auto"``, each hold's score;
        ``plant_json()`` is the ``plant.json`` that `read_plant_file` reads.

    Raises
    ------
    InputError
        An unknown, repeated or missing name (each of M, B, K fitted or fixed), a fixed value out of its
        domain, an unknown ``method`` or "record" for data that is not a time series, fewer complex points
        than parameters.
    """
    fixed = dict(fixed or {})
    _check_fit(fit, fixed)
    method = _method(data, method)
    data = _coherent(data)
    points = data.omega.size * len(data.responses)
    if points < len(fit):
        raise InputError(
            f"{data.source}: {points} complex points for {len(fit)} parameters; fewer points than parameters"
        )
    say = progress or (lambda _msg: None)
    say(f"identify: {data.source}: {points} complex points, {len(fit)} parameters, {method} fit")
    _prefetch_screen()
    _prefetch(data, method)
    if data.hold != "auto":
        return _fit_one(data, fit, fixed, method, say)[0]
    tried = {h: _fit_one(data._replace(hold=h), fit, fixed, method, say) for h in HOLDS}
    best = min(tried, key=lambda h: tried[h][1])
    return replace(tried[best][0], hold_scores={h: float(score) for h, (_, score) in tried.items()})


def _score(cost: float, record: RecordFit | None) -> float:
    """What the holds are compared by (lower is better): the record fit's ``Σ_y n_y log σ̂_y²`` (the
    Gaussian log-likelihood with each output's noise variance at its estimate, up to a constant), or
    the H1 fit's cost (the same data and weights under every hold)."""
    return cost if record is None else record.score


def _fit_one(data: FRFData, fit: tuple[str, ...], fixed: dict, method: str, say) -> tuple[Identification, float]:
    """One fit of ``data`` under its (resolved) hold, and its score (`_score`); ``say`` the progress."""
    points = data.omega.size * len(data.responses)
    hold = model_of(data)
    say(f"hold {hold}: H1 fit, {SPLITS * 2} starts")
    args = _problem_arrays(data, fit, fixed)
    fitted_mask, fixed_values = np.asarray(args[0]), np.asarray(args[1])
    z0 = _starts(data, fitted_mask, fixed_values)
    z_end, costs, p, r, J = _screen_and_polish(z0, args, hold_flags(hold), polish=method == "h1")
    costs, p, r, J = (np.asarray(a) for a in (costs, p, r, J))
    order = np.argsort(np.where(np.isnan(costs), np.inf, costs))
    names = [k for k in PLANT_KEYS if k in fit]
    rec = None
    if method == "h1":
        stderr, cost = _standard_errors(p, r, J, fitted_mask, points, names), float(costs[order[0]])
        model = responses_on_grid(p, data.omega, float(args[7]), hold)
        parts = r.reshape(2, 2, -1)  # (output, log-magnitude/phase, bin)
        weighted = np.asarray(args[5]) > 0
        series = [part[weighted[i]] for i, y in enumerate(("q", "theta")) if y in data.responses for part in parts[i]]
        adequacy = whiteness(series, FIRST_LAG["h1"])
    else:
        starts = _physical_np(np.asarray(z_end)[order[:RECORD_STARTS]], *(np.asarray(a) for a in args[:3]))
        say(f"hold {hold}: record fit from the {RECORD_STARTS} best H1 end points")
        rec = fit_record(record_spectra(data.series, hold), starts, fitted_mask, fixed_values, data.omega)
        p, cost, model = rec.params, rec.cost, rec.responses
        stderr = {k: float(rec.stderr[PLANT_KEYS.index(k)]) for k in names}
        points = rec.bins * len(data.series.outputs)
        adequacy = rec.adequacy
    model = dict(zip(("q", "theta"), model, strict=True))
    # the residual figures against the frequency response, over the bins each output was fitted on (weight > 0)
    used = {y: np.asarray(args[5])[("q", "theta").index(y)] > 0 for y in data.responses}
    ratios = {y: (model[y] / data.responses[y])[used[y]] for y in data.responses}
    result = Identification(
        params={k: float(v) for k, v in zip(PLANT_KEYS, p, strict=True)},
        stderr=stderr,
        fitted=tuple(names),
        residual_db={y: float(np.sqrt(np.mean((20 * np.log10(np.abs(r))) ** 2))) for y, r in ratios.items()},
        residual_deg={y: float(np.sqrt(np.mean(np.degrees(np.angle(r)) ** 2))) for y, r in ratios.items()},
        cost=cost,
        points=points,
        starts=int(z0.shape[0]),
        source=data.source,
        method=method,
        hold=hold,
        adequacy=adequacy,
    )
    say(f"hold {hold}: score {_score(cost, rec):.6g}, whiteness p = {adequacy.p_value:.3g}")
    return result, _score(cost, rec)
