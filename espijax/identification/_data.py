"""Measured data for identification: a frequency-response CSV, or a time series turned into one by H1.

Frequency-response CSV: a header with ``frequency_rad_s`` and, for each measured output y in
{``q``, ``theta``}, ``y_mag_db`` and ``y_phase_deg`` (the response y/u to the motor torque u),
optionally ``y_coherence`` (γ² in [0, 1]). Frequencies positive and strictly increasing. The file
does not say how it was measured: ``rate`` and ``hold`` (`read_frf_csv`) say whether its responses
are those of sampled signals (zoh, foh: an H1 estimate of a digital drive's record, such as the
``frf.csv`` that `identify` writes for a time series) or of the continuous plant (none).

Time-series CSV: the header ``time_s,u,q,theta`` at a constant rate (relative jitter at
most 1e-6 of the step). A periodic u (`periodic_excitation`: the testbed's multisine) is estimated
by H1 over its whole periods, unwindowed (leakage-free from the first bin); any other through the
H1 estimator (`h1_estimate`) with segments of
`SEGMENT_SECONDS` (10 s: 0.63 rad/s bins, fine enough for a lightly damped resonance), a
Hann window, 50 % overlap, bins from the 10th (below it the window's leakage from the
rigid-body mode biases H1) up to 2π·rate/20 rad/s (942 rad/s at 3 kHz; past the plant's
measurable range the coherence drops and the fit drops those bins); these are the options
of `frf_from_time_series`. The responses are those of the sampled signals, and the fit
compares them with the sampled plant.

Every malformed file is refused with one `InputError` that names the file and the row or
column.
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path
from typing import NamedTuple

import numpy as np

from .._artefact import write_atomic
from .._errors import InputError
from .._limits import check_range
from ..testbed import h1_estimate, hann
from ._csv import Table, read_columns, read_table
from ._model import HOLDS

OUTPUTS = ("q", "theta")
#: H1 defaults for a time series: segment length [s], overlap; bins up to 2π·rate/MAX_FREQUENCY_DIVISOR
SEGMENT_SECONDS = 10.0
OVERLAP = 0.5
MAX_FREQUENCY_DIVISOR = 20.0
#: the first bins dropped: the Hann window's leakage biases H1 where |H| ~ 1/ω² falls steeply
MIN_BIN = 10


class TimeSeries(NamedTuple):
    """A measured record at a constant rate: ``u`` (n,) the motor torque [N m], ``outputs`` name ->
    (n,) [rad] for q and θ, ``rate`` [Hz], and the band analysed, bins up to ``max_frequency`` [rad/s].

    Parameters
    ----------
    u : numpy.ndarray (n,)
        The motor torque [N m].
    outputs : dict
        "q", "theta" -> (n,) angles [rad].
    rate : float
        The sampling rate [Hz].
    max_frequency : float
        The highest bin analysed [rad/s].
    source : str
        The file.

    Raises
    ------
    Nothing.
    """

    u: np.ndarray
    outputs: dict
    rate: float
    max_frequency: float
    source: str


class FRFData(NamedTuple):
    """Measured responses to u: ``omega`` (N,) [rad/s]; ``responses`` name -> complex (N,);
    ``coherence`` name -> (N,) in [0, 1] or None (no coherence given); ``sample_rate`` [Hz]
    where the responses are those of sampled signals (H1 of a time series), else None;
    ``hold`` how u was reconstructed between those samples: "zoh" or "foh" (the sampled plant,
    `sampled_plant_responses`), "none" (the continuous plant: an FRF CSV without a rate, or a series
    of a continuous u) or "auto" (a series, or an FRF CSV with a rate: `identify` tries each);
    ``series`` the time series the responses were estimated from (None for a frequency-response CSV),
    which the record fit (`fit_record`) reads.

    Parameters
    ----------
    omega : numpy.ndarray (N,)
        Frequencies [rad/s].
    responses : dict
        "q", "theta" -> complex (N,) responses to u [rad/(N m)].
    coherence : dict
        Name -> γ² (N,) or None.
    source : str
        The file.
    sample_rate : float or None
        [Hz] for sampled responses, else None.
    hold : str
        "zoh", "foh", "none" or "auto".
    series : TimeSeries or None
        The record the responses came from.

    Raises
    ------
    Nothing.
    """

    omega: np.ndarray
    responses: dict
    coherence: dict
    source: str
    sample_rate: float | None = None
    hold: str = "none"
    series: TimeSeries | None = None


def read_frf_csv(path: str, rate: float | None = None, hold: str = "auto") -> FRFData:
    """A frequency-response CSV (module docstring). ``rate`` [Hz]: the sample rate of the signals the
    responses were estimated from (None: not sampled, or not known); ``hold``: how u was reconstructed
    between those samples, "zoh", "foh" (both need ``rate``), "none" (the continuous plant) or "auto"
    (with a rate `identify` tries each hold and keeps the most likely; without one, "none").

    Parameters
    ----------
    path : str
        The CSV.
    rate : float or None
        The sample rate [Hz] of the signals the responses were estimated from (None: not sampled or not known).
    hold : str
        "zoh", "foh" (both need ``rate``), "none" or "auto" (default; without a rate: "none").

    Returns
    -------
    FRFData
        The responses, with the rate and hold given.

    Raises
    ------
    InputError
        A file that is not a regular readable CSV within its size cap, a missing column, a cell that is not
        a number or out of its range, non-increasing frequencies or a non-constant time step, a coherence
        outside [0, 1] (file, row and column named); a sampled hold without a rate, a bin above the Nyquist
        frequency π·rate.
    """
    return _frf(path, *read_table(path), rate, hold)


def _frf_hold(path: str, omega: np.ndarray, rate: float | None, hold: str) -> str:
    """The hold of a frequency-response CSV, checked against its ``rate`` (`read_frf_csv`)."""
    if hold not in (*HOLDS, "auto"):
        raise InputError(f"--hold must be one of {', '.join(HOLDS)} or auto, got {hold!r}")
    if rate is None:
        if hold in ("zoh", "foh"):
            raise InputError(f"--hold {hold}: {path} is a frequency-response CSV; give its sample rate with --rate HZ")
        return "none"
    if not (math.isfinite(rate) and rate > 0):
        raise InputError(f"--rate must be a positive number of Hz, got {rate!r}")
    check_range("rate", rate, "--rate")
    nyquist = math.pi * rate
    if hold != "none" and omega[-1] > nyquist:
        row = int(np.argmax(omega > nyquist)) + 2
        raise InputError(
            f"--rate {rate:g}: {path}, row {row}: {omega[row - 2]:.6g} rad/s is above the Nyquist frequency "
            f"π·rate = {nyquist:.6g} rad/s (a sampled response repeats there)"
        )
    return hold


def _frf(path: str, header: list[str], rows: Table, rate=None, hold="none") -> FRFData:
    if "frequency_rad_s" not in header:
        raise InputError(f"{path}: missing column 'frequency_rad_s'")
    outputs = [y for y in OUTPUTS if f"{y}_mag_db" in header or f"{y}_phase_deg" in header]
    if not outputs:
        raise InputError(f"{path}: missing columns: give q_mag_db and q_phase_deg, or theta_mag_db and theta_phase_deg")
    for y in outputs:
        for col in (f"{y}_mag_db", f"{y}_phase_deg"):
            if col not in header:
                raise InputError(f"{path}: missing column {col!r}")
    names = ["frequency_rad_s"] + [c for y in outputs for c in (f"{y}_mag_db", f"{y}_phase_deg", f"{y}_coherence")]
    cols = read_columns(path, header, rows, [n for n in names if n in header])
    w = cols["frequency_rad_s"]
    bad = np.flatnonzero(w <= 0)
    if bad.size:
        raise InputError(f"{path}: row {bad[0] + 2}, column 'frequency_rad_s': frequencies must be positive")
    bad = np.flatnonzero(np.diff(w) <= 0)
    if bad.size:
        raise InputError(f"{path}: row {bad[0] + 3}, column 'frequency_rad_s': frequencies must increase strictly")
    responses, coherence = {}, {}
    for y in outputs:
        responses[y] = 10.0 ** (cols[f"{y}_mag_db"] / 20.0) * np.exp(1j * np.radians(cols[f"{y}_phase_deg"]))
        g = cols.get(f"{y}_coherence")
        if g is not None:
            bad = np.flatnonzero((g < 0) | (g > 1))
            if bad.size:
                raise InputError(f"{path}: row {bad[0] + 2}, column '{y}_coherence': must be in [0, 1]")
        coherence[y] = g
    hold = _frf_hold(path, w, rate, hold)
    rate = None if hold == "none" else float(rate)
    return FRFData(w, responses, coherence, f"frequency-response CSV {path}", rate, hold)


def frf_from_time_series(
    path: str,
    segment_seconds: float = SEGMENT_SECONDS,
    overlap: float = OVERLAP,
    max_frequency: float | None = None,
    hold: str = "auto",
) -> tuple[FRFData, dict]:
    """A time-series CSV through H1 (Hann window): the FRF up to ``max_frequency`` [rad/s] (default
    2π·rate/20) and the series' figures (rate, duration). ``hold``: how u was reconstructed between
    samples: held (zoh, a digital drive) or linear (foh, ``scipy.signal.lsim``'s default), so the fit
    compares with the sampled plant; "none" compares with the continuous one (u itself continuous,
    only sampled for the file); "auto" (the default) lets `identify` try each. The series itself
    rides along (``FRFData.series``).

    Parameters
    ----------
    path : str
        The CSV, ``time_s,u,q,theta`` at a constant rate.
    segment_seconds : float
        The H1 segment [s] (default 10).
    overlap : float
        The segments' overlap in [0, 1) (default 0.5).
    max_frequency : float or None
        The highest bin [rad/s] (None: 2π·rate/20).
    hold : str
        "zoh", "foh", "none" or "auto" (default).

    Returns
    -------
    tuple of FRFData, dict
        The H1 estimate (with the series), and ``{rate_hz, seconds, segments, overlap}``.

    Raises
    ------
    InputError
        A file that is not a regular readable CSV within its size cap, a missing column, a cell that is not
        a number or out of its range, non-increasing frequencies or a non-constant time step, a coherence
        outside [0, 1] (file, row and column named); a bad ``hold`` or ``overlap``, a record shorter than one
    segment.
    """
    return _series(path, *read_table(path), segment_seconds, overlap, max_frequency, hold)


def _series(path, header, rows, segment_seconds, overlap, max_frequency, hold) -> tuple[FRFData, dict]:
    if hold not in (*HOLDS, "auto"):
        raise InputError(f"--hold must be one of {', '.join(HOLDS)} or auto, got {hold!r}")
    for col in ("time_s", "u", "q", "theta"):
        if col not in header:
            raise InputError(f"{path}: missing column {col!r} (a time series has time_s,u,q,theta)")
    cols = read_columns(path, header, rows, ["time_s", "u", "q", "theta"])
    t = cols["time_s"]
    if t.size < 4:
        raise InputError(f"{path}: {t.size} samples, too few for a frequency response")
    dt = np.diff(t)
    step = (t[-1] - t[0]) / (t.size - 1)
    typical = float(np.median(dt))  # a glitch in one time stamp (the last one too) is blamed on its own row
    if not (step > 0 and typical > 0):
        raise InputError(f"{path}: column 'time_s' must increase")
    bad = np.flatnonzero(np.abs(dt - typical) > 1e-6 * typical)
    if bad.size == 0:
        bad = np.flatnonzero(np.abs(dt - step) > 1e-6 * step)
    if bad.size:
        raise InputError(
            f"{path}: row {bad[0] + 3}, column 'time_s': the time step {dt[bad[0]]:.9g} s differs from "
            f"{typical:.9g} s (a constant rate is needed)"
        )
    rate = 1.0 / step
    segment = int(round(segment_seconds * rate))
    if not 0 <= overlap < 1:
        raise InputError(f"--overlap must be in [0, 1), got {overlap!r}")
    period = periodic_excitation(cols["u"])
    if period is None and (segment < 8 or segment > t.size):
        raise InputError(
            f"{path}: {t.size} samples at {rate:.6g} Hz do not hold one {segment_seconds:g} s segment; "
            "give a shorter --segment-seconds"
        )
    responses, coherence = {}, {}
    top = max_frequency if max_frequency is not None else 2.0 * np.pi * rate / MAX_FREQUENCY_DIVISOR
    if period is not None:  # whole periods, unwindowed: leakage-free from the first bin
        segment, window, overlap, first = period, np.ones(period), 0.0, 1
    else:
        window, first = hann(segment), MIN_BIN
    for y in OUTPUTS:
        est = h1_estimate(cols["u"], cols[y], rate, segment, window, overlap)
        keep = (est.omega >= first * est.omega[1]) & (est.omega <= top)
        responses[y], coherence[y] = est.h1[keep], est.coherence[keep]
        omega, segments = est.omega[keep], est.segments
    info = {"rate_hz": rate, "seconds": float(t[-1] - t[0] + step), "segments": segments, "overlap": overlap}
    info |= {"segment_seconds": segment / rate, "max_frequency_rad_s": float(top), "periodic": period is not None}
    how = f"{segments} periods of a periodic u, unwindowed" if period is not None else f"Hann, {segments} segments"
    source = f"time series {path} (H1, {how})"
    info["hold"] = hold
    series = TimeSeries(cols["u"], {y: cols[y] for y in OUTPUTS}, rate, float(top), f"time series {path}")
    return FRFData(omega, responses, coherence, source, rate, hold, series), info


#: u repeats to this fraction of its largest value where a record is taken as periodic
PERIODIC_TOLERANCE = 1e-9


def periodic_excitation(u: np.ndarray) -> int | None:
    """The shortest period [samples] of u (n,) that divides the record into at least two whole periods
    (u_{i+P} = u_i within `PERIODIC_TOLERANCE` of max |u|; at least 8 samples), or None (u not periodic,
    or all zero). Such a record (the testbed's multisine plant test) is estimated one period per segment
    without a window: the DFT of a period of a periodic steady state is exact, leakage-free.

    Parameters
    ----------
    u : numpy.ndarray (n,)
        The recorded input.

    Returns
    -------
    int or None
        The period [samples], or None.

    Raises
    ------
    Nothing.
    """
    n, scale = u.size, float(np.max(np.abs(u))) if u.size else 0.0
    if scale == 0.0:
        return None
    for periods in range(n // 8, 1, -1):
        if n % periods == 0:
            p = n // periods
            if np.max(np.abs(u[p:] - u[:-p])) <= PERIODIC_TOLERANCE * scale:
                return p
    return None


def read_measurements(
    path: str,
    segment_seconds: float = SEGMENT_SECONDS,
    overlap: float = OVERLAP,
    max_frequency: float | None = None,
    hold: str = "auto",
    rate: float | None = None,
) -> tuple[FRFData, dict | None]:
    """Either kind of CSV, read once: a time series (``time_s`` in the header) through H1, with its
    figures (`frf_from_time_series`), or a frequency-response CSV (`read_frf_csv`: ``rate`` and
    ``hold``) with None. A time series has its own rate: a ``rate`` given with one is refused.

    Parameters
    ----------
    path : str
        The CSV.
    segment_seconds : float
        The H1 segment [s] (default 10).
    overlap : float
        The segments' overlap in [0, 1) (default 0.5).
    max_frequency : float or None
        The highest bin [rad/s] (None: 2π·rate/20).
    hold : str
        "zoh", "foh", "none" or "auto" (default).
    rate : float or None
        A frequency-response CSV's sample rate [Hz] (None: not sampled); refused with a time series.

    Returns
    -------
    tuple of FRFData, dict or None
        The data, and a time series's figures (None for a frequency-response CSV).

    Raises
    ------
    InputError
        A file that is not a regular readable CSV within its size cap, a missing column, a cell that is not
        a number or out of its range, non-increasing frequencies or a non-constant time step, a coherence
        outside [0, 1] (file, row and column named).
    """
    header, rows = read_table(path)
    if "time_s" in header:
        if rate is not None:
            raise InputError(f"--rate is for a frequency-response CSV: the time series {path} has its own rate")
        return _series(path, header, rows, segment_seconds, overlap, max_frequency, hold)
    return _frf(path, header, rows, rate, hold), None


def write_frf_csv(path: Path, data: FRFData) -> Path:
    """The frequency-response CSV of ``data`` (the format `read_frf_csv` reads).

    Parameters
    ----------
    path : Path
        The file (written atomically).
    data : FRFData
        The responses.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    OSError
        The file cannot be written.
    """
    cols = ["frequency_rad_s"]
    for y in data.responses:
        cols += [f"{y}_mag_db", f"{y}_phase_deg"] + ([f"{y}_coherence"] if data.coherence.get(y) is not None else [])
    fh = io.StringIO(newline="")
    w = csv.writer(fh)
    w.writerow(cols)
    for k, omega in enumerate(data.omega):
        row = [repr(float(omega))]
        for y, h in data.responses.items():
            row += [repr(float(20 * np.log10(abs(h[k])))), repr(float(np.degrees(np.angle(h[k]))))]
            if data.coherence.get(y) is not None:
                row.append(repr(float(data.coherence[y][k])))
        w.writerow(row)
    write_atomic(path, fh.getvalue())
    return path
