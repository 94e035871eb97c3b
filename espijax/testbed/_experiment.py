"""Testbed experiments: band-limited noise on q, or impacts at the link; the H1 estimate and its references.

Signals. Band-limited white noise on q with power spectral density Φ_n [W/Hz]
(Simulink's convention: variance Φ_n · rate); an impact is a half-sine torque
pulse at the link. The estimate is compared with the exact sampled loop, the
continuous MISO response and the SISO model (3.19).
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from .._errors import InputError
from ..model import Controller, Plant, Sensors, check_number, check_seed, transfer_functions
from ..response import freqresp, miso_responses
from ._frf import FRFEstimate, exponential, h1_estimate, hann
from ._sampled import (
    RATE,
    SATURATION,
    TESTBED_SENSORS,
    Quantisation,
    Run,
    Testbed,
    is_stable,
    make_testbed,
    quantisation_noise,
    sampled_response,
    simulate,
    time_at_limit,
)

#: noise power spectral density used on the testbed [W/Hz]
NOISE_PSD = 1e-9
#: background sensor noise on q during impact tests [W/Hz] (an assumption: the thesis gives none)
IMPACT_BACKGROUND_PSD = 1e-14


def band_limited_noise(rng: np.random.Generator, samples: int, rate: float, psd: float = NOISE_PSD) -> np.ndarray:
    """White noise of power spectral density ``psd`` [W/Hz], band-limited by sampling: variance psd · rate.

    Parameters
    ----------
    rng : numpy.random.Generator
        The generator.
    samples : int
        Samples.
    rate : float
        Sampling rate [Hz].
    psd : float
        One-sided density [W/Hz] (default 1e-9).

    Returns
    -------
    numpy.ndarray (samples,)
        Gaussian, standard deviation √(psd·rate).

    Raises
    ------
    Nothing.
    """
    return rng.standard_normal(samples) * np.sqrt(psd * rate)


def impact_train(samples: int, rate: float, peak: float, width: float, period: float) -> np.ndarray:
    """Half-sine torque pulses of ``peak`` [N m] and ``width`` [s], one every ``period`` [s].

    Parameters
    ----------
    samples : int
        Samples.
    rate : float
        Sampling rate [Hz].
    peak : float
        Pulse peak [N m].
    width : float
        Pulse width [s].
    period : float
        Time between pulses [s].

    Returns
    -------
    numpy.ndarray (samples,)
        The torque [N m].

    Raises
    ------
    Nothing.
    """
    t = np.arange(samples) / rate
    phase = np.mod(t, period)
    return np.where(phase < width, peak * np.sin(np.pi * phase / width), 0.0)


class Experiment(NamedTuple):
    """One virtual-testbed measurement and its analytic references.

    ``estimate`` is the H1 estimate (`h1_estimate`) of u over the excitation
    (n_q for noise, τ_ext for impact); ``sampled``, ``miso`` and ``siso`` are the
    exact sampled-loop, continuous MISO and continuous SISO responses on
    ``estimate.omega`` (the SISO N for noise, D for impact). ``run`` holds the
    signals, ``excitation`` the injected one, ``testbed`` the loop that ran.
    ``quantisation`` (where the sensors are quantised): the RMS of u's quantisation
    share [N m], measured (the run minus the same run with exact sensors) and
    predicted by the white-noise model (`quantisation_noise`), and their ratio in dB.

    Parameters
    ----------
    signal : str
        "noise" or "impact".
    estimate : FRFEstimate
        The H1 estimate and its coherence.
    sampled, miso, siso : numpy.ndarray
        Complex references on ``estimate.omega``.
    run : Run
        The simulated signals.
    excitation : numpy.ndarray
        The injected signal.
    testbed : Testbed
        The loop that ran.
    quantisation : dict or None
        Measured and predicted RMS of u's quantisation share [N m] and their ratio [dB] (None: exact sensors).

    Raises
    ------
    Nothing.
    """

    signal: str
    estimate: FRFEstimate
    sampled: np.ndarray
    miso: np.ndarray
    siso: np.ndarray
    run: Run
    excitation: np.ndarray
    testbed: Testbed | None = None
    quantisation: dict | None = None


#: the longest run [samples]: about 1.1 GiB of signals at `BYTES_PER_SAMPLE` (twice that with quantised sensors)
MAX_SAMPLES = 1e7
#: memory per sample of a run: excitations, noise, the run's eight signals and the estimator's copies [bytes]
BYTES_PER_SAMPLE = 120


def _check_run(signal: str, seconds: float, rate: float, psd, impact_peak: float, seed) -> None:
    """The run's settings, before any work: `InputError` naming the first bad one."""
    if signal not in ("noise", "impact"):
        raise InputError(f"signal must be 'noise' or 'impact', got {signal!r}")
    _check_duration(seconds, rate)
    for name, value in (("psd", psd), ("impact_peak", impact_peak)):
        if value is not None and not (np.isfinite(check_number(name, value)) and value > 0):
            raise InputError(f"{name} must be a positive finite number, got {value!r}")
    check_seed(seed)


