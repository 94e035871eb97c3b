"""The exact-objective landscapes of ESπ2 over (X, m/M) and ESπ4 over (K_m, m/M), feasible region only.

Each landscape is sampled on a log grid, refined around every certified optimum (a patch of
`PATCH` points per axis over ±`PATCH_CELLS` grid cells, the optimum itself among them): an
optimum sits on its band constraint, often at a cusp of the feasible region narrower than a
grid cell (the quick ESπ4 optimum K_m = 802, m/M = 0.221 lies in a sliver that the former
14 × 14 grid missed, so its contour was drawn two cells away). The samples are triangulated
in (log10 p, log10 m); the feasible region (stable and inside the band on the thesis grid) is
the filled level set {band margin ≤ 0} of the linear interpolant, its outline one closed path
(window edges included), the objective drawn inside it only and the rest shaded.
"""

from __future__ import annotations

from pathlib import Path

import jax
import numpy as np

from .._aot import kernel
from .._plot import new_figure
from ..model import START, TABLE_4_1, Variant, from_thesis
from ..response import impedance_margin_grid, objective
from ._common import Artifact, StudyContext, markdown, save

#: grid points per axis: quick, full
GRID = {True: 28, False: 100}
#: patch points per axis around each optimum: quick, full
PATCH = {True: 13, False: 25}
#: patch half-width in grid cells
PATCH_CELLS = 2.0
#: the window of each landscape: variant -> (parameter, axis label, range); m/M over `M_RANGE`
WINDOWS = {2: ("X", "X [-]", (1.0, 20.0)), 4: ("Km", "K_m [N m/rad]", (300.0, 4000.0))}
M_RANGE = (0.01, 1.5)
#: samples are padded to a multiple of this (one compiled program for any number of optima)
BUCKET = 512


@kernel  # traced variant: ESπ2 and ESπ4 share one program, shared between processes
def _landscape_values(variant, theta: jax.Array):
    def one(th):
        c = from_thesis(variant, th)
        return objective(variant, c).value, impedance_margin_grid(variant, c)

    return jax.vmap(one)(theta)


def landscape_samples(variant: int, n: int, patch: int, optima: list[tuple[float, float]]) -> np.ndarray:
    """The sample points (N, 2) of a landscape, thesis parameters (p, m/M): the n × n log grid of
    `WINDOWS[variant]` × `M_RANGE` (first, row-major in m), then per optimum its patch and itself."""
    (lo, hi), (mlo, mhi) = WINDOWS[variant][2], M_RANGE
    lp, lm = np.linspace(np.log10(lo), np.log10(hi), n), np.linspace(np.log10(mlo), np.log10(mhi), n)
    P, Mm = np.meshgrid(lp, lm)
    pts = [np.stack([P.ravel(), Mm.ravel()], axis=1)]
    cell = np.array([lp[1] - lp[0], lm[1] - lm[0]])
    for o in optima:
        c = np.log10(np.asarray(o, dtype=float))
        axes = [np.linspace(c[k] - PATCH_CELLS * cell[k], c[k] + PATCH_CELLS * cell[k], patch) for k in (0, 1)]
        A, B = np.meshgrid(*axes)
        local = np.stack([A.ravel(), B.ravel()], axis=1)
        inside = (local[:, 0] >= lp[0]) & (local[:, 0] <= lp[-1]) & (local[:, 1] >= lm[0]) & (local[:, 1] <= lm[-1])
        pts += [local[inside], c[None, :]]
    return 10.0 ** np.concatenate(pts)


