"""All formatting and file writing of the command line: text lines, JSON, progress, testbed files.

JSON goes through `espijax._json.dumps` (the one number policy); text prints
numbers with `fmt`.
"""

from __future__ import annotations

import io
import math
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from .._artefact import write_atomic
from .._errors import InputError
from .._json import dumps
from .._plot import anchored_phase_deg, db, new_figure, phase_deg
from .._plot import save as save_figure
from ..model import PLANT_KEYS, TABLE_4_1, Variant, merged_params
from ..proof import proof_line
from ..testbed import Experiment
from ..tuning import VariantResult

#: the version of every verb's JSON layout (README, "JSON output"); 2: results inside an object that echoes the problem
SCHEMA_VERSION = 2


def problem_echo(
    plant, ref, weight, band: float, param_set: str | None, sensors=None, plants=None, sampling=None
) -> dict:
    """The problem a verb solved, as it echoes it in text and JSON (plain floats; None where it does not apply;
    the ``sampling`` key only under the sampled noise model)."""
    echo = {
        "plant": {k: float(getattr(plant, k)) for k in PLANT_KEYS},
        "reference": {"Kv": float(ref.Kv), "zeta": float(ref.zeta)},
        "weight": {"KN": float(weight.KN), "wc": float(weight.wc)},
        "band_db": float(band),
        "param_set": param_set,
        "noise_model": "siso" if sensors is None else "miso",
        "sensors": None if sensors is None else sensors._asdict(),
        "plant_set_size": None if plants is None else int(len(plants.K)),
    }
    if sampling is not None:
        echo["noise_model"] = "sampled"
        echo["sampling"] = sampling._asdict()
    return echo


def echo_lines(echo: dict) -> list[str]:
    """The problem in one line of text."""
    p, r, w = echo["plant"], echo["reference"], echo["weight"]
    sens = echo["sensors"]
    noise = (
        "SISO noise model (3.19)"
        if sens is None
        else "MISO noise model (" + ", ".join(f"{k}={fmt(v)}" for k, v in sens.items() if v is not None) + ")"
    )
    noise = noise.replace(" ()", " (torque sensor, ideal derivatives)")
    if echo.get("sampling") is not None:
        sm = echo["sampling"]
        noise = noise.replace("MISO noise model (", "sampled noise model (")
        noise = noise.replace("(", f"({fmt(sm['rate'], ' Hz')}, delay {sm['delay']}, {sm['discretisation']}; ", 1)
    parts = [
        f"plant M={p['M']:g}, B={p['B']:g}, K={p['K']:g}"
        + "".join(f", {k}={p[k]:g}" for k in ("dK", "dtheta", "dq") if p.get(k)),
        f"ESπV Kv={r['Kv']:g}, ζ={r['zeta']:g}",
        f"w_N = {w['KN']:g}/(s+{w['wc']:g})³",
        f"band ±{echo['band_db']:g} dB",
    ]
    if echo["param_set"]:
        parts.append(f"{echo['param_set']} parameter set")
    parts.append(noise)
    if echo["plant_set_size"]:
        parts.append(f"robust over {echo['plant_set_size']} plants")
    return ["problem: " + "; ".join(parts)]


def versioned(verb: str, echo: dict, **body) -> dict:
    """A verb's JSON document: ``schema_version``, the verb, the problem it solved, then its results."""
    return {"schema_version": SCHEMA_VERSION, "verb": verb, "problem": echo, **body}


def fmt(x, unit="") -> str:
    """A number for text output (6 significant digits), "—" for none or NaN, "inf" for ±∞."""
    if x is None:
        return "—"
    if isinstance(x, bool):
        return "yes" if x else "no"
    x = float(x)
    if math.isnan(x):
        return "—"
    if math.isinf(x):
        return "inf"
    return f"{x:.6g}{unit}"


