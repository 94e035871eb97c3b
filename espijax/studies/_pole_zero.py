"""Fig 4.4: the plant's undamped poles are zeros of S."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .._plot import new_figure
from ..model import (
    transfer_functions,
)
from ._common import Artifact, StudyContext, controller, markdown, save


def fig_pole_zero(ctx: StudyContext, out: Path) -> Artifact:
    """Fig 4.4: the plant's undamped poles are zeros of S (ESπ2 at its start point)."""
    c = controller(2)
    tfs = transfer_functions(2, c)

    def roots(p):
        r = np.roots(np.trim_zeros(np.asarray(p)[::-1], "f"))
        return r

    pg, zs, ps = roots(tfs["G"].den), roots(tfs["S"].num), roots(tfs["S"].den)
    fig, ax = new_figure(figsize=(6, 5))
    ax.plot(ps.real, ps.imag, "x", ms=9, label="poles of S (closed loop)")
    ax.plot(zs.real, zs.imag, "o", mfc="none", ms=9, label="zeros of S")
    ax.plot(pg.real, pg.imag, "+", ms=12, color="k", label="poles of G (plant)")
    ax.axvline(0, color="gray", lw=0.5)
    ax.set_xlabel("real part [1/s]")
    ax.set_ylabel("imaginary part [rad/s]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("Fig 4.4: pole-zero cancellation of the plant's undamped poles (ESπ2)")
    f = save(ctx, fig, out, "fig4_4_pole_zero")
    dist = max(float(np.min(np.abs(zs - p))) for p in pg)
    table = markdown(["quantity", "value"], [["max distance plant pole ↔ zero of S [rad/s]", dist]])
    caption = (
        "Poles and zeros of the sensitivity S of ESπ2 at its start, with the plant's poles (thesis Fig 4.4): the "
        "plant's undamped poles on the imaginary axis are zeros of S."
    )
    return Artifact(
        "pole_zero",
        "Pole-zero cancellation (Fig 4.4)",
        f,
        table,
        captions={"fig4_4_pole_zero": caption},
        table_captions=["The largest distance between a plant pole and the nearest zero of S (numpy's roots)."],
    )
