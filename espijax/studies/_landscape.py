"""The exact-objective landscapes of ESπ2 over (X, m/M) and ESπ4 over (K_m, m/M)."""

from __future__ import annotations

from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from .._aot import kernel
from .._plot import new_figure, no_minor_labels
from ..model import (
    START,
    TABLE_4_1,
    Variant,
    from_thesis,
)
from ..response import impedance_margin_grid, objective
from ._common import Artifact, StudyContext, markdown, save


@kernel  # traced variant: ESπ2 and ESπ4 share one program, shared between processes
def _landscape_values(variant, theta: jax.Array):
    def one(th):
        c = from_thesis(variant, th)
        return objective(variant, c).value, impedance_margin_grid(variant, c)

    return jax.vmap(one)(theta)


def fig_landscape(ctx: StudyContext, out: Path) -> Artifact:
    """Exact-objective heat maps of ESπ2 over (X, m) and ESπ4 over (K_m, m)."""
    opt = ctx.optima()
    n = 14 if ctx.quick else 60
    figs = []
    rows = []
    for v, (lo, hi), name in ((2, (1.0, 20.0), "X"), (4, (300.0, 4000.0), "K_m [N m/rad]")):
        p1 = np.geomspace(lo, hi, n)
        m = np.geomspace(0.01, 1.5, n)
        P1, Mm = np.meshgrid(p1, m)
        J, g = _landscape_values(np.int64(v), jnp.asarray(np.stack([P1.ravel(), Mm.ravel()], axis=1)))
        J, g = np.asarray(J).reshape(P1.shape), np.asarray(g).reshape(P1.shape)
        fig, ax = new_figure(figsize=(6.5, 5))
        pc = ax.pcolormesh(P1, Mm, np.log10(J), shading="auto", cmap="viridis")
        fig.colorbar(pc, label="log10 ‖[w_N N, D]‖∞")
        ax.contour(P1, Mm, g, levels=[0.0], colors="w", linewidths=1.5)
        ax.plot([], [], "w-", label="feasible-region boundary (grid margin 0)")
        for o in opt[v].distinct_optima:
            ax.plot(o.named[list(o.named)[0]], o.named["m"], "r*", ms=12)
        ax.plot([], [], "r*", label="certified local optima")
        s = START[v]
        t41 = TABLE_4_1[v]
        ax.plot(list(s.values())[0], s["m"], "ws", label="thesis start (Table 3.4)")
        ax.plot(list(t41.values())[0], t41["m"], "c^", label="Table 4.1")
        ax.set_xscale("log")
        ax.set_yscale("log")
        no_minor_labels(ax.xaxis)  # minor labels overlap
        ax.set_xlabel(name)
        ax.set_ylabel("m/M [-]")
        ax.legend(fontsize=7, loc="lower left")
        ax.set_title(f"{Variant(v).label}: exact objective landscape")
        figs += save(ctx, fig, out, f"landscape_espi{v}")
        feasible = g <= 0
        rows.append(
            [
                Variant(v).label,
                n * n,
                int(feasible.sum()),
                float(np.min(np.where(feasible, J, np.inf))),
                len(opt[v].distinct_optima),
            ]
        )
    table = markdown(["variant", "grid points", "feasible", "best feasible grid value", "distinct optima"], rows)
    return Artifact("landscape", "Optimisation landscapes", figs, table)
