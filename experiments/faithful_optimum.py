"""The faithful optimum: Table 4.1 re-tuned on the sampled loop that the joint runs.

`python experiments/faithful_optimum.py [--starts N] [--variants 1,2,3,4]` optimises ESπ1–4
(thesis parameter set) under the continuous MISO model with the testbed's filters
(`espijax.TESTBED_SENSORS`: the law `export` writes, not yet discretised) and under the
sampled model (that law by Tustin, the zero-order-hold joint, one sample of computational
delay) at 3 kHz and at 1 kHz. For each variant it prints ‖·‖∞ and the parameters of each
optimum beside the continuous one, and whether the continuous optimum and the thesis's
Table 4.1 point still meet the band on each running sampled loop: certified (float, exact
peak search) and proven (exact rational arithmetic, `espijax.prove_point`). Public API only.
"""

from __future__ import annotations

import argparse

import espijax as ej

SENSORS = ej.TESTBED_SENSORS
RUNNING = {"3 kHz, delay 1": ej.Sampling(3000.0, 1), "1 kHz, delay 1": ej.Sampling(1000.0, 1)}


def fmt(named: dict) -> str:
    return ", ".join(f"{'m/M' if k == 'm' else k}={v:.5g}" for k, v in named.items() if v is not None)


def proven(variant: int, c: ej.Controller, sampling: ej.Sampling) -> str:
    """The exact proof of ``c`` on the sampled loop: stable, grid band, ‖·‖∞ enclosure."""
    problem = ej.ExactProblem.of(
        tuple(ej.Plant()),
        tuple(ej.Reference()),
        tuple(ej.Weight()),
        6.0,
        SENSORS._asdict(),
        None,
        {"rate": sampling.rate, "delay": sampling.delay, "discretisation": sampling.discretisation},
    )
    pp = ej.prove_point(variant, {k: float(v) for k, v in c._asdict().items()}, problem)
    band = {True: "inside", False: "outside", None: "undecided"}[pp.grid_band_inside]
    if not pp.stable:
        return f"proven unstable, grid band {band}"
    return f"proven stable, ‖·‖∞ ∈ [{pp.hinf.lo:.9g}, {pp.hinf.hi:.9g}], grid band {band}"


def on_running_loops(variant: int, c: ej.Controller) -> list[str]:
    out = []
    for label, sampling in RUNNING.items():
        ct = ej.certify_controller(variant, c, sensors=SENSORS, sampling=sampling)
        verdict = "certified" if ct.certified else "NOT certified"
        out.append(
            f"{label}: {verdict} (‖·‖∞ {ct.hinf:.6f}, grid margin {ct.margin_db:+.4f} dB); "
            + proven(variant, c, sampling)
        )
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--starts", type=int, default=32)
    ap.add_argument("--variants", default="1,2,3,4")
    args = ap.parse_args()
    variants = [int(v) for v in args.variants.split(",")]
    models = {"continuous MISO": None, **RUNNING}
    print(f"filters: {fmt(SENSORS._asdict())} rad/s; band ±6 dB; thesis parameter set; {args.starts} starts")
    optima = {}
    for label, sampling in models.items():  # each model's optima as they come (a long run shows its progress)
        results = ej.optimize(variants, starts=args.starts, sensors=SENSORS, sampling=sampling)
        optima[label] = {r.variant: r for r in results}
        for r in results:
            best = "none certified" if r.best is None else f"{fmt(r.best.named)}: {r.best.hinf:.6f}"
            print(f"  {label}: ESπ{r.variant} {best}", flush=True)
    print("| variant | model | certified optimum | ‖·‖∞ | vs continuous | local check |")
    print("|---|---|---|---|---|---|")
    for v in variants:
        base = optima["continuous MISO"][v].best
        for label in models:
            r = optima[label][v]
            if r.best is None:
                print(f"| ESπ{v} | {label} | no certified point | — | — | — |")
                continue
            move = "" if base is None else f"{100 * (r.best.hinf / base.hinf - 1):+.2f} %"
            lc = "verified" if r.local_check and r.local_check.verified else "not verified"
            print(f"| ESπ{v} | {label} | {fmt(r.best.named)} | {r.best.hinf:.6f} | {move} | {lc} |")
    for v in variants:
        base = optima["continuous MISO"][v].best
        points = {"Table 4.1 (SISO optimum)": ej.from_thesis(v, ej.thesis_vector(v, ej.TABLE_4_1[v]))}
        if base is not None:
            points["continuous MISO optimum"] = base.controller
        for name, c in points.items():
            for line in on_running_loops(v, c):
                print(f"ESπ{v} {name} on the running loop {line}", flush=True)


if __name__ == "__main__":
    main()
