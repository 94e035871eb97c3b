"""Fig 3.5 and 3.6: the ESπV reference model's step response, impedance Z_V and tracking R_V."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .._plot import db, new_figure, phase_ticks
from ..model import (
    transfer_functions,
)
from ..response import (
    freqresp,
    step_response,
)
from ._common import Artifact, StudyContext, controller, markdown, model_phase, save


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
    phases = {"Z_V": model_phase(tfs["Z_V"], w), "R_V": model_phase(tfs["R_V"], w)}
    w_min = math.sqrt(200.0 / 1.0)
    # one unit per axis: |Z_V| [dB re 1 N m s/rad] and |R_V| [dB] apart, the phases (both deg) together
    fig, ax = new_figure(3, 1, figsize=(7, 8), sharex=True)
    ax[0].semilogx(w, db(zv), "C0", label="Z_V = τ_ext/q̇")
    ax[1].semilogx(w, db(rv), "C1", label="R_V = q/q_d")
    ax[2].semilogx(w, phases["Z_V"], "C0", label="Z_V")
    ax[2].semilogx(w, phases["R_V"], "C1", label="R_V")
    ax[0].set_ylabel("|Z_V| [dB re 1 N m s/rad]")
    ax[1].set_ylabel("|R_V| [dB]")
    ax[2].set_ylabel("phase [deg]")
    ax[2].set_xlabel("frequency ω [rad/s]")
    for a in ax:
        a.grid(True, which="both", alpha=0.3)
        a.axvline(w_min, color="k", ls=":", lw=1)
        a.legend(loc="lower left" if a is not ax[0] else "upper center", fontsize=9)
    phase_ticks(ax[2])
    ax[0].annotate(
        f"lowest impedance {w_min:.1f} rad/s",
        (w_min, db(np.min(np.abs(zv)))),
        xytext=(20, 10),
        textcoords="offset points",
    )
    ax[0].set_title("Fig 3.6: reference impedance and tracking of ESπV")
    f2 = save(ctx, fig, out, "fig3_6_espiv_bode")
    overshoot = 100 * (y.max() - 1)
    table = markdown(["quantity", "value"], [["lowest |Z_V| at [rad/s]", w_min], ["step overshoot [%]", overshoot]])
    captions = {
        "fig3_5_espiv_step": "Step response q/q_d of the reference model ESπV (K_V = 200 N m/rad, ζ = 0.7; "
        "thesis Fig 3.5).",
        "fig3_6_espiv_bode": "Bode plot of ESπV (thesis Fig 3.6): the reference impedance Z_V = M s + D_V + K_V/s "
        "and the tracking R_V = q/q_d, each magnitude on its own axis (different units), the phases together; "
        f"dotted: ω = √(K_V/M) = {w_min:.1f} rad/s, the lowest |Z_V|.",
    }
    return Artifact(
        "reference",
        "ESπV reference (Fig 3.5, 3.6)",
        f1 + f2,
        table,
        data={"omega": w, "phase": phases},
        captions=captions,
        table_captions=["The frequency of the lowest reference impedance and the overshoot of ESπV's step response."],
    )