def _check_duration(seconds: float, rate: float) -> None:
    """A positive duration and rate (real numbers), and at most `MAX_SAMPLES` samples."""
    seconds, rate = check_number("seconds", seconds), check_number("rate", rate)
    if not (np.isfinite(seconds) and seconds > 0):
        raise InputError(f"seconds must be positive, got {seconds!r}")
    if not (np.isfinite(rate) and rate > 0):
        raise InputError(f"rate must be a positive number of Hz, got {rate!r}")
    check_samples(seconds, rate)


def check_samples(seconds: float, rate: float, names: tuple[str, str] = ("seconds", "rate")) -> None:
    """`InputError` (naming ``names``) if ``seconds × rate`` exceeds `MAX_SAMPLES`, with the memory it would take.

    Parameters
    ----------
    seconds : float
        Duration [s].
    rate : float
        Rate [Hz].
    names : tuple of str
        How the error names the two (default ("seconds", "rate")).

    Raises
    ------
    InputError
        More than `MAX_SAMPLES` samples.
    """
    samples = seconds * rate
    if not np.isfinite(samples) or samples > MAX_SAMPLES:
        raise InputError(
            f"{names[0]} {seconds:g} × {names[1]} {rate:g} = {samples:.3g} samples, more than {MAX_SAMPLES:.0e} "
            f"(about {samples * BYTES_PER_SAMPLE / 2**30:.3g} GiB of signals); shorten the run or lower the rate"
        )


def _check_segments(signal: str, seconds: float, segment_seconds: float, impact_period: float) -> None:
    """A coherence needs at least two averaged segments: two impacts, or two half-overlapping noise segments."""
    if signal == "noise" and seconds < 1.5 * segment_seconds:
        raise InputError(
            f"seconds: {seconds:g} s holds fewer than 2 of the {segment_seconds:g} s noise segments "
            f"(50 % overlap), so no coherence can be estimated; give at least {1.5 * segment_seconds:g} s"
        )
    if signal == "impact" and seconds < 2 * impact_period:
        raise InputError(
            f"seconds: {seconds:g} s holds fewer than 2 impacts (one every {impact_period:g} s), "
            f"so no coherence can be estimated; give at least {2 * impact_period:g} s"
        )


