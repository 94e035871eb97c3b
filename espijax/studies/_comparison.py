"""Fig 4.7: ESπ0 and the optimised ESπ1–4 side by side (step, impedance, noise, disturbance)."""

from __future__ import annotations

import math
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from .._plot import db, new_figure
from ..model import (
    Variant,
    transfer_functions,
)
from ..response import (
    evaluate,
    frequency_responses,
    step_response,
)
from ._common import Artifact, StudyContext, controller, label, markdown, save, weighted_noise


def fig_comparison(ctx: StudyContext, out: Path) -> Artifact:
    """Fig 4.7: ESπ0 and optimised ESπ1–4: step, impedance, noise, disturbance, with a table."""
    opt = ctx.optima()
    w = np.logspace(-1, 4, 900)
    t = np.linspace(0, 1.0, 300 if ctx.quick else 1500)
    fig, ax = new_figure(2, 2, figsize=(11, 8))
    rows = []
    ref = None
    for v in range(5):
        named = {} if v == 0 else opt[v].best.named
        c = controller(v, named)
        fr = frequency_responses(v, c, jnp.asarray(w))
        tfs = transfer_functions(v, c)
        lab = label(v, named)
        y = step_response(tfs["R"], t)
        ax[0, 0].plot(t, y, label=lab)
        ax[0, 1].semilogx(w, db(fr["Z"]), label=lab)
        ax[1, 0].semilogx(w, db(fr["N"]), label=lab)
        ax[1, 1].semilogx(w, db(fr["D"]), label=lab)
        ev = evaluate(v, c)
        n_peak = float(np.max(np.abs(weighted_noise(fr, w))))
        ref = n_peak if v == 0 else ref
        dev = float(np.max(np.abs(db(fr["Z"]) - db(fr["Z_V"]))[(w >= 0.1) & (w <= 1000)]))
        rows.append(
            [Variant(v).label, ev.ms_db, ev.mt_db, 20 * math.log10(ref / n_peak), dev, 100 * (y.max() - 1), ev.hinf]
        )
    ax[0, 1].fill_between(w, db(fr["Z_V"]) - 6, db(fr["Z_V"]) + 6, color="tab:green", alpha=0.15, label="±6 dB band")
    ax[0, 1].semilogx(w, db(fr["Z_V"]), "k--", lw=1.2, label="ESπV reference Z_V")
    titles = [
        ("step response", "time [s]", "q / q_d [-]"),
        ("impedance", "ω [rad/s]", "|Z| [dB re 1 N m s/rad]"),
        ("noise response", "ω [rad/s]", "|u/n| [dB re 1 N m/rad]"),
        ("disturbance response", "ω [rad/s]", "|u/τ_ext| [dB]"),
    ]
    for a, k, (ti, xl, yl) in zip(ax.flat, "abcd", titles, strict=True):
        a.set_title(f"({k}) {ti}")
        a.set_xlabel(xl)
        a.set_ylabel(yl)
        a.grid(alpha=0.3, which="both")
    # one legend for all four panels, below them, at a readable size
    handles, labels = ax[0, 1].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=4, fontsize=9, frameon=False)
    fig.suptitle("Fig 4.7: the certified optima of ESπ1–4 against the initial model ESπ0")
    fig.tight_layout(rect=(0, 0.09, 1, 1))
    f = save(ctx, fig, out, "fig4_7_comparison")
    table = markdown(
        [
            "variant",
            "M_S [dB]",
            "M_T [dB]",
            "weighted-noise peak vs ESπ0 [dB]",
            "max deviation from Z_V [dB]",
            "overshoot [%]",
            "‖[w_N N, D]‖∞",
        ],
        rows,
    )
    caption = (
        "The certified optima of ESπ1–4 (thesis parameter set) against the initial model ESπ0 (K_q = K_V, "
        "Table 3.4) (thesis Fig 4.7): (a) step response q/q_d, (b) impedance Z with the reference Z_V (dashed) and "
        "its ±6 dB band, (c) noise response u/n, (d) disturbance response u/τ_ext."
    )
    return Artifact(
        "comparison",
        "Comparison of the optimised models (Fig 4.7)",
        f,
        table,
        summary="noise improvement of the weighted noise peak over ESπ0 per variant in the table",
        captions={"fig4_7_comparison": caption},
        table_captions=[
            "Per variant: the peaks M_S, M_T, the weighted-noise peak's improvement over ESπ0, the largest deviation "
            "of |Z| from |Z_V| on [0.1, 1000] rad/s, the step overshoot and the objective."
        ],
    )