def objective_label(sensors, sampling=None) -> str:
    """The objective's name under the noise model."""
    if sampling is not None:
        return "sampled ‖[w_N u/n_q, w_N u/n_θ, D]‖∞"
    return "‖[w_N N, D]‖∞" if sensors is None else "‖[w_N u/n_q, w_N u/n_θ, D]‖∞"


def progress_printer(enabled: bool) -> Callable[[str], None] | None:
    """Progress lines ``[  12.3 s] message`` on stderr (None: silent)."""
    if not enabled:
        return None
    t0 = time.perf_counter()
    return lambda msg: print(f"[{time.perf_counter() - t0:6.1f} s] {msg}", file=sys.stderr, flush=True)


def print_json(payload) -> None:
    """One JSON document on stdout."""
    print(dumps(payload))


def write_file(path: str | Path, text: str) -> Path:
    """``text`` in ``path``, atomically (`write_atomic`: a failed write leaves the earlier file as it was);
    a failure is an `InputError` naming the path (exit 2), the folder made first where missing."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        write_atomic(path, text)
    except OSError as e:
        why = e.strerror or type(e).__name__
        raise InputError(f"{path}: cannot write it ({why}); an earlier file is kept") from None
    return path


def write_json(path: str | Path, payload) -> None:
    """``payload`` as indented JSON in ``path`` (`write_file`)."""
    write_file(path, dumps(payload, indent=2))


def print_table(rows: list[tuple[str, str]]) -> None:
    """``name  value`` lines, names left-aligned to one width."""
    width = max(len(k) for k, _ in rows)
    for k, val in rows:
        print(f"{k:<{width}}  {val}")


def result_lines(r: VariantResult, band: float, default_problem: bool, label: str = "‖[w_N N, D]‖∞") -> list[str]:
    """The text of one variant's optimisation result (with the Table 4.1 comparison on the default problem)."""
    v = Variant(r.variant)
    if r.best is None and not math.isfinite(r.least_infeasible.margin_db):
        return [f"{v.label}: numerical failure: no start could be evaluated in float64 (non-finite band excess)"]
    if r.best is None:
        li = r.least_infeasible
        where = ", ".join(f"{k}={val!r}" for k, val in merged_params(li.named, li.physical).items() if val is not None)
        why = "" if li.margin_db > 0 else (" (but unstable)" if not li.stable else " (but ‖·‖∞ is infinite)")
        return [
            f"{v.label}: no certified point: smallest band excess on the grid {li.margin_db:+.4g} dB "
            f"(≤ 0 is inside){why} at {where}"
        ]
    b = r.best
    named = "  ".join(f"{'m/M' if k == 'm' else k} = {val!r}" for k, val in b.named.items()) or "  ".join(
        f"{k} = {val!r}" for k, val in b.physical.items() if val is not None
    )
    peak = "∞" if math.isinf(b.peak_frequency) else f"{b.peak_frequency:.4g} rad/s"
    lines = [
        f"{v.label}: certified optimum  {named}",
        f"    {label} = {b.hinf:.7g} (peak at {peak}), band excess on the grid {b.margin_db:+.2e} dB (≤ 0 inside), "
        "stable",
        f"    starts {r.starts}, certified end points {r.feasible_starts}, distinct optima {len(r.distinct_optima)}"
        + (
            f" (others: {', '.join(f'{o.hinf:.6g}' for o in r.distinct_optima[1:4])})"
            if len(r.distinct_optima) > 1
            else ""
        ),
    ]
    if r.local_check is not None:
        lc = r.local_check
        verdict = "verified local optimum" if lc.verified else "NOT verified: a feasible probe is better"
        verdict += f" ({lc.reason})" if lc.reason else ""
        if lc.polish_rounds:
            verdict += f" after {lc.polish_rounds} further polish(es)"
        lines.append(
            f"    local check: {lc.probes} probes at radii {', '.join(f'{x:g}' for x in lc.radii)} (log space), "
            f"{lc.feasible_probes} feasible, best relative improvement {lc.best_relative_improvement:+.1e}: {verdict}"
        )
    if r.evaluation is not None:
        ev = r.evaluation
        lines.append(
            f"    band excess on [0.1, 1000] rad/s {ev.impedance_margin_continuous_db:+.3g} dB (exact), "
            f"M_S {ev.ms_db:.3g} dB, M_T {ev.mt_db:.3g} dB"
        )
    if default_problem and r.variant in TABLE_4_1 and b.named:
        t = r.thesis
        rel = ", ".join(
            f"{'m/M' if k == 'm' else k} {100 * (b.named[k] / val - 1):+.3f} %"
            for k, val in TABLE_4_1[r.variant].items()
        )
        lines.append(
            f"    Table 4.1: ‖·‖∞ = {t.hinf:.7g}, margin {t.impedance_margin_db:+.3g} dB; "
            f"ours {100 * (b.hinf / t.hinf - 1):+.3f} % in ‖·‖∞, parameters {rel}"
        )
    return lines


