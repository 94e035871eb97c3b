"""``espijax identify DATA.csv``: the plant fitted to a measured frequency response or time series.

Writes ``plant.json`` (M, B, K, dK, dtheta, dq and ``<name>_stderr`` of each fitted one, the
file `--plant-file` reads), ``identify.png`` (or ``--format``'s; Bode plots of the data over the fit) and, for
a time series, ``frf.csv`` (its H1 estimate, in the frequency-response format).
"""

from __future__ import annotations

import sys

import numpy as np

from .._errors import InputError
from .._limits import check_range
from .._plot import anchored_phase_deg, bode, db, fixed_margins, new_figure, preload, rational_phase_deg, save
from ..identification import (
    HOLDS,
    LEVEL,
    METHODS,
    MIN_COHERENCE,
    fitted_responses,
    identify,
    read_measurements,
    write_frf_csv,
)
from ..model import DAMPERS, PLANT_KEYS
from . import _options as opt
from ._render import print_json, progress_printer, versioned, write_json


def add_parser(sub) -> None:
    p = sub.add_parser(
        "identify",
        help="fit the plant (M, B, K and dampers) to measured responses",
        epilog="example: espijax identify experiments/data/frf.csv --out lab/fit",
    )
    p.add_argument(
        "data",
        help="frequency-response CSV (frequency_rad_s, y_mag_db, y_phase_deg[, y_coherence]) "
        "or time series (time_s,u,q,theta)",
    )
    p.add_argument(
        "--fit", default=",".join(PLANT_KEYS), help=f"parameters to fit (default: all six, {','.join(PLANT_KEYS)})"
    )
    p.add_argument(
        "--fix", action="append", metavar="NAME=VALUE", help="a parameter held fixed (repeatable; default: none)"
    )
    p.add_argument("--segment-seconds", type=float, default=10.0, help="time series: H1 segment [s] (default 10)")
    p.add_argument("--overlap", type=float, default=0.5, help="time series: segment overlap in [0, 1) (default 0.5)")
    p.add_argument("--max-frequency", type=float, help="time series: highest bin [rad/s] (default 2π·rate/20)")
    p.add_argument(
        "--hold",
        choices=(*HOLDS, "auto"),
        default="auto",
        help="u held over each sample (zoh, a digital drive), linear between samples (foh, scipy's lsim), or "
        "continuous (none: fit the continuous plant); auto (the default) fits each and keeps the most likely. "
        "A frequency-response CSV needs --rate for zoh and foh (auto without --rate: none)",
    )
    p.add_argument(
        "--rate",
        type=float,
        metavar="HZ",
        help="frequency-response CSV: the sample rate of the signals it was estimated from (the frf.csv of a "
        "time series: that series' rate), for --hold zoh, foh or auto; a time series gives its own (default: "
        "none, not sampled)",
    )
    p.add_argument(
        "--method",
        choices=METHODS,
        help="time series: record (the default: the whole record's DFT with its transient, started from the H1 "
        "fit) or h1 (the H1 estimate only); a frequency-response CSV is always fitted as it is (h1)",
    )
    p.add_argument(
        "--out", metavar="DIR", help=f"{opt.OUT_HELP} (default: a new folder out/identify, out/identify-2, ...)"
    )
    p.add_argument("--json", action="store_true", help="print JSON instead of text")
    opt.add_format_option(p)
    opt.add_progress_option(p)
    p.set_defaults(func=run)


def _names(text: str) -> tuple[str, ...]:
    names = tuple(t.strip() for t in text.split(",") if t.strip())
    bad = [n for n in names if n not in PLANT_KEYS]
    if bad or not names:
        raise InputError(f"--fit: unknown parameter {bad[0] if bad else text!r} (use {', '.join(PLANT_KEYS)})")
    if len(set(names)) < len(names):
        raise InputError(f"--fit: {next(n for n in names if names.count(n) > 1)} given twice")
    return names


