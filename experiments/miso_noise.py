"""SISO vs MISO noise response of ESπ2: `python experiments/miso_noise.py [--out DIR]`.

Plots |w_N N| of the SISO model (3.19) against |w_N u/n_q| of the MISO loop
(torque sensor, and a momentum observer of gain 100 1/s) at the certified ESπ2
optimum and at twice its X (Fig 4.13's experiment), and prints the grid peaks.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import jax.numpy as jnp
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import espijax as ej  # noqa: E402

OPTIMUM = {"X": 2.71935, "m": 0.390913}  # `espijax optimize --variant 2` (certified)
OBSERVER_GAIN = 100.0  # an example momentum-observer bandwidth [1/s], not the testbed's


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="experiments/figures", help="output folder")
    args = ap.parse_args()
    w = np.logspace(-1, 5, 4000)
    wn = ej.Weight().KN / (1j * w + ej.Weight().wc) ** 3
    fig, ax = plt.subplots(figsize=(7.5, 4.2))
    for label, named, style in (("X*", OPTIMUM, "-"), ("2 X*", {**OPTIMUM, "X": 2 * OPTIMUM["X"]}, "--")):
        c = ej.from_thesis(2, ej.thesis_vector(2, named))
        siso = np.abs(wn * np.asarray(ej.freqresp(ej.transfer_functions(2, c)["N"], jnp.asarray(w))))
        sensor = np.abs(wn * ej.miso_responses(2, c, ej.Plant(), w)["u_nq"])
        observer = np.abs(wn * ej.miso_responses(2, c, ej.Plant(), w, ej.Sensors(OBSERVER_GAIN))["u_nq"])
        for name, g, color in (("SISO", siso, "k"), ("MISO sensor", sensor, "C0"), ("MISO observer", observer, "C3")):
            ax.semilogx(w, 20 * np.log10(g), style, color=color, label=f"{name}, {label}")
            peak_db = 20 * math.log10(g.max())
            print(f"{name:14s} {label:5s} peak {g.max():.4g} ({peak_db:+.2f} dB) at {w[g.argmax()]:.4g} rad/s")
    ax.set_xlabel("ω [rad/s]")
    ax.set_ylabel("|w_N · u/n_q| [dB]")
    ax.set_title("ESπ2: noise on q to the motor torque, SISO model vs MISO implementation")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    fig.savefig(out / "miso_noise_espi2.png", dpi=110)
    print(out / "miso_noise_espi2.png")


if __name__ == "__main__":
    main()
