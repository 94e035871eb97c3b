"""The thesis's testbed gap: 8 dB of noise improvement predicted, 2 dB measured (Section 4.2.2).

ESπ2 of Table 4.1 against ESπ0 (K_q = K_V, D_q = 0.7·2√(K_q M)) on the thesis's plant
(M = 1, B = 0.598, K = 374) at its rate (3 kHz), noise injected on q after the sensor.
The improvement is ``20 log10(peak_0 / peak_2)`` of the weighted noise response
``|w_N · u/n_q|`` (the optimisation's noise objective) on ``[0.1 rad/s, Nyquist)``: each
step of the chain SISO → MISO (filters, observer) → sampled (rate, hold) → delay →
quantisation changes one thing, so the steps' differences add up to the whole change.
Each step's prediction is exact (continuous responses; the testbed's exact sampled loop,
`sampled_response`, with its delay); its measurement is the virtual testbed's H1 estimate
(noise test, `run_experiment`) where the step can run on it, peaked over the bins of
coherence ≥ 0.9. What the thesis does not give is assumed (`GAP_ASSUMPTIONS`).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from ..model import TABLE_4_1, Plant, Sensors, Weight, transfer_functions
from ..response import freqresp, miso_responses
from ..testbed import RATE, TESTBED_SENSORS, Quantisation, make_testbed, run_experiment, sampled_response
from ._common import Artifact, StudyContext, controller, markdown

#: what the thesis does not give, assumed here
GAP_ASSUMPTIONS = {
    "filters": "velocity (and ESπ0's jerk) filters at 500 rad/s (the testbed's defaults)",
    "observer": "momentum observer K_O = 100 1/s (force estimators, as for Fig 4.16)",
    "delay": "1 sample of computational delay (u_k applied over [(k+1)T, (k+2)T))",
    "encoders": "q: 2^20 counts/rev; θ: 2^14 counts per motor revolution × gear ratio 100",
    "torque sensor": "0.01 N m (not read with the observer)",
    "noise": "PSD 1e-9 W/Hz on q (Section 4.2.2), seed 0",
}
OBSERVER = TESTBED_SENSORS._replace(observer_gain=100.0)
QUANTISATION = Quantisation(q_counts=2**20, theta_counts=2**14 * 100, torque_resolution=0.01)
#: the thesis's numbers (Sections 4.1.4 and 4.2.2)
THESIS_PREDICTED_DB, THESIS_MEASURED_DB = 8.0, 2.0


class GapStep(NamedTuple):
    """One step of the chain: what the loop is (``model``: siso, miso or sampled) and its settings."""

    name: str
    model: str
    sensors: Sensors | None = None
    delay: int = 0
    quantisation: Quantisation = Quantisation()


SISO = GapStep("SISO model (3.19), continuous", "siso")


def chain(label: str, sensors: Sensors) -> tuple[GapStep, ...]:
    """The steps from the SISO model to the quantised sampled loop with ``sensors`` (``label`` names them)."""
    return (
        SISO,
        GapStep(f"MISO: θ measured, q̇ and θ̇ filtered at 500 rad/s, {label}", "miso", sensors),
        GapStep("sampled: 3 kHz, zero-order-hold plant, Tustin controller", "sampled", sensors),
        GapStep("computational delay: 1 sample", "sampled", sensors, 1),
        GapStep("quantisation: encoders 2^20 (q), 2^14·100 (θ) counts/rev", "sampled", sensors, 1, QUANTISATION),
    )


#: the two implementations: the torque sensor (1e-9 W/Hz does not crop u: Section 4.2.2), the observer
CHAINS = {
    "torque sensor": chain("torque sensor", TESTBED_SENSORS),
    "observer": chain("momentum observer K_O = 100 1/s", OBSERVER),
}


def _weighted(w: np.ndarray, h: np.ndarray) -> np.ndarray:
    wt = Weight()
    return np.abs(wt.KN / (1j * w + wt.wc) ** 3 * h)


def predicted_peak(step: GapStep, variant: int, w: np.ndarray) -> float:
    """The peak of ``|w_N · u/n_q|`` of ``step``'s loop on the grid ``w`` [rad/s] (exact responses)."""
    c, plant = controller(variant, TABLE_4_1.get(variant)), Plant()
    if step.model == "siso":
        h = np.asarray(freqresp(transfer_functions(variant, c, plant)["N"], jnp.asarray(w)))
    elif step.model == "miso":
        h = miso_responses(variant, c, plant, w, step.sensors)["u_nq"]
    else:  # white quantisation noise is uncorrelated with n_q: the response is the unquantised loop's
        h = sampled_response(make_testbed(variant, c, plant, step.sensors, RATE, delay=step.delay), w)["u_nq"]
    return float(np.max(_weighted(w, h)))