def run(args) -> int:
    fit = _names(args.fit)
    fixed = {}
    for item in args.fix or []:
        values = opt.keyvals("--fix", item, PLANT_KEYS, DAMPERS)
        again = set(values) & set(fixed)
        if again:
            raise InputError(f"--fix: {sorted(again)[0]} given twice")
        fixed |= values
    # nothing is made before the input is accepted: the folder is tried here, made by the first write
    out = opt.new_folder("out/identify") if args.out is None else opt.output_folder("--out", args.out, create=False)
    opt.not_an_input("--out", [out / n for n in ("plant.json", "frf.csv", f"identify.{args.format}")], args)
    seg = opt.positive("--segment-seconds", args.segment_seconds)
    top = None if args.max_frequency is None else opt.positive("--max-frequency", args.max_frequency)
    rate = None if args.rate is None else opt.ranged("rate", "--rate", args.rate)
    data, info = read_measurements(args.data, seg, args.overlap, top, hold=args.hold, rate=rate)
    progress = progress_printer(opt.progress_enabled(args, quiet=args.json))
    preload()  # matplotlib for the figure, imported while the fits run
    result = identify(data, fit, fixed, method=args.method, progress=progress)
    unphysical = _outside_ranges(result.plant_json())
    if unphysical:  # a plant.json every other verb would refuse is a failed fit, not a result
        print(
            f"espijax: identify: the fitted plant is outside the physical ranges ({unphysical}); "
            "nothing written: check the data's units and columns",
            file=sys.stderr,
        )
        return 1
    write_json(out / "plant.json", result.plant_json())
    files = [out / "plant.json"]
    try:
        if info is not None:
            files.append(write_frf_csv(out / "frf.csv", data))
        files.append(_figure(data, result, out, args.format))
    except OSError as e:
        raise InputError(f"--out {out}: cannot write it ({e.strerror or type(e).__name__})") from None
    payload = versioned(
        "identify",
        {
            "data": args.data,
            "source": data.source,
            "method": result.method,
            "hold": result.hold,
            "hold_scores": result.hold_scores,
            "rate_hz": data.sample_rate,
            "fit": list(fit),
            "fixed": fixed,
            "time_series": info,
        },
        plant=result.plant_json(),
        residual_db=result.residual_db,
        residual_deg=result.residual_deg,
        adequacy=result.adequacy.as_dict(),
        standard_errors_trustworthy=result.adequate,
        points=result.points,
        starts=result.starts,
        files=[str(f) for f in files],
    )
    if args.json:
        print_json(payload)
        return 0
    how = "the whole record's DFT with its transient, from the H1 fit" if result.method == "record" else "H1"
    lines = [f"identify: {data.source}; fit: {how}; {result.points} complex points, {result.starts} starts"]
    scores = result.hold_scores
    tried = "" if not scores else " (scores " + ", ".join(f"{h} {v:.6g}" for h, v in scores.items()) + ")"
    rate = "" if data.sample_rate is None else f" at {data.sample_rate:g} Hz"
    unsampled = " (no --rate: the continuous plant)" if info is None and data.sample_rate is None else ""
    lines.append(f"    hold: {result.hold}{rate}{' (auto)' if scores else ''}{tried}{unsampled}")
    for k in PLANT_KEYS:
        v = result.params[k]
        if k in result.stderr:
            se = result.stderr[k]
            rel = f" ({100 * se / v:.2g} %)" if v else ""
            lines.append(f"    {k:7s} = {v:.9g} ± {se:.3g}{rel}")
        else:
            lines.append(f"    {k:7s} = {v:.9g} (fixed)")
    for y in result.residual_db:
        lines.append(f"    residual {y}/u: {result.residual_db[y]:.3g} dB, {result.residual_deg[y]:.3g}° (RMS)")
    lines += _adequacy_lines(result)
    lines.append("files: " + ", ".join(str(f) for f in files))
    if info is not None:
        lines.append(f"    (frf.csv is this sampled record's H1 estimate: refit it with --rate {data.sample_rate:g})")
    print("\n".join(lines))
    return 0


def _adequacy_lines(result) -> list[str]:
    """The adequacy test's verdict; where the model does not fit, the warning about the standard errors."""
    a = result.adequacy
    test = f"whiteness of the residuals (Ljung-Box, lags {a.lags[0]}-{a.lags[1]}): Q = {a.statistic:.4g}, "
    test += f"{a.dof} dof, p = {a.p_value:.3g}"
    if a.adequate:
        return [f"    model adequate: {test}"]
    return [
        f"    MODEL INADEQUATE: {test} < {LEVEL:g}: the residuals are systematic, not noise;",
        "    the ± standard errors above assume a fitting model and are NOT trustworthy (plant.json says so,",
        "    --robust-sigma refuses them); check --hold and --rate, the fitted parameters and the data",
    ]