def run_experiment(
    variant: int,
    c: Controller,
    plant: Plant = Plant(),
    sensors: Sensors = TESTBED_SENSORS,
    signal: str = "noise",
    seconds: float = 30.0,
    rate: float = RATE,
    psd: float | None = None,
    impact_peak: float = 10.0,
    impact_width: float = 0.004,
    impact_period: float = 4.0,
    impact_window: float = 0.25,
    segment_seconds: float = 2.0,
    seed: int = 0,
    torque_limit: float = SATURATION,
    delay: int = 0,
    quantisation: Quantisation = Quantisation(),
    discretisation: str = "tustin",
) -> Experiment:
    """Noise (Hann windows, 50 % overlap) or impact (exponential windows, one per impact) test.

    ``psd`` is the noise on q [W/Hz]: the excitation of the noise test (default
    `NOISE_PSD`) and a background sensor noise in the impact test (default
    `IMPACT_BACKGROUND_PSD`), so that the impact's coherence falls where the pulse
    has no energy, as on the testbed (Fig 4.16). The exponential window's time
    constant is ``impact_window`` of the impact period. ``torque_limit`` [N m] saturates u,
    ``delay`` [samples] delays it, ``quantisation`` rounds the sensors (`make_testbed`).

    Parameters
    ----------
    variant : int
        The ESπ variant 0..4.
    c : Controller
        The physical parameters.
    plant : Plant
        The plant simulated, whose M, B, K the law also reads (default: the thesis's).
    sensors : Sensors
        The sensor set (default `TESTBED_SENSORS`: torque sensor, 500 rad/s filters).
    signal : str
        "noise" (noise on q) or "impact" (a train of torque pulses on the link).
    seconds : float
        Simulated time [s] (default 30).
    rate : float
        The controller and sampling rate [Hz] (default 3000).
    psd : float or None
        The noise on q [W/Hz] (None: `NOISE_PSD` or `IMPACT_BACKGROUND_PSD`).
    impact_peak : float
        The impact torque peak [N m] (default 10).
    impact_width : float
        The impact pulse's width [s] (default 0.004).
    impact_period : float
        Time between impacts [s] (default 4).
    impact_window : float
        The exponential window's time constant as a fraction of the impact period (default 0.25).
    segment_seconds : float
        The noise test's H1 segment [s] (default 2).
    seed : int
        Seed of the noise (default 0).
    torque_limit : float
        u saturated at ±this [N m] (default 100).
    delay : int
        Computational delay [samples] (default 0).
    quantisation : Quantisation
        The sensors' resolutions (default: exact sensors).
    discretisation : str
        The controller's: "tustin" (default) or "zoh" (its hold equivalent, `make_testbed`).

    Returns
    -------
    Experiment
        The H1 estimate of u over the excitation with its coherence γ², the exact sampled, continuous MISO
        and SISO responses on its frequencies, the simulated signals and the excitation.

    Raises
    ------
    InputError
        A value out of its range, a record too short for one segment or impact, bad controller or plant
        input, or a sampled loop that is unstable at ``rate``.
    """
    _check_run(signal, seconds, rate, psd, impact_peak, seed)
    _check_segments(signal, seconds, segment_seconds, impact_period)
    tb = make_testbed(variant, c, plant, sensors, rate, torque_limit, delay, quantisation, discretisation)
    if not is_stable(tb):
        raise InputError(f"the sampled loop is unstable at {rate:g} Hz: nothing to measure")
    if psd is None:
        psd = NOISE_PSD if signal == "noise" else IMPACT_BACKGROUND_PSD
    n = int(round(seconds * rate))
    rng = np.random.default_rng(seed)
    noise = band_limited_noise(rng, n, rate, psd)
    if signal == "noise":
        segment = int(round(segment_seconds * rate))
        if not 2 <= segment <= n:
            raise InputError(f"the run of {seconds:g} s is shorter than one {segment_seconds:g} s segment")
        excitation, tau = noise, None
        run = simulate(tb, noise)
        est = h1_estimate(noise, run.u, rate, segment, hann(segment), overlap=0.5)
    else:
        segment = int(round(impact_period * rate))
        if not 2 <= segment <= n:
            raise InputError(f"the run of {seconds:g} s is shorter than one impact period of {impact_period:g} s")
        tau = impact_train(n, rate, impact_peak, impact_width, impact_period)
        run = simulate(tb, noise, tau_ext=tau)
        est = h1_estimate(tau, run.u, rate, segment, exponential(segment, impact_window), overlap=0.0)
        excitation = tau
    quant = _quantisation_share(tb, run, noise, tau) if np.any(tb.quantisation.levels() > 0) else None
    w = est.omega
    key, siso_key = ("u_nq", "N") if signal == "noise" else ("u_tau", "D")
    sampled = sampled_response(tb, w)[key]
    w_pos = np.where(w > 0, w, 1e-3)  # the DC bin: evaluated just above 0
    miso = miso_responses(variant, c, plant, w_pos, sensors)[key]
    siso = np.asarray(freqresp(transfer_functions(int(variant), c, plant)[siso_key], jnp.asarray(w_pos)))
    return Experiment(signal, est, sampled, miso, siso, run, excitation, tb, quant)