def proof_lines(proofs) -> list[str]:
    """The proofs of a document's points (`espijax.proof.attach_proofs`), one line each."""
    if not proofs:
        return []
    lines = ["proofs (exact rational arithmetic; `espijax verify` re-checks a JSON file):"]
    return lines + [f"    {pt.label}: {proof_line(proof).removeprefix('proof (exact): ')}" for pt, proof in proofs]


def write_experiment(
    exp: Experiment, summary: dict, out: Path, fmt: str = "png", siso_phase: np.ndarray | None = None
) -> list[Path]:
    """``frf.csv`` (ω, H1, γ², analytic responses), ``frf.<fmt>`` (`frf_figure`; fmt one of
    `espijax._plot.FORMATS`) and ``summary.json`` in folder ``out``; returns their paths. ``siso_phase``: the
    SISO model's continuous phase [deg] at ``exp.estimate.omega[1:]`` (`rational_phase_deg`), the branch the
    figure's phases are drawn on (None: each unwrapped from its first bin)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    est = exp.estimate
    with np.errstate(divide="ignore"):
        table = np.column_stack(
            [
                est.omega,
                db(est.h1),
                np.degrees(np.angle(est.h1)),
                est.coherence,
                db(exp.sampled),
                db(exp.miso),
                db(exp.siso),
            ]
        )
    csv = out / "frf.csv"
    # the vocabulary of every CSV espijax reads or writes (identify's too): frequency_rad_s, then
    # <signal>_mag_db, <signal>_phase_deg, <signal>_coherence
    header = "frequency_rad_s,h1_mag_db,h1_phase_deg,h1_coherence,sampled_mag_db,miso_mag_db,siso_mag_db"
    text = io.StringIO()
    np.savetxt(text, table[1:], delimiter=",", header=header, comments="", fmt="%.10g")
    write_file(csv, text.getvalue())
    fig = frf_figure(exp, summary.get("min_coherence", 0.9), siso_phase)
    figure = save_figure(fig, out, "frf", fmt)
    js = out / "summary.json"
    write_json(js, summary)
    return [csv, figure, js]


def frf_figure(exp: Experiment, min_coherence: float, siso_phase: np.ndarray | None = None):
    """The testbed's figure: magnitude and phase of the H1 estimate (markers, drawn over the models) against
    the continuous MISO and SISO responses, and the coherence γ²; bins with γ² < ``min_coherence`` marked
    (grey crosses). Phases: the SISO model's ``siso_phase`` where given (the branch of every other plot of
    that function), the MISO model unwrapped and moved by the multiple of 360° nearest to it at the first
    bin, the H1 estimate on the MISO model's branch bin by bin (`anchored_phase_deg`)."""
    name = "u/n_q" if exp.signal == "noise" else "u/τ_ext"
    fig, (ax, axp, axc) = new_figure(3, 1, figsize=(7.5, 8), sharex=True, gridspec_kw={"height_ratios": [3, 2, 1]})
    est = exp.estimate
    w, h1, g = est.omega[1:], est.h1[1:], est.coherence[1:]
    ok = g >= min_coherence
    model_phase = phase_deg(exp.miso[1:])
    siso_ph = phase_deg(exp.siso[1:]) if siso_phase is None else np.asarray(siso_phase)
    model_phase += 360.0 * np.round((siso_ph[0] - model_phase[0]) / 360.0)
    h1_phase = anchored_phase_deg(h1, model_phase)
    siso = "SISO model (3.19)" + (" N" if exp.signal == "noise" else " D")
    for a, model, data in (
        (ax, (db(exp.miso[1:]), db(exp.siso[1:])), db(h1)),
        (axp, (model_phase, siso_ph), h1_phase),
    ):
        a.semilogx(w, model[0], "C3", lw=1.2, zorder=2, label="MISO, continuous")
        a.semilogx(w, model[1], "k--", lw=1.0, zorder=2, label=siso)
        a.semilogx(w[ok], data[ok], "o", ms=2.5, color="C0", zorder=3, label=f"H1 estimate, γ² ≥ {min_coherence:g}")
        a.semilogx(w[~ok], data[~ok], "x", ms=3, color="0.55", zorder=3, label=f"H1 estimate, γ² < {min_coherence:g}")
        a.grid(True, which="both", alpha=0.3)
    ax.set_ylabel(f"|{name}| [dB]")
    axp.set_ylabel(f"phase of {name} [deg]")
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    ax.set_title(f"{exp.signal} test: H1 estimate against the analytic responses")
    axc.semilogx(w[ok], g[ok], "o", ms=2, color="C0")
    axc.semilogx(w[~ok], g[~ok], "x", ms=3, color="0.55")
    axc.axhline(min_coherence, color="k", lw=0.6, ls=":")
    axc.set_ylabel("γ² [-]")
    axc.set_xlabel("ω [rad/s]")
    axc.set_ylim(0, 1.05)
    axc.grid(True, which="both", alpha=0.3)
    return fig


