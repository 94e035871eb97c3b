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
    # one unit per axis: N [N m/rad], the weight w_N [rad/(N m)], and the objective's two entries [-]
    fig, ax = new_figure(3, 1, figsize=(7, 9), sharex=True, gridspec_kw={"height_ratios": [3, 1.4, 3]})
    for named, style in ((START[2], "--"), (opt, "-")):
        c = controller(2, named)
        fr = frequency_responses(2, c, jnp.asarray(w))
        lab = label(2, named)
        ax[0].semilogx(w, db(fr["N"]), style, label=f"N, {lab}")
        ax[2].semilogx(w, db(weighted_noise(fr, w)), style, label=f"w_N N, {lab}")
        ax[2].semilogx(w, db(fr["D"]), style, label=f"D, {lab}")
        ev = evaluate(2, c)
        rows.append([lab, ev.hinf, ev.peak_frequency])
    ax[1].semilogx(w, db(150.0 / (1j * w + 100.0) ** 3), "k:", label="w_N = 150/(s+100)³")
    ax[0].set_ylabel("|N| = |u/n| [dB re 1 N m/rad]")
    ax[1].set_ylabel("|w_N| [dB re 1 rad/(N m)]")
    ax[2].set_ylabel("|w_N N|, |D| = |u/τ_ext| [dB]")
    ax[2].set_xlabel("frequency ω [rad/s]")
    for a in ax:
        a.grid(alpha=0.3, which="both")
    ax[0].legend(fontsize=7, loc="upper left")
    ax[1].legend(fontsize=7, loc="lower left")
    # the entries' curves fill the last panel: its legend below it
    ax[2].legend(fontsize=7, loc="upper left", bbox_to_anchor=(0.0, -0.16), ncol=2, frameon=False)
    ax[0].set_title("Fig 3.11 / 4.5 / 4.6: noise and disturbance of ESπ2, start vs optimum")
    f = save(ctx, fig, out, "fig4_5_4_6_noise_disturbance")
    table = markdown(["ESπ2", "‖[w_N N, D]‖∞", "peak at [rad/s]"], rows)
    caption = (
        "ESπ2 at its Table 3.4 start (dashed) and at its certified optimum (solid) (thesis Figs 3.11, 4.5, 4.6): the "
        "noise response N = u/n, the noise weight w_N, and the objective's two entries w_N N and D = u/τ_ext, whose "
        "joint peak is ‖[w_N N, D]‖∞."
    )
    return Artifact(
        "noise_disturbance",
        "Noise and disturbance of ESπ2 (Fig 3.11, 4.5, 4.6)",
        f,
        table,
        captions={"fig4_5_4_6_noise_disturbance": caption},
        table_captions=["The objective ‖[w_N N, D]‖∞ of ESπ2 at its start and at its optimum, and its peak frequency."],
    )
