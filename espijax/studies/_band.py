"""Fig 3.10: ESπ2 at its start parameters inside the ±6 dB impedance band."""

from __future__ import annotations

from pathlib import Path

import jax.numpy as jnp
import numpy as np

from .._plot import band_plot, db, new_figure
from ..model import (
    START,
)
from ..response import (
    THESIS_GRID,
    evaluate,
    frequency_responses,
)
from ._common import Artifact, StudyContext, controller, label, markdown, save


def fig_band(ctx: StudyContext, out: Path) -> Artifact:
    """Fig 3.10: ESπ2 at its start parameters inside the ±6 dB impedance band."""
    c = controller(2)
    fr = frequency_responses(2, c, jnp.asarray(THESIS_GRID))
    fig, ax = new_figure(figsize=(7, 4))
    band_plot(ax, THESIS_GRID, np.asarray(fr["Z_V"]))
    ax.semilogx(THESIS_GRID, db(fr["Z"]), label=label(2, START[2]))
    ax.legend(fontsize=8)
    ax.set_title("Fig 3.10: ESπ2 and ESπV in the impedance constraint area")
    f = save(ctx, fig, out, "fig3_10_impedance_band")
    ev = evaluate(2, c)
    table = markdown(
        ["point", "grid margin [dB]", "exact margin [dB]"],
        [["ESπ2 start", ev.impedance_margin_db, ev.impedance_margin_continuous_db]],
    )
    caption = (
        "The impedance |Z| of ESπ2 at its Table 3.4 start inside the ±6 dB constraint area around the reference "
        "impedance Z_V (dashed) on the thesis grid, 0.1–1000 rad/s (thesis Fig 3.10)."
    )
    return Artifact(
        "band",
        "Impedance band (Fig 3.10)",
        f,
        table,
        captions={"fig3_10_impedance_band": caption},
        table_captions=["The band margin of ESπ2's start: on the thesis grid and exact on [0.1, 1000] rad/s."],
    )
