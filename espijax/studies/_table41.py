"""Table 4.1 side by side with espijax's certified optima."""

from __future__ import annotations

from pathlib import Path

from ..model import (
    TABLE_4_1,
    Variant,
)
from ..response import (
    evaluate,
)
from ._common import Artifact, StudyContext, controller, markdown


def fig_table41(ctx: StudyContext, out: Path) -> Artifact:
    """Table 4.1 side by side with the certified optima."""
    opt = ctx.optima()
    rows = []
    for v in (1, 2, 3, 4):
        thesis = evaluate(v, controller(v, TABLE_4_1[v]))
        ours = evaluate(v, controller(v, opt[v].best.named))
        fmt = lambda d: ", ".join(f"{'m/M' if k == 'm' else k}={x:.5g}" for k, x in d.items())  # noqa: E731
        rows.append(
            [
                Variant(v).label,
                fmt(TABLE_4_1[v]),
                fmt(opt[v].best.named),
                thesis.hinf,
                ours.hinf,
                thesis.impedance_margin_db,
                ours.impedance_margin_db,
                100 * (ours.hinf / thesis.hinf - 1),
            ]
        )
    table = markdown(
        [
            "variant",
            "Table 4.1",
            "espijax (certified)",
            "‖·‖∞ thesis",
            "‖·‖∞ ours",
            "margin thesis [dB]",
            "margin ours [dB]",
            "Δ‖·‖∞ [%]",
        ],
        rows,
    )
    caption = (
        "The thesis's optima (Table 4.1) and espijax's certified optima of ESπ1–4 on the thesis parameter set: "
        "the exact objective ‖[w_N N, D]‖∞ and the band margin on the thesis grid (≤ 0: inside) of each."
    )
    return Artifact("table41", "Table 4.1 side by side", [], table, table_captions=[caption])