def robust_lines(
    plant, robust: list[VariantResult], nominal: list[VariantResult], tables: list[tuple], band: float, label: str
) -> list[str]:
    """The text of a robust run: per variant the robust result, the nominal one on the set, the price, the table.

    ``tables``: per variant the rows of `price_of_robustness` and the `robustness_price` (None without both optima).
    """
    lines = [
        f"robust tuning over {len(tables[0][0])} plants (design plant M={plant.M:g}, B={plant.B:g}, K={plant.K:g})"
    ]
    for r, n, (table, price) in zip(robust, nominal, tables, strict=True):
        lines += result_lines(r, band, False, label)
        if r.best is None:
            lines.append(f"    {Variant(r.variant).label}: no controller meets the band on every plant")
        worst_nom = max((row["nominal"]["hinf"] for row in table if row["nominal"]), default=math.inf)
        ok_nom = sum(bool(row["nominal"] and row["nominal"]["ok"]) for row in table)
        if n.best is not None:
            lines.append(
                f"    nominal optimum ‖·‖∞ = {n.best.hinf:.7g} on the design plant; on the set: worst {worst_nom:.7g}, "
                f"inside the band on {ok_nom} of {len(table)} plants"
            )
        if price is not None:
            lines += price_lines(price)
        damped = any(row["plant"].get(k) for row in table for k in ("dK", "dtheta", "dq"))
        keys = "M, B, K, dK, dθ, dq" if damped else "M, B, K"
        width = 49 if damped else 29
        lines.append(f"    plant ({keys})".ljust(width) + "robust ‖·‖∞ / margin dB     nominal ‖·‖∞ / margin dB")
        lines += [_plant_row(row, damped, width) for row in table]
    return lines