def landscape_values(variant: int, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(J, g, feasible)`` at the points theta (N, 2): the exact objective ‖[w_N N, D]‖∞ (inf where
    unstable), the band margin on the thesis grid [dB] and ``isfinite(J) & (g <= 0)``."""
    n = theta.shape[0]
    padded = np.concatenate([theta, np.repeat(theta[-1:], -n % BUCKET, axis=0)])
    J, g = _landscape_values(np.int64(variant), padded)
    J, g = np.asarray(J)[:n], np.asarray(g)[:n]
    return J, g, np.isfinite(J) & (g <= 0)


def _indicator(J: np.ndarray, g: np.ndarray) -> np.ndarray:
    """The interpolated quantity whose level set {≤ 0} is drawn as the feasible region: the band
    margin g [dB] where stable, at least +1 where unstable."""
    return np.where(np.isfinite(J), g, np.maximum(np.abs(g), 1.0))


def draw_landscape(ax, variant: int, d: dict):
    """Draw landscape ``d`` (`landscape_data`) on ax in (log10 p, log10 m/M); return the feasible
    region's outline (a closed `matplotlib.path.Path` in those coordinates) and the colour mapping."""
    from matplotlib.patches import PathPatch  # only where a plot is drawn
    from matplotlib.tri import Triangulation

    x, y = np.log10(d["points"][:, 0]), np.log10(d["points"][:, 1])
    tri = Triangulation(x, y)
    ind = _indicator(d["J"], d["g"])
    logJ = np.log10(np.where(np.isfinite(d["J"]), d["J"], np.nanmax(d["J"][np.isfinite(d["J"])])))
    ax.tricontourf(tri, ind, levels=[0.0, max(float(ind.max()), 1.0)], colors=["0.85"], hatches=["///"])
    region = ax.tricontourf(tri, ind, levels=[min(float(ind.min()), -1.0) - 1.0, 0.0], colors="none")
    outline = region.get_paths()[0]
    clip = PathPatch(outline, transform=ax.transData, facecolor="none", edgecolor="k", lw=1.6, zorder=3)
    ax.add_patch(clip)
    feas = logJ[d["feasible"]]
    levels = np.linspace(feas.min(), feas.max(), 14) if feas.size > 1 else 14
    filled = ax.tricontourf(tri, logJ, levels=levels, cmap="viridis", extend="both")
    lines = ax.tricontour(tri, logJ, levels=levels, colors="k", linewidths=0.4, alpha=0.5)
    filled.set_clip_path(clip)
    lines.set_clip_path(clip)
    return outline, filled


def landscape_data(ctx: StudyContext, variant: int) -> dict:
    """The samples of ESπ``variant``'s landscape with their values and the certified optima (p, m/M)."""
    key = WINDOWS[variant][0]
    optima = [(o.named[key], o.named["m"]) for o in ctx.optima()[variant].distinct_optima]
    pts = landscape_samples(variant, GRID[ctx.quick], PATCH[ctx.quick], optima)
    J, g, feasible = landscape_values(variant, pts)
    return {"points": pts, "J": J, "g": g, "feasible": feasible, "grid": GRID[ctx.quick], "optima": optima}


def _log_ticks(axis, lo: float, hi: float) -> None:
    """Ticks at 1, 2, 5 × 10^k within [lo, hi] on an axis in log10 units, labelled by their values."""
    from matplotlib.ticker import FixedLocator, FuncFormatter  # only where a plot is drawn

    k = np.arange(np.floor(np.log10(lo)), np.ceil(np.log10(hi)) + 1)
    vals = [m * 10.0**e for e in k for m in (1, 2, 5) if lo <= m * 10.0**e <= hi]
    axis.set_major_locator(FixedLocator(np.log10(vals)))
    axis.set_major_formatter(FuncFormatter(lambda v, _: f"{10**v:.4g}"))


def _figure(ctx: StudyContext, out: Path, variant: int, d: dict) -> list[Path]:
    """One landscape figure: the feasible region's objective, the rest shaded, the optima and references."""
    from matplotlib.patches import Patch  # only where a plot is drawn

    key, xlabel, (lo, hi) = WINDOWS[variant]
    fig, ax = new_figure(figsize=(7.5, 5.2))
    _, filled = draw_landscape(ax, variant, d)
    fig.colorbar(filled, ax=ax, label="log10 ‖[w_N N, D]‖∞ (feasible region)")
    for k, (p, m) in enumerate(d["optima"]):
        ax.plot(
            np.log10(p), np.log10(m), "r*", ms=13, mec="k", mew=0.6, zorder=5, label=None if k else "certified optima"
        )
    s, t41 = START[variant], TABLE_4_1[variant]
    ax.plot(np.log10(s[key]), np.log10(s["m"]), "ws", mec="k", zorder=5, label="thesis start (Table 3.4)")
    ax.plot(
        np.log10(t41[key]), np.log10(t41["m"]), "^", mfc="none", mec="c", mew=1.5, ms=9, zorder=6, label="Table 4.1"
    )
    ax.plot([], [], "k-", lw=1.6, label="feasible-region outline (band margin 0)")
    _log_ticks(ax.xaxis, lo, hi)
    _log_ticks(ax.yaxis, *M_RANGE)
    ax.set_xlim(np.log10(lo), np.log10(hi))
    ax.set_ylim(*np.log10(M_RANGE))
    ax.set_xlabel(xlabel + " (log scale)")
    ax.set_ylabel("m/M [-] (log scale)")
    handles, _ = ax.get_legend_handles_labels()
    handles.append(Patch(facecolor="0.85", hatch="///", label="infeasible (band or stability)"))
    ax.legend(handles=handles, fontsize=7, loc="upper left", bbox_to_anchor=(0.0, -0.13), ncol=3, frameon=False)
    ax.set_title(f"{Variant(variant).label}: exact objective over the feasible region")
    return save(ctx, fig, out, f"landscape_espi{variant}")


def fig_landscape(ctx: StudyContext, out: Path) -> Artifact:
    """Exact-objective maps of ESπ2 over (X, m) and ESπ4 over (K_m, m), on the feasible region."""
    figs, rows, data, captions = [], [], {}, {}
    for v in WINDOWS:
        d = data[v] = landscape_data(ctx, v)
        figs += _figure(ctx, out, v, d)
        n = d["grid"]
        grid = slice(0, n * n)
        feasible = d["feasible"][grid]
        best = float(np.min(np.where(feasible, d["J"][grid], np.inf)))
        rows.append([Variant(v).label, n * n, int(feasible.sum()), best, len(d["J"]) - n * n, len(d["optima"])])
        captions[f"landscape_espi{v}"] = (
            f"The exact objective ‖[w_N N, D]‖∞ of {Variant(v).label} (thesis parameter set) over "
            f"({WINDOWS[v][0]}, m/M), drawn inside the feasible region only: stable and within ±6 dB of Z_V on the "
            f"thesis grid. Hatched: infeasible. White: the feasible region's closed outline (the band margin's zero "
            f"level on a {n} × {n} log grid refined around each certified optimum, red stars)."
        )
    table = markdown(
        ["variant", "grid points", "feasible", "best feasible grid value", "refinement points", "distinct optima"],
        rows,
    )
    caption = (
        "The landscapes' grids: feasible grid points, the best objective among them (above the certified optimum's "
        "where the optimum lies between grid points) and the points added around the optima."
    )
    return Artifact(
        "landscape", "Optimisation landscapes", figs, table, data=data, captions=captions, table_captions=[caption]
    )
