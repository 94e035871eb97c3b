"""Fig 3.11, 4.5, 4.6: noise N (weighted) and disturbance D of ESπ2, start against optimum."""

from __future__ import annotations

from pathlib import Path

import jax.numpy as jnp
import numpy as np

from .._plot import db, new_figure
from ..model import (
    START,
)
from ..response import (
    evaluate,
    frequency_responses,
)
from ._common import Artifact, StudyContext, controller, label, markdown, save, weighted_noise


def fig_noise_disturbance(ctx: StudyContext, out: Path) -> Artifact:
    """Fig 3.11, 4.5, 4.6: N (weighted) and D of ESπ2 before and after optimisation."""
    opt = ctx.optimum_named(2)
    w = np.logspace(0, 4, 1000)
    rows = []
    fig, ax = new_figure(2, 1, figsize=(7, 7), sharex=True)
    for named, style in ((START[2], "--"), (opt, "-")):
        c = controller(2, named)
        fr = frequency_responses(2, c, jnp.asarray(w))
        lab = label(2, named)
        ax[0].semilogx(w, db(fr["N"]), style, label=f"N, {lab}")
        ax[0].semilogx(w, db(weighted_noise(fr, w)), style, label=f"w_N N, {lab}")
        ax[1].semilogx(w, db(fr["D"]), style, label=f"D, {lab}")
        ev = evaluate(2, c)
        rows.append([lab, ev.hinf, ev.peak_frequency])
    ax[0].semilogx(w, db(150.0 / (1j * w + 100.0) ** 3), "k:", label="w_N = 150/(s+100)³")
    ax[0].set_ylabel("|u/n| [dB re 1 N m/rad]")
    ax[1].set_ylabel("|u/τ_ext| [dB]")
    ax[1].set_xlabel("frequency ω [rad/s]")
    for a in ax:
        a.grid(alpha=0.3, which="both")
        a.legend(fontsize=7)
    ax[0].set_title("Fig 3.11 / 4.5 / 4.6: noise and disturbance of ESπ2, start vs optimum")
    f = save(ctx, fig, out, "fig4_5_4_6_noise_disturbance")
    table = markdown(["ESπ2", "‖[w_N N, D]‖∞", "peak at [rad/s]"], rows)
    return Artifact("noise_disturbance", "Noise and disturbance of ESπ2 (Fig 3.11, 4.5, 4.6)", f, table)