def price_lines(price: dict) -> list[str]:
    """The price of robustness (`espijax.robustness_price`) in words: which objective is which."""
    d, w = price["design_plant"], price["worst_case"]
    return [
        f"    price of robustness: {100 * d['relative']:+.3f} % in ‖·‖∞ on the design plant "
        f"(robust optimum {d['robust']:.7g} against the nominal optimum {d['nominal']:.7g})",
        f"    worst case over the set: robust optimum {w['robust']:.7g}, nominal optimum {w['nominal']:.7g} "
        f"({100 * w['relative']:+.3f} %; the nominal optimum is outside the band on "
        f"{price['nominal_outside_band_on']} plant(s))",
    ]


def _plant_row(row: dict, damped: bool = False, width: int = 29) -> str:
    pl = row["plant"]
    cells = [
        "—" if row[k] is None else f"{row[k]['hinf']:9.6g} / {row[k]['margin_db']:+8.3g}{'' if row[k]['ok'] else ' ✗'}"
        for k in ("robust", "nominal")
    ]
    names = ("M", "B", "K", "dK", "dtheta", "dq") if damped else ("M", "B", "K")
    return ("    " + ", ".join(f"{pl.get(k, 0.0):.4g}" for k in names)).ljust(width) + f"{cells[0]:<28}{cells[1]}"


def sweep_lines(cfg, outcome, devices: int, out: Path) -> list[str]:
    """The text of a sweep: what ran and where the results are, then each variant's result."""
    lines = [
        f"sweep: {cfg.batches} batches of {cfg.batch_starts} starts × {len(cfg.variants)} variant(s) "
        f"({outcome.batches_resumed} found on disk, {outcome.batches_run} run now, {devices} device(s), "
        f"{outcome.seconds:.1f} s); results in {out / 'results.json'}"
    ]
    for r in outcome.results:
        lines += result_lines(r, cfg.band, False)
    return lines


def testbed_lines(variant: int, signal: str, summary: dict, files: list[Path]) -> list[str]:
    """The text of a testbed run."""
    dev = summary["max_deviation_from_miso_db"]
    return [
        f"{Variant(variant).label} {signal} test at {summary['rate_hz']:g} Hz for {summary['seconds']:g} s: "
        f"{summary['segments']} segments, γ² >= 0.9 on {summary['coherent_bins']} of {summary['bins']} bins",
        f"    peak |H1| {fmt(summary['peak_gain'])} at {fmt(summary['peak_gain_frequency_rad_s'], ' rad/s')}, "
        f"peak |u| {summary['peak_control_effort_nm']:.4g} N m, saturated samples {summary['saturated_samples']}",
        f"    deviation where γ² >= 0.9: max {fmt(dev, ' dB')} from the continuous MISO response, "
        f"{fmt(summary['max_deviation_from_sampled_db'], ' dB')} from the exact sampled loop; "
        f"95 % of bins within {fmt(summary['p95_deviation_from_miso_db'], ' dB')}",
        f"    torque limit ±{summary['torque_limit_nm']:g} N m: the command past it "
        f"{100 * summary['time_at_limit_fraction']:.3g} % of the time ({fmt(summary['time_at_limit_s'], ' s')}); "
        f"computational delay {summary['delay_samples']} sample{'' if summary['delay_samples'] == 1 else 's'}",
        *_quantisation_lines(summary.get("quantisation")),
        "    " + ", ".join(str(f) for f in files),
    ]


def _quantisation_lines(q: dict | None) -> list[str]:
    """The quantisers' share of u, measured and by the white-noise model (none without quantisation)."""
    if q is None:
        return []
    return [
        f"    quantisation: RMS of u's share {q['measured_rms_nm']:.4g} N m measured, {q['predicted_rms_nm']:.4g} N m "
        f"by the white-noise model (Δ²/12 a sample): {q['measured_vs_predicted_db']:+.2f} dB"
    ]