def _outside_ranges(plant: dict) -> str | None:
    """The first fitted value outside `espijax._limits.RANGES` (the ranges a plant file is read with), or None."""
    for k in PLANT_KEYS:
        try:
            check_range(k, plant[k], k)
        except InputError as e:
            return str(e)
    return None


def continuous_phases(params: dict, omega) -> dict[str, np.ndarray]:
    """The continuous plant's phases [deg] of q/u and θ/u (`rational_phase_deg`: the branch of Fig 3.1).

    From the equations of motion (`Plant`): with a = M s² + (d_K + d_q) s + K, b = B s² + (d_K + d_θ) s + K
    and c = d_K s + K, ``q/u = c/(a b − c²)`` and ``θ/u = a/(a b − c²)``. params: the six of `PLANT_KEYS`.
    """
    M, B, K, dK, dth, dq = (float(params[k]) for k in PLANT_KEYS)
    a, b, c = np.array([M, dK + dq, K]), np.array([B, dK + dth, K]), np.array([dK, K])
    det = np.polysub(np.polymul(a, b), np.polymul(c, c))
    return {"q": rational_phase_deg(c, det, omega), "theta": rational_phase_deg(a, det, omega)}


#: the identify figure's margins [in]: left, right, bottom, top (`fixed_margins`)
FIGURE_MARGINS = (0.85, 0.15, 0.56, 0.32)


def _figure(data, result, out, fmt: str = "png"):
    """``identify.<fmt>``: magnitude and phase of each measured response (markers, over the fit's
    line; bins with γ² < `MIN_COHERENCE` grey crosses), the data's phase on the fit's branch."""
    # the subplots' area of a 6 in x 6 in figure per output at matplotlib's default margins, with margins that
    # hold the labels of a Bode plot (tick labels up to "−1000"): a fixed layout, so the figure is drawn once
    layout = fixed_margins((4.65 * len(data.responses), 4.62), *FIGURE_MARGINS)
    fig, axes = new_figure(2, len(data.responses), squeeze=False, sharex=True, **layout)
    # the fit drawn on a dense grid (the data's bins, 1 Hz apart in a 1 s multisine, under-resolve a resonance);
    # both grids in one call of one compiled program
    dense = np.geomspace(data.omega.min(), data.omega.max(), 800)
    both = fitted_responses(result.params, np.concatenate([data.omega, dense]), result.hold, data.sample_rate)
    model, model_dense = (
        {y: both[i, part] for i, y in enumerate(("q", "theta"))}
        for part in (slice(0, data.omega.size), slice(data.omega.size, None))
    )
    continuous, continuous_dense = continuous_phases(result.params, data.omega), continuous_phases(result.params, dense)
    for j, y in enumerate(data.responses):
        ax = axes[:, j]
        g = data.coherence.get(y)
        ok = np.ones(data.omega.size, bool) if g is None else g >= MIN_COHERENCE
        # the fitted (sampled) response's phase on the continuous plant's branch: a hold lags by less than 180°
        branch = anchored_phase_deg(model[y], continuous[y])
        h = data.responses[y]
        line = anchored_phase_deg(model_dense[y], continuous_dense[y])
        bode(ax, dense, model_dense[y], "fit", phase=line, color="C3", zorder=2)
        measured = (db(h), anchored_phase_deg(h, branch))
        for a, values in zip(ax, measured, strict=True):
            a.semilogx(data.omega[ok], values[ok], ".", ms=4, color="C0", zorder=3, label="data")
            if not ok.all():  # sensor noise, not the plant
                low = f"data, γ² < {MIN_COHERENCE:g}"
                a.semilogx(data.omega[~ok], values[~ok], "x", ms=3, color="0.6", zorder=3, label=low)
        ax[1].set_xlabel("frequency ω [rad/s]")
        ax[0].set_xlabel("")
        ax[0].set_title(f"{'q' if y == 'q' else 'θ'}/u")
        ax[0].legend(fontsize=8, loc="lower left")
    return save(fig, out, "identify", fmt, tight=False)
