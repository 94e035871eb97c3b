"""ESπ0–4 tuned under the SISO model and under the MISO implementation loop.

`python experiments/miso_optimize.py [--starts N]` optimises ESπ1–4 (thesis parameter
set) for ‖[w_N N, D]‖∞ (SISO, 3.33) and for ‖[w_N u/n_q, w_N u/n_θ, D]‖∞ (MISO,
`espijax._miso`) with a torque sensor and with a momentum observer, certifies
every optimum with the exact peak search, evaluates each optimum under the other
model, and ranks the variants. ESπ0 has no virtual parameter in the thesis set:
it is evaluated, with the τ̇_ext filter it needs for a finite MISO objective.
It ends with Fig 4.13's experiment: ESπ2 at twice its optimal X.
"""

from __future__ import annotations

import argparse
import math

import espijax as ej
from espijax import certify_controller

OBSERVER_GAIN = 100.0  # an example momentum-observer bandwidth [1/s], not the testbed's
JERK_CORNER = 300.0  # ESπ0's τ̇_ext filter [rad/s] (Fig 4.18's needs one; value assumed)
MODELS = {
    "SISO": None,
    "MISO sensor": ej.Sensors(),
    f"MISO observer K_O={OBSERVER_GAIN:g}": ej.Sensors(observer_gain=OBSERVER_GAIN),
}


def fmt(named):
    return ", ".join(f"{'m/M' if k == 'm' else k}={v:.5g}" for k, v in named.items())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--starts", type=int, default=32)
    args = ap.parse_args()
    optima = {}
    for label, sensors in MODELS.items():
        results = ej.optimize([1, 2, 3, 4], starts=args.starts, sensors=sensors)
        optima[label] = {r.variant: r for r in results}
    print("| model | variant | certified optimum | J (own model) | local check | J under the other models |")
    print("|---|---|---|---|---|---|")
    for label, rs in optima.items():
        for v, r in rs.items():
            if r.best is None:
                li = r.least_infeasible
                print(f"| {label} | ESπ{v} | no certified point (least margin {li.margin_db:+.3g} dB) | — | — | — |")
                continue
            others = []
            for other, sensors in MODELS.items():
                if other == label:
                    continue
                ct = certify_controller(v, r.best.controller, sensors=sensors)
                tag = f"{ct.hinf:.4f}" if ct.certified else f"{ct.hinf:.4f} (margin {ct.margin_db:+.2g} dB)"
                others.append(f"{other}: {tag}")
            lc = "verified" if r.local_check and r.local_check.verified else "not verified"
            print(f"| {label} | ESπ{v} | {fmt(r.best.named)} | {r.best.hinf:.6f} | {lc} | {'; '.join(others)} |")
    c0 = ej.from_thesis(0, ej.thesis_vector(0, {}))
    for label, sensors in MODELS.items():
        s0 = sensors if sensors is None else sensors._replace(derivative_corner=JERK_CORNER)
        ct = certify_controller(0, c0, sensors=s0)
        print(
            f"ESπ0 ({label}{'' if sensors is None else f', τ̇ filter {JERK_CORNER:g} rad/s'}): "
            f"J = {ct.hinf:.4f}, margin {ct.margin_db:+.3g} dB, stable {ct.stable}"
        )
    for label, rs in optima.items():
        ranked = sorted((r.best.hinf, v) for v, r in rs.items() if r.best is not None)
        print(f"ranking under {label}: " + " < ".join(f"ESπ{v} ({j:.4f})" for j, v in ranked))
    # Fig 4.13: ESπ2 at twice its X; the noise channel alone, each model at its own optimum
    for label, sensors in MODELS.items():
        r = optima[label][2]
        if r.best is None:
            continue
        named = dict(r.best.named)
        doubled = {**named, "X": 2 * named["X"]}
        j1 = certify_controller(2, ej.from_thesis(2, ej.thesis_vector(2, named)), sensors=sensors)
        j2 = certify_controller(2, ej.from_thesis(2, ej.thesis_vector(2, doubled)), sensors=sensors)
        print(
            f"ESπ2 under {label}: X* = {named['X']:.4f}; at 2 X* J = {j2.hinf:.4f} vs {j1.hinf:.4f} "
            f"({20 * math.log10(j2.hinf / j1.hinf):+.2f} dB, margin {j2.margin_db:+.2g} dB)"
        )


if __name__ == "__main__":
    main()
