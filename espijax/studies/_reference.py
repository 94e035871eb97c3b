"""Fig 3.5 and 3.6: the ESπV reference model's step response, impedance Z_V and tracking R_V."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .._plot import bode, db, new_figure
from ..model import (
    transfer_functions,
)
from ..response import (
    freqresp,
    step_response,
)
from ._common import Artifact, StudyContext, controller, markdown, save


def fig_reference(ctx: StudyContext, out: Path) -> Artifact:
    """Fig 3.5 (ESπV step response) and Fig 3.6 (Z_V and R_V)."""
    tfs = transfer_functions(2, controller(2))
    t = np.linspace(0, 1.0, 400 if ctx.quick else 2000)
    y = step_response(tfs["R_V"], t)
    fig, ax = new_figure(figsize=(7, 3.5))
    ax.plot(t, y, label="ESπV (K_V=200, ζ=0.7)")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("link position q / q_d [-]")
    ax.grid(alpha=0.3)
    ax.legend()
    ax.set_title("Fig 3.5: step response of ESπV")
    f1 = save(ctx, fig, out, "fig3_5_espiv_step")
    w = np.logspace(0, 3, 800)
    zv, rv = np.asarray(freqresp(tfs["Z_V"], w)), np.asarray(freqresp(tfs["R_V"], w))
    w_min = math.sqrt(200.0 / 1.0)
    fig, ax = new_figure(2, 1, figsize=(7, 6), sharex=True)
    bode(ax, w, zv, "Z_V = τ_ext/q̇ [N m s/rad]")
    bode(ax, w, rv, "R_V = q/q_d")
    ax[0].axvline(w_min, color="k", ls=":", lw=1)
    ax[0].annotate(
        f"lowest impedance {w_min:.1f} rad/s",
        (w_min, db(np.min(np.abs(zv)))),
        xytext=(20, -25),
        textcoords="offset points",
    )
    ax[0].legend()
    ax[0].set_title("Fig 3.6: reference impedance and tracking of ESπV")
    f2 = save(ctx, fig, out, "fig3_6_espiv_bode")
    overshoot = 100 * (y.max() - 1)
    table = markdown(["quantity", "value"], [["lowest |Z_V| at [rad/s]", w_min], ["step overshoot [%]", overshoot]])
    return Artifact("reference", "ESπV reference (Fig 3.5, 3.6)", f1 + f2, table)
