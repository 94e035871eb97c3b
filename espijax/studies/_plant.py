"""Fig 3.1 and 3.3: the plant G and the disturbance model G_d, undamped and with a spring damper."""

from __future__ import annotations

import math
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from .._plot import bode, new_figure, phase_ticks
from ..model import (
    Plant,
    Rational,
    poly,
    transfer_functions,
)
from ..response import (
    freqresp,
)
from ._common import Artifact, StudyContext, controller, markdown, model_phase, save


def fig_plant(ctx: StudyContext, out: Path) -> Artifact:
    """Fig 3.1 (G, G_d) and Fig 3.3 (plant with a ζ = 0.01 spring damper)."""
    p = Plant()
    w = np.logspace(0, 3, 600 if ctx.quick else 4000)
    tfs = transfer_functions(2, controller(2), p)
    w_pole = math.sqrt((p.B + p.M) * p.K / (p.B * p.M))
    w_zero = math.sqrt(p.K / p.B)
    phases = {}
    fig, ax = new_figure(2, 1, figsize=(7, 6), sharex=True)
    for key, tf, lab in (("G", tfs["G"], "G = q/u"), ("Gd", tfs["Gd"], "G_d = q/τ_ext")):
        phases[key] = model_phase(tf, w)
        bode(ax, w, np.asarray(freqresp(tf, w)), lab, phase=phases[key])
    ax[0].axvline(w_pole, color="k", ls=":", lw=1)
    ax[0].axvline(w_zero, color="gray", ls=":", lw=1)
    # labels in axes-fraction heights inside the axes: clear of the title whatever the peak's height
    at = ("data", "axes fraction")
    ax[0].annotate(
        f"resonance {w_pole:.1f} rad/s", (w_pole, 0.9), xycoords=at, xytext=(6, 0), textcoords="offset points", va="top"
    )
    ax[0].annotate(
        f"anti-resonance of G_d {w_zero:.1f} rad/s",
        (w_zero, 0.1),
        xycoords=at,
        xytext=(-6, 0),
        textcoords="offset points",
        ha="right",
        va="bottom",
    )
    ax[0].set_title("Fig 3.1: plant and disturbance model (M=1, B=0.598, K=374)")
    ax[1].legend(loc="lower left", fontsize=9)  # the phase's lower left is free of data
    phase_ticks(ax[1])
    f1 = save(ctx, fig, out, "fig3_1_plant_bode")

    zeta = 0.01
    Dk = 2 * zeta * math.sqrt(p.K * p.B * p.M / (p.B + p.M))  # modal damping of the resonance
    L = 10
    den = poly.pad(jnp.asarray([0.0, 0.0, (p.B + p.M) * p.K, Dk * (p.B + p.M), p.B * p.M]), L)
    G = Rational(poly.pad(jnp.asarray([p.K, Dk]), L), den)
    Gd = Rational(poly.pad(jnp.asarray([p.K, Dk, p.B]), L), den)
    fig, ax = new_figure(2, 1, figsize=(7, 6), sharex=True)
    for key, tf, lab in (("G damped", G, "G, damped"), ("Gd damped", Gd, "G_d, damped")):
        phases[key] = model_phase(tf, w)
        bode(ax, w, np.asarray(freqresp(tf, w)), lab, phase=phases[key])
    ax[0].set_title(f"Fig 3.3: underdamped plant (spring damper, ζ = {zeta})")
    ax[0].legend(loc="lower left")
    phase_ticks(ax[1])
    f2 = save(ctx, fig, out, "fig3_3_underdamped_plant")
    table = markdown(
        ["quantity", "espijax", "thesis (read off Fig 3.1)"],
        [["resonance of G, G_d [rad/s]", w_pole, 31.8], ["anti-resonance of G_d [rad/s]", w_zero, 24.9]],
    )
    captions = {
        "fig3_1_plant_bode": "Bode plot of the undamped plant G = q/u and the disturbance model G_d = q/τ_ext "
        "(thesis Fig 3.1). The phase is continuous: −180° from the double integrator, the undamped pole pair at "
        f"{w_pole:.1f} rad/s a −180° step (G: −180° → −360°), the zero pair of G_d at {w_zero:.1f} rad/s a +180° step.",
        "fig3_3_underdamped_plant": f"The same plant with a spring damper of modal damping ζ = {zeta} (thesis Fig "
        "3.3), on the same phase branch as Fig 3.1: the steps become smooth transitions.",
    }
    return Artifact(
        "plant",
        "Plant (Fig 3.1, 3.3)",
        f1 + f2,
        table,
        data={"omega": w, "phase": phases},
        captions=captions,
        table_captions=[
            "Resonance and anti-resonance of the plant: computed by espijax, and read off the thesis's Fig 3.1."
        ],
    )
