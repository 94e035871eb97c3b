"""Fig 3.9: the loop L of ESπ2 and the peaks M_S, M_T of S and T."""

from __future__ import annotations

from pathlib import Path

import jax.numpy as jnp
import numpy as np

from .._plot import bode, db, new_figure, phase_ticks
from ..model import transfer_functions
from ..response import (
    evaluate,
    frequency_responses,
)
from ._common import Artifact, StudyContext, controller, markdown, model_phase, save


def fig_loop(ctx: StudyContext, out: Path) -> Artifact:
    """Fig 3.9: L of ESπ2 (K_q = 220, K_m = 10 K_q, m = 0.1 M), |S| and |T| with M_S, M_T."""
    c = controller(2)  # X = 10 is exactly K_q = 220, K_m = 10 K_q
    w = np.logspace(0, 3.5, 1200)
    fr = frequency_responses(2, c, jnp.asarray(w))
    ev = evaluate(2, c)
    fig, ax = new_figure(3, 1, figsize=(7, 8), sharex=True)
    phase = model_phase(transfer_functions(2, c)["L"], w)
    bode(ax[:2], w, np.asarray(fr["L"]), "L = K_y G, ESπ2 (K_q=220, K_m=2200, m=0.1M)", phase=phase)
    phase_ticks(ax[1])
    ax[1].set_xlabel("")  # the shared axis is labelled once, below the last panel
    ax[0].legend(fontsize=8, loc="upper right")
    ax[2].semilogx(w, db(fr["S"]), label=f"S, M_S = {ev.ms_db:.2f} dB at {ev.ms_frequency:.0f} rad/s")
    ax[2].semilogx(w, db(fr["T"]), label=f"T, M_T = {ev.mt_db:.2f} dB at {ev.mt_frequency:.0f} rad/s")
    ax[2].set_ylabel("magnitude [dB]")
    ax[2].set_xlabel("frequency ω [rad/s]")
    ax[2].grid(alpha=0.3, which="both")
    ax[2].legend(fontsize=8)
    ax[0].set_title("Fig 3.9: loop shape and peaks of S and T (ESπ2)")
    f = save(ctx, fig, out, "fig3_9_loop_shaping")
    table = markdown(["", "dB", "rad/s"], [["M_S", ev.ms_db, ev.ms_frequency], ["M_T", ev.mt_db, ev.mt_frequency]])
    caption = (
        "Loop L = K_y G of ESπ2 at its start point (thesis Fig 3.9): magnitude and continuous phase (the plant's "
        "undamped pole pair a −180° step), and the sensitivity S and complementary sensitivity T with their peaks."
    )
    return Artifact(
        "loop",
        "Loop shaping of ESπ2 (Fig 3.9)",
        f,
        table,
        data={"omega": w, "phase": {"L": phase}},
        captions={"fig3_9_loop_shaping": caption},
        table_captions=["Peaks M_S = ‖S‖∞ and M_T = ‖T‖∞ of ESπ2 at its start point and their frequencies."],
    )