def measured_peak(step: GapStep, variant: int, seconds: float, segment: float = 2.0) -> tuple[float, dict]:
    """The peak of ``|w_N · H1|`` over the coherent bins of a virtual-testbed noise test (Hann segments of
    ``segment`` s), and its figures: saturated samples, coherent bins, the exact sampled loop's peak on
    the same bins (what the estimator alone misses) and the quantisers' share of u."""
    c = controller(variant, TABLE_4_1.get(variant))
    exp = run_experiment(
        variant,
        c,
        Plant(),
        step.sensors,
        "noise",
        seconds,
        RATE,
        segment_seconds=segment,
        delay=step.delay,
        quantisation=step.quantisation,
    )
    est = exp.estimate
    ok = (est.coherence >= 0.9) & (est.omega > 0) & (est.omega < math.pi * RATE)
    figures = {
        "saturated_samples": int(np.sum(np.abs(exp.run.u) > exp.testbed.saturation)),
        "coherent_bins": int(ok.sum()),
        "exact_peak_on_bins": float(np.max(_weighted(est.omega[ok], exp.sampled[ok]))),
        "quantisation": exp.quantisation,
    }
    return float(np.max(_weighted(est.omega[ok], est.h1[ok]))), figures


def gap_table(
    steps: tuple[GapStep, ...], seconds: float = 32.0, points: int = 2000, measure: bool = True
) -> list[dict]:
    """Every step's predicted and (``measure``: where it runs on the testbed) measured improvement [dB],
    its difference from the step before, and the testbed runs' figures (saturated samples of n)."""
    w = np.logspace(-1, math.log10(0.999 * math.pi * RATE), points)
    rows, last_pred, last_meas = [], None, None
    for step in steps:
        pred = 20 * math.log10(predicted_peak(step, 0, w) / predicted_peak(step, 2, w))
        row = {"step": step.name, "predicted_db": pred, "measured_db": None, "figures": None}
        if measure and step.model == "sampled":
            (p0, f0), (p2, f2) = (measured_peak(step, v, seconds) for v in (0, 2))
            row |= {"measured_db": 20 * math.log10(p0 / p2), "figures": {"ESπ0": f0, "ESπ2": f2}}
        row["predicted_step_db"] = None if last_pred is None else pred - last_pred
        m = row["measured_db"]
        row["measured_step_db"] = None if m is None or last_meas is None else m - last_meas
        last_pred, last_meas = pred, m if m is not None else last_meas
        rows.append(row)
    return rows


def _cells(chain_name: str, r: dict, samples: int) -> list:
    dash = lambda x: "—" if x is None else x  # noqa: E731
    f = r["figures"]
    sat = "—" if f is None else " / ".join(f"{100 * f[v]['saturated_samples'] / samples:.3g}" for v in ("ESπ0", "ESπ2"))
    cells = [r["predicted_db"], dash(r["predicted_step_db"]), dash(r["measured_db"]), dash(r["measured_step_db"])]
    return [chain_name, r["step"], *cells, sat]


def fig_gap(ctx: StudyContext, out: Path) -> Artifact:
    """The thesis's testbed gap (8 dB predicted, 2 dB measured) decomposed step by step."""
    seconds = 4.0 if ctx.quick else 32.0
    tables = {
        name: gap_table(steps, seconds, 500 if ctx.quick else 2000, measure=not ctx.quick or name == "torque sensor")
        for name, steps in CHAINS.items()
    }
    samples = int(round(seconds * RATE))
    body = [_cells(name, r, samples) for name, rows in tables.items() for r in rows]
    body.append(["thesis", "Sections 4.1.4, 4.2.2", THESIS_PREDICTED_DB, "—", THESIS_MEASURED_DB, "—", "0 / 0"])
    header = [
        "implementation",
        "step",
        "predicted [dB]",
        "step Δ predicted [dB]",
        "virtual testbed [dB]",
        "step Δ measured [dB]",
        "u saturated [%] ESπ0 / ESπ2",
    ]
    main = tables["torque sensor"]
    q = main[-1]["figures"]["ESπ2"]["quantisation"]
    summary = (
        "Noise improvement of ESπ2 (Table 4.1) over ESπ0: 20 log10 of the ratio of the peaks of |w_N u/n_q| on "
        f"[0.1 rad/s, Nyquist); virtual testbed: H1 of a {seconds:g} s noise test (1e-9 W/Hz on q), peaked over "
        "the bins of γ² ≥ 0.9. Each step's Δ is its row minus the row before; they add up to the chain's change. "
        f"With the torque sensor {main[0]['predicted_db']:+.2f} dB (SISO) becomes {main[-1]['predicted_db']:+.2f} dB "
        f"predicted and {main[-1]['measured_db']:+.2f} dB measured; the sampling, the delay and the quantisers "
        "move it by hundredths of a dB, the MISO step (θ not substituted, filters, the sensor) by whole dB. "
        f"Quantisation's share of ESπ2's u: {q['measured_rms_nm']:.3g} N m RMS measured, "
        f"{q['predicted_rms_nm']:.3g} N m by the white-noise model ({q['measured_vs_predicted_db']:+.2f} dB). "
        + ("Quick run: the observer chain is predicted only. " if ctx.quick else "")
        + "Assumed (the thesis gives none): "
        + "; ".join(f"{k}: {v}" for k, v in GAP_ASSUMPTIONS.items())
        + "."
    )
    data = {"chains": tables, "assumptions": GAP_ASSUMPTIONS, "seconds": seconds}
    title = "The testbed gap: predicted vs measured noise improvement (Section 4.2.2)"
    return Artifact("gap", title, [], markdown(header, body), summary, data)
