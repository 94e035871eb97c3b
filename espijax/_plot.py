"""Plotting helpers of the studies and the command line: figures through matplotlib's object API (no pyplot,
no global backend).

Conventions: Bode plots in dB and degrees over a log frequency axis in rad/s, magnitude and
phase both drawn; the phase of a rational function is the continuous sum of its factors'
phases (`rational_phase_deg`: one branch for every plot of the same function, a pole pair on
the imaginary axis a −180° step as the limit of a damped one), measured phases are unwrapped
and put on the model's branch (`anchored_phase_deg`). Constraint bands shaded, every axis
labelled with one unit, legends beside or below the data, figures written at `DPI` in the
`FORMATS`. matplotlib is imported where a figure is made, so ``import espijax`` does not load it.
"""

from __future__ import annotations

import threading
from pathlib import Path

import numpy as np

from ._errors import InputError

#: resolution of every raster figure [dots per inch]
DPI = 150
#: the file formats a figure is written in (``--format``)
FORMATS = ("png", "svg", "pdf")


def preload() -> threading.Thread:
    """Import matplotlib's figure and Agg backend on a background thread (started, returned), so that a
    figure drawn later in this process finds them loaded: a verb that fits first (``identify``) imports
    matplotlib while its compiled programs run, on a core they leave idle."""

    def load():
        import matplotlib.backends.backend_agg  # noqa: F401  (only where a plot is drawn)
        import matplotlib.figure  # noqa: F401

    # not a daemon: an exit right after it (a refused fit) waits for the import rather than interrupting it
    thread = threading.Thread(target=load, name="espijax-matplotlib")
    thread.start()
    return thread


def new_figure(nrows: int = 1, ncols: int = 1, figsize=(7, 4), **subplots):
    """``(figure, axes)`` like ``pyplot.subplots``, on a `matplotlib.figure.Figure` of its own."""
    from matplotlib.figure import Figure  # only where a plot is drawn: `import espijax` stays light

    fig = Figure(figsize=figsize)
    return fig, fig.subplots(nrows, ncols, **subplots)


def check_format(fmt: str, name: str = "--figure-format") -> str:
    """``fmt`` if it is one of `FORMATS`; else `InputError` naming ``name``."""
    if fmt not in FORMATS:
        raise InputError(f"{name}: unknown figure format {fmt!r} (use {', '.join(FORMATS)})")
    return fmt


def save(fig, out: Path, name: str, fmt: str = "png", stamp: str | None = None, tight: bool = True) -> Path:
    """Write ``out/name.<fmt>`` (`DPI` dots per inch) and return its path.

    ``fmt``: one of `FORMATS`; ``stamp``: a line written in small red type above the figure's
    upper left corner, clear of every axes and legend (the studies' quick mode), or None;
    ``tight``: crop to the tight bounding box of the figure's contents (matplotlib then draws the
    figure twice: once to measure it), or, False, write the figure as laid out (one draw: the caller
    fixed its margins, `fixed_margins`; no stamp).
    """
    check_format(fmt, "format")
    if stamp and not tight:
        raise ValueError("save: a stamp is written outside the figure, in its tight bounding box only")
    if stamp:
        fig.text(0.005, 1.0, stamp, ha="left", va="bottom", fontsize=7.5, color="tab:red")
    path = out / f"{name}.{fmt}"
    fig.savefig(path, dpi=DPI, bbox_inches="tight" if tight else None, format=fmt)
    return path


def fixed_margins(area: tuple[float, float], left: float, right: float, bottom: float, top: float) -> dict:
    """``figsize`` and ``gridspec_kw`` (`new_figure`'s keywords) of a figure whose subplots fill an ``area``
    (width, height) [in] with these margins [in] around it (for the tick labels, axis labels and titles):
    a layout fixed before drawing, so `save` with ``tight=False`` draws the figure once."""
    width, height = area[0] + left + right, area[1] + bottom + top
    edges = {"left": left / width, "right": 1 - right / width, "bottom": bottom / height, "top": 1 - top / height}
    return {"figsize": (width, height), "gridspec_kw": edges}


def db(x):
    """``20 log10 |x|``."""
    return 20 * np.log10(np.abs(x))


def phase_deg(x):
    """Unwrapped phase of the samples x (...,) in degrees, on the branch of its first sample's principal angle."""
    return np.degrees(np.unwrap(np.angle(x)))


def _factor_phase(omega: np.ndarray, roots: np.ndarray, scale: float) -> np.ndarray:
    """``Σ_r arg(1 − jω/r)`` [rad] over the nonzero roots r, each continuous in ω from 0 at ω = 0.

    ``1 − jω/r`` stays in the upper half plane for a root in the left half plane (0 → π/2 for a real
    one) and in the lower for one in the right (0 → −π/2); a root on the imaginary axis (|Re r| ≤
    1e-9 ``scale``) is taken as the limit of a damped one: a step of π at ω = Im r > 0.
    """
    total = np.zeros_like(omega)
    for r in roots:
        v = 1.0 - 1j * omega / r
        if abs(np.real(r)) <= 1e-9 * scale:
            total += np.where(v.real >= 0.0, 0.0, np.pi)
        else:
            total += np.angle(v)
    return total


