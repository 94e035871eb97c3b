"""Fig 3.1 and 3.3: the plant G and the disturbance model G_d, undamped and with a spring damper."""

from __future__ import annotations

import math
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from .._plot import bode, new_figure
from ..model import (
    Plant,
    Rational,
    poly,
    transfer_functions,
)
from ..response import (
    freqresp,
)
from ._common import Artifact, StudyContext, controller, markdown, save


def fig_plant(ctx: StudyContext, out: Path) -> Artifact:
    """Fig 3.1 (G, G_d) and Fig 3.3 (plant with a ζ = 0.01 spring damper)."""
    p = Plant()
    w = np.logspace(0, 3, 600 if ctx.quick else 4000)
    tfs = transfer_functions(2, controller(2), p)
    w_pole = math.sqrt((p.B + p.M) * p.K / (p.B * p.M))
    w_zero = math.sqrt(p.K / p.B)
    fig, ax = new_figure(2, 1, figsize=(7, 6), sharex=True)
    bode(ax, w, np.asarray(freqresp(tfs["G"], w)), "G = q/u")
    bode(ax, w, np.asarray(freqresp(tfs["Gd"], w)), "G_d = q/τ_ext")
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
    ax[0].legend()
    f1 = save(ctx, fig, out, "fig3_1_plant_bode")

    zeta = 0.01
    Dk = 2 * zeta * math.sqrt(p.K * p.B * p.M / (p.B + p.M))  # modal damping of the resonance
    L = 10
    den = poly.pad(jnp.asarray([0.0, 0.0, (p.B + p.M) * p.K, Dk * (p.B + p.M), p.B * p.M]), L)
    G = Rational(poly.pad(jnp.asarray([p.K, Dk]), L), den)
    Gd = Rational(poly.pad(jnp.asarray([p.K, Dk, p.B]), L), den)
    fig, ax = new_figure(2, 1, figsize=(7, 6), sharex=True)
    bode(ax, w, np.asarray(freqresp(G, w)), "G, damped")
    bode(ax, w, np.asarray(freqresp(Gd, w)), "G_d, damped")
    ax[0].set_title(f"Fig 3.3: underdamped plant (spring damper, ζ = {zeta})")
    ax[0].legend()
    f2 = save(ctx, fig, out, "fig3_3_underdamped_plant")
    table = markdown(
        ["quantity", "espijax", "thesis (read off Fig 3.1)"],
        [["resonance of G, G_d [rad/s]", w_pole, 31.8], ["anti-resonance of G_d [rad/s]", w_zero, 24.9]],
    )
    return Artifact("plant", "Plant (Fig 3.1, 3.3)", f1 + f2, table)
