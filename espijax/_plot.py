"""Plotting helpers of the studies and the command line: figures through matplotlib's object API (no pyplot,
no global backend).

Conventions: Bode plots in dB and degrees over a log frequency axis in rad/s,
constraint bands shaded, every axis labelled with its unit, legends naming
variant and parameters. matplotlib is imported where a figure is made, so
``import espijax`` does not load it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


def new_figure(nrows: int = 1, ncols: int = 1, figsize=(7, 4), **subplots):
    """``(figure, axes)`` like ``pyplot.subplots``, on a `matplotlib.figure.Figure` of its own."""
    from matplotlib.figure import Figure  # only where a plot is drawn: `import espijax` stays light

    fig = Figure(figsize=figsize)
    return fig, fig.subplots(nrows, ncols, **subplots)


def save(fig, out: Path, name: str) -> Path:
    """Write ``out/name.png`` (110 dpi, tight) and return its path."""
    path = out / f"{name}.png"
    fig.savefig(path, dpi=110, bbox_inches="tight")
    return path


def db(x):
    """``20 log10 |x|``."""
    return 20 * np.log10(np.abs(x))


def phase_deg(x):
    """Unwrapped phase of x in degrees."""
    return np.degrees(np.unwrap(np.angle(x)))


def bode(axes, omega, h, label, **kw):
    """Magnitude (dB) and phase (deg) of h on the two axes."""
    axes[0].semilogx(omega, db(h), label=label, **kw)
    axes[1].semilogx(omega, phase_deg(h), label=label, **kw)
    axes[0].set_ylabel("magnitude [dB]")
    axes[1].set_ylabel("phase [deg]")
    axes[1].set_xlabel("frequency ω [rad/s]")
    for a in axes:
        a.grid(True, which="both", alpha=0.3)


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