def _quantisation_share(tb: Testbed, run: Run, noise: np.ndarray, tau: np.ndarray | None) -> dict:
    """The RMS of u's quantisation share [N m]: the run minus the same run with exact sensors (measured),
    and by the white-noise model (`quantisation_noise`), their ratio in dB."""
    exact = simulate(tb._replace(quantisation=Quantisation()), noise, tau_ext=tau)
    measured = float(np.sqrt(np.mean((run.u - exact.u) ** 2)))
    predicted = quantisation_noise(tb)["total"]
    ratio = float(20 * np.log10(measured / predicted)) if measured > 0 else -np.inf
    return {"measured_rms_nm": measured, "predicted_rms_nm": predicted, "measured_vs_predicted_db": ratio}


def summarise_experiment(exp: Experiment, min_coherence: float = 0.9) -> dict:
    """Figures of an experiment: peaks, effort and the estimate's deviation where γ² >= min_coherence.

    Deviations are ``|20 log10 |H1/H_ref||`` in dB over the coherent bins with ω > 0,
    against the exact sampled loop and against the continuous MISO response.

    Parameters
    ----------
    exp : Experiment
        The experiment.
    min_coherence : float
        The coherence a bin needs to count (default 0.9).

    Returns
    -------
    dict
        ``signal``, ``segments``, ``coherent_bins``, ``bins``, ``coherent_up_to_rad_s``, ``peak_gain`` and
        ``peak_gain_frequency_rad_s``, ``peak_control_effort_nm``, ``saturated_samples``,
        ``max_deviation_from_sampled_db``, ``max_deviation_from_miso_db``, ``p95_deviation_from_miso_db`` [dB]
        (None where no bin is coherent) and ``min_coherence``.

    Raises
    ------
    Nothing.
    """
    est = exp.estimate
    ok = (est.coherence >= min_coherence) & (est.omega > 0) & np.isfinite(est.h1)
    any_ok = bool(np.any(ok))

    def deviation(ref, stat=np.max):
        """``stat`` of |20 log10 |H1/ref|| over the coherent bins (None if there are none)."""
        return float(stat(np.abs(20 * np.log10(np.abs(est.h1[ok]) / np.abs(ref[ok]))))) if any_ok else None

    gain = np.abs(est.h1)
    peak = int(np.argmax(np.where(ok, gain, -np.inf))) if any_ok else None
    return {
        "signal": exp.signal,
        "segments": est.segments,
        "coherent_bins": int(np.sum(ok)),
        "bins": int(est.omega.size - 1),
        "coherent_up_to_rad_s": float(est.omega[ok].max()) if any_ok else None,
        "peak_gain": None if peak is None else float(gain[peak]),
        "peak_gain_frequency_rad_s": None if peak is None else float(est.omega[peak]),
        "peak_control_effort_nm": float(np.max(np.abs(exp.run.u))),
        **_limit_figures(exp),
        "max_deviation_from_sampled_db": deviation(exp.sampled),
        "max_deviation_from_miso_db": deviation(exp.miso),
        "p95_deviation_from_miso_db": deviation(exp.miso, lambda d: np.percentile(d, 95)),
        "min_coherence": min_coherence,
        "quantisation": exp.quantisation,
    }


def _limit_figures(exp: Experiment) -> dict:
    """The torque limit, the delay and the samples (and time) whose command passed the limit."""
    tb = exp.testbed
    if tb is None:  # an experiment made by hand: the default testbed's limit, no rate known
        over = int(np.sum(np.abs(exp.run.u) > SATURATION))
        at = {"samples": over, "fraction": over / max(exp.run.u.size, 1), "seconds": None}
    else:
        at = time_at_limit(exp.run, tb)
    return {
        "torque_limit_nm": SATURATION if tb is None else tb.saturation,
        "delay_samples": 0 if tb is None else tb.delay,
        "saturated_samples": at["samples"],
        "time_at_limit_fraction": at["fraction"],
        "time_at_limit_s": at["seconds"],
    }