def _scaled_roots(coeffs) -> tuple[np.ndarray, int, float, float]:
    """``(nonzero roots, roots at 0, lowest nonzero coefficient, root scale)`` of a descending
    polynomial, its variable scaled by ``|a_0/a_n|^(1/n)`` before `numpy.roots` (coefficients over
    many decades)."""
    c = np.trim_zeros(np.asarray(coeffs, dtype=float), "f")
    if c.size == 0:
        raise ValueError("rational_phase_deg: a zero polynomial has no phase")
    tail = int(np.flatnonzero(c)[-1])  # c[tail] is the lowest nonzero coefficient: c.size - 1 - tail roots at 0
    c, at_zero = c[: tail + 1], c.size - 1 - tail
    w = abs(c[-1] / c[0]) ** (1.0 / tail) if tail > 0 else 1.0
    scaled = c * w ** np.arange(tail, -1, -1) / w**tail  # p(w t) / w^n: the same leading coefficient
    return np.roots(scaled) * w, at_zero, float(c[-1]), w


def rational_phase_deg(num, den, omega) -> np.ndarray:
    """Phase of ``H = num/den`` at s = jω [deg], continuous, on the branch its low-frequency form fixes.

    With H = k s^n Π(1 − s/z)/Π(1 − s/p) (k the ratio of the lowest nonzero coefficients, n the
    roots at the origin of num less those of den): ``arg H = arg k + 90° n + Σ_z arg(1 − jω/z) −
    Σ_p arg(1 − jω/p)`` (`_factor_phase`; arg k = 0° or −180°). Continuous wherever H has no root
    on the imaginary axis, a −180° (+180°) step at an undamped pole (zero) pair, −90° per
    integrator at low frequency: every plot of the same function is on the same branch, damped or
    not. Equal to ``angle(H(jω))`` modulo 360°.

    num, den: descending coefficients (numpy's order, `Rational.coefficients`); omega (n,) rad/s > 0.
    Returns (n,) degrees.
    """
    w = np.asarray(omega, dtype=float)
    zeros, nz, a, sz = _scaled_roots(num)
    poles, npl, b, sp = _scaled_roots(den)
    lead = 0.0 if a / b > 0 else -np.pi
    return np.degrees(lead + (nz - npl) * np.pi / 2 + _factor_phase(w, zeros, sz) - _factor_phase(w, poles, sp))


def anchored_phase_deg(h, reference_deg) -> np.ndarray:
    """Phase of measured samples h (n,) [deg] on the model's branch: at each sample the angle of h
    moved by the multiple of 360° nearest to ``reference_deg`` (n,), the model's phase at the same
    frequency, so ``result − reference ∈ [−180°, 180°)`` (noisy bins cannot unwrap the rest astray)."""
    ref = np.asarray(reference_deg, dtype=float)
    return ref + (np.degrees(np.angle(h)) - ref + 180.0) % 360.0 - 180.0


def bode(axes, omega, h, label, phase=None, **kw):
    """Magnitude (dB) and phase (deg) of h on the two axes; ``phase`` [deg] where given (a model's
    `rational_phase_deg`), else h's unwrapped phase."""
    axes[0].semilogx(omega, db(h), label=label, **kw)
    axes[1].semilogx(omega, phase_deg(h) if phase is None else phase, label=label, **kw)
    axes[0].set_ylabel("magnitude [dB]")
    axes[1].set_ylabel("phase [deg]")
    axes[1].set_xlabel("frequency ω [rad/s]")
    for a in axes:
        a.grid(True, which="both", alpha=0.3)


def phase_ticks(ax) -> None:
    """Phase axis ticks at multiples of 90°."""
    from matplotlib.ticker import MultipleLocator  # only where a plot is drawn

    lo, hi = ax.get_ylim()
    ax.yaxis.set_major_locator(MultipleLocator(90.0 if hi - lo <= 720 else 180.0))


def band_plot(ax, w, zv, band=6.0):
    """The ±band impedance area around Z_V (shaded) and Z_V itself."""
    ax.fill_between(w, db(zv) - band, db(zv) + band, color="tab:green", alpha=0.15, label=f"±{band:g} dB band")
    ax.semilogx(w, db(zv), "k--", lw=1, label="ESπV")
    ax.set_xscale("log")
    ax.set_ylabel("|Z| [dB re 1 N m s/rad]")
    ax.set_xlabel("frequency ω [rad/s]")
    ax.grid(alpha=0.3, which="both")


def no_minor_labels(axis) -> None:
    """Hide the minor tick labels of a log axis (they overlap on short decades)."""
    from matplotlib.ticker import NullFormatter  # only where a plot is drawn

    axis.set_minor_formatter(NullFormatter())
