"""Command line: ``espijax evaluate`` and ``espijax optimize``.

Bad input ends with one line ``espijax: error: ...`` on stderr and exit code 2.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import sys

from ._model import Plant, Reference, Variant, Weight
from ._params import FREE_NAMES, THESIS_NAMES, free_controller, from_thesis, merged_params, thesis_vector


class UsageError(Exception):
    """Bad command-line input: reported in one line, exit code 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, no usage dump
        raise UsageError(message)


def _positive(name: str, value: float) -> float:
    if not math.isfinite(value) or value <= 0:
        raise UsageError(f"{name} must be a positive finite number, got {value!r}")
    return value


def _float(name: str, text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise UsageError(f"{name}: {text!r} is not a number") from None


def _keyvals(option: str, text: str, allowed: tuple[str, ...]) -> dict[str, float]:
    """Parse ``A=1,B=2`` (keys case-sensitive, as in the thesis)."""
    out = {}
    for item in filter(None, (t.strip() for t in text.split(","))):
        if "=" not in item:
            raise UsageError(f"{option}: expected NAME=VALUE, got {item!r}")
        k, v = (t.strip() for t in item.split("=", 1))
        if k not in allowed:
            raise UsageError(f"{option}: unknown key {k!r} (allowed: {', '.join(allowed)})")
        out[k] = _positive(f"{option} {k}", _float(f"{option} {k}", v))
    return out


def _physics(args) -> tuple[Plant, Reference, Weight, float]:
    plant = Plant(**_keyvals("--plant", args.plant or "", ("M", "B", "K")))
    ref = Reference(**_keyvals("--reference", args.reference or "", ("Kv", "zeta")))
    weight = Weight(**_keyvals("--weight", args.weight or "", ("KN", "wc")))
    band = _positive("--band", args.band)
    return plant, ref, weight, band


_SENSOR_FLAGS = {
    "observer_gain": "--observer-gain",
    "derivative_corner": "--derivative-corner",
    "velocity_corner": "--velocity-corner",
}


def _sensor_options(args, defaults):
    """`Sensors` from ``--observer-gain``, ``--derivative-corner``, ``--velocity-corner``
    (``defaults`` where one is not given), every value checked positive and finite."""
    from ._miso import Sensors

    values = {k: getattr(defaults, k) if getattr(args, k) is None else getattr(args, k) for k in _SENSOR_FLAGS}
    return Sensors(**{k: None if v is None else _positive(_SENSOR_FLAGS[k], v) for k, v in values.items()})


def _sensors(args):
    """The MISO `Sensors` of ``--noise-model miso`` and its options (None: the SISO model)."""
    from ._miso import Sensors

    if args.noise_model == "siso":
        given = [flag for k, flag in _SENSOR_FLAGS.items() if getattr(args, k) is not None]
        if given:
            raise UsageError(f"{given[0]} needs --noise-model miso (the SISO model has no sensors)")
        return None
    return _sensor_options(args, Sensors())


def _objective_label(sensors) -> str:
    return "‖[w_N N, D]‖∞" if sensors is None else "‖[w_N u/n_q, w_N u/n_θ, D]‖∞"


def _variant(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise UsageError(f"unknown variant {text!r} (choose 0, 1, 2, 3 or 4)") from None
    if v not in range(5):
        raise UsageError(f"unknown variant {text!r} (choose 0, 1, 2, 3 or 4)")
    return v


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--plant", help="M=..,B=..,K=.. (kg m², kg m², N m/rad)")
    p.add_argument("--reference", help="Kv=..,zeta=.. of ESπV")
    p.add_argument("--weight", help="KN=..,wc=.. of w_N = KN/(s+wc)³")
    p.add_argument("--band", type=float, default=6.0, help="impedance band [dB] (default 6)")
    p.add_argument("--json", action="store_true", help="print JSON")


def _noise_options(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--noise-model",
        choices=("siso", "miso"),
        default="siso",
        help="siso: the thesis model (3.19); miso: q and θ measured separately (Section 3.4)",
    )
    p.add_argument("--observer-gain", type=float, help="miso: momentum observer gain K_O [1/s] (default: sensor)")
    p.add_argument("--derivative-corner", type=float, help="miso: corner of the τ̇_ext filter [rad/s] (default: ideal)")
    p.add_argument("--velocity-corner", type=float, help="miso: corner of the q̇, θ̇ filter [rad/s] (default: ideal)")


def _controller_from_args(variant: int, params: list[str], param_set: str | None, plant, ref):
    named = {}
    for item in params:
        if "=" not in item:
            raise UsageError(f"--param: expected NAME=VALUE, got {item!r}")
        k, v = (t.strip() for t in item.split("=", 1))
        named[k] = _positive(f"--param {k}", _float(f"--param {k}", v))
    free_only = {"Kq", "Dq", "Deta"}
    if param_set is None:
        param_set = "free" if free_only & set(named) else "thesis"
    if param_set == "thesis":
        allowed = THESIS_NAMES[variant]
        unknown = sorted(set(named) - set(allowed))
        if unknown:
            raise UsageError(
                f"unknown parameter {unknown[0]!r} for ESπ{variant} "
                f"(thesis set: {', '.join(allowed) or 'none'}; free set: {', '.join(FREE_NAMES)})"
            )
        theta = thesis_vector(variant, named)
        return from_thesis(variant, theta, plant, ref), {
            k: (float(theta[1]) if k == "m" else float(theta[0])) for k in allowed
        }
    unknown = sorted(set(named) - set(FREE_NAMES))
    if unknown:
        raise UsageError(f"unknown parameter {unknown[0]!r} (free set: {', '.join(FREE_NAMES)})")
    return free_controller(variant, named, plant, ref), {}


def _fmt(x, unit="") -> str:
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


def cmd_evaluate(args) -> int:
    from ._evaluate import evaluate

    variant = _variant(args.variant)
    plant, ref, weight, band = _physics(args)
    c, named = _controller_from_args(variant, args.param or [], args.params, plant, ref)
    sensors = _sensors(args)
    ev = evaluate(variant, c, plant, ref, weight, band, named=named)
    miso = None
    if sensors is not None:
        from ._optimize import certify_controller

        ct = certify_controller(variant, c, plant, ref, weight, band, sensors)
        miso = {
            "hinf": ct.hinf if math.isfinite(ct.hinf) else "inf",
            "peak_frequency": ct.peak_frequency if math.isfinite(ct.peak_frequency) else "inf",
            "impedance_margin_db": ct.margin_db,
            "stable": ct.stable,
            "certified": ct.certified,
            "sensors": sensors._asdict(),
        }
    if args.json:
        print(json.dumps(ev.to_json() | ({} if miso is None else {"miso": miso})))
        return 0
    v = Variant(variant)
    rows = [("variant", v.label)]
    rows += [("m/M" if k == "m" else k, _fmt(val)) for k, val in named.items()]
    units = {"Kq": " N m/rad", "Km": " N m/rad", "Dq": " N m s/rad", "Deta": " N m s/rad", "m": " kg m²"}
    rows += [(k, _fmt(val, units[k])) for k, val in ev.physical.items() if val is not None]
    rows += [
        ("‖[w_N N, D]‖∞", _fmt(ev.hinf)),
        ("peak frequency", _fmt(ev.peak_frequency, " rad/s")),
        ("impedance margin (grid)", _fmt(ev.impedance_margin_db, " dB")),
        ("impedance margin (exact)", _fmt(ev.impedance_margin_continuous_db, " dB")),
        (f"feasible (±{band:g} dB)", _fmt(ev.feasible)),
        ("stable", _fmt(ev.stable)),
        ("max pole real part", _fmt(ev.max_pole_real, " 1/s")),
        ("min pole damping", _fmt(min(ev.damping) if len(ev.damping) else None)),
        ("M_S", f"{_fmt(ev.ms_db, ' dB')} at {_fmt(ev.ms_frequency, ' rad/s')}"),
        ("M_T", f"{_fmt(ev.mt_db, ' dB')} at {_fmt(ev.mt_frequency, ' rad/s')}"),
    ]
    if miso is not None:
        rows += [
            ("MISO " + _objective_label(sensors), _fmt(miso["hinf"])),
            ("MISO peak frequency", _fmt(miso["peak_frequency"], " rad/s")),
            ("MISO impedance margin (grid)", _fmt(miso["impedance_margin_db"], " dB")),
            ("MISO stable (χ Hurwitz)", _fmt(miso["stable"])),
        ]
    width = max(len(k) for k, _ in rows)
    for k, val in rows:
        print(f"{k:<{width}}  {val}")
    return 0


def _progress(enabled: bool):
    """Progress lines on stderr, only on a terminal."""
    if not enabled:
        return None
    import time

    t0 = time.perf_counter()
    return lambda msg: print(f"[{time.perf_counter() - t0:6.1f} s] {msg}", file=sys.stderr, flush=True)


def _optimize_variants(text: str) -> list[int]:
    if text == "all":
        return [1, 2, 3, 4]
    v = _variant(text)
    if v == 0:
        raise UsageError("ESπ0 cannot be optimised: its D is improper, so its objective is infinite")
    return [v]


def _result_lines(r, band: float, default_problem: bool, label: str = "‖[w_N N, D]‖∞") -> list[str]:
    from ._params import TABLE_4_1

    v = Variant(r.variant)
    if r.best is None:
        li = r.least_infeasible
        where = ", ".join(
            f"{k}={val:.6g}" for k, val in merged_params(li.named, li.physical).items() if val is not None
        )
        why = "" if li.margin_db > 0 else (" (but unstable)" if not li.stable else " (but ‖·‖∞ is infinite)")
        return [f"{v.label}: no certified point: smallest grid margin {li.margin_db:+.4g} dB{why} at {where}"]
    b = r.best
    named = "  ".join(f"{'m/M' if k == 'm' else k} = {val:.6g}" for k, val in b.named.items()) or "  ".join(
        f"{k} = {val:.6g}" for k, val in b.physical.items() if val is not None
    )
    peak = "∞" if math.isinf(b.peak_frequency) else f"{b.peak_frequency:.4g} rad/s"
    lines = [
        f"{v.label}: certified optimum  {named}",
        f"    {label} = {b.hinf:.7g} (peak at {peak}), grid margin {b.margin_db:+.2e} dB, stable",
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
        lines.append(
            f"    local check: {lc.probes} probes at radii {', '.join(f'{x:g}' for x in lc.radii)} (log space), "
            f"{lc.feasible_probes} feasible, best relative improvement {lc.best_relative_improvement:+.1e}: {verdict}"
        )
    if r.evaluation is not None:
        ev = r.evaluation
        lines.append(
            f"    exact continuous margin {ev.impedance_margin_continuous_db:+.3g} dB, "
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


def cmd_optimize(args) -> int:
    from ._evaluate import evaluate
    from ._optimize import OptimizeConfig, optimize
    from ._params import TABLE_4_1, from_thesis, thesis_vector

    free = args.params == "free"
    variants = _optimize_variants(args.variant)
    plant, ref, weight, band = _physics(args)
    if args.starts < 1:
        raise UsageError("--starts must be at least 1")
    cfg = OptimizeConfig(optimizer=args.optimizer, free=free)
    sensors = _sensors(args)
    plants = _plant_set(args, plant)
    if plants is not None:
        return _robust_optimize(args, variants, cfg, plant, ref, weight, band, plants, sensors)
    results = optimize(
        variants,
        starts=args.starts,
        seed=args.seed,
        config=cfg,
        plant=plant,
        ref=ref,
        weight=weight,
        band=band,
        progress=_progress(sys.stderr.isatty() and not args.json),
        sensors=sensors,
    )
    # the SISO figures (Table 4.1, M_S, M_T) describe the thesis model only
    default_problem = (plant, ref, weight, band) == (Plant(), Reference(), Weight(), 6.0) and not free
    default_problem = default_problem and sensors is None
    for r in results:
        if r.best is not None and sensors is None:
            r.evaluation = evaluate(r.variant, r.best.controller, plant, ref, weight, band, named=r.best.named)
        if default_problem and r.variant in TABLE_4_1:
            named = TABLE_4_1[r.variant]
            r.thesis = evaluate(r.variant, from_thesis(r.variant, thesis_vector(r.variant, named)), named=named)
    payload = [r.to_json() for r in results]
    for r, d in zip(results, payload, strict=True):
        d["noise_model"] = args.noise_model
        if sensors is not None:
            d["sensors"] = sensors._asdict()
        if r.thesis is not None:
            d["table_4_1"] = r.thesis.to_json()
    if args.out:
        with open(args.out, "w") as fh:
            json.dump(payload, fh, indent=2)
    if args.json:
        print(json.dumps(payload))
    else:
        for r in results:
            print("\n".join(_result_lines(r, band, default_problem, _objective_label(sensors))))
    failed = [r for r in results if r.best is None]
    if failed:
        labels = ", ".join(Variant(r.variant).label for r in failed)
        li = min((r.least_infeasible for r in failed), key=lambda o: o.margin_db)
        print(
            f"espijax: infeasible: no start of {labels} reached the ±{band:g} dB band "
            f"(least infeasible: grid margin {li.margin_db:+.4g} dB)",
            file=sys.stderr,
        )
        return 1
    return 0


def _plant_set(args, nominal: Plant):
    """The plant set of ``--plant-set FILE`` or ``--plant-range ...`` (None: nominal tuning)."""
    from ._robust import ConfigError, load_plant_set, parse_plant_range, plant_grid

    try:
        if args.plant_set and args.plant_range:
            raise UsageError("give --plant-set or --plant-range, not both")
        if args.plant_set:
            return load_plant_set(args.plant_set, nominal)
        if args.plant_range:
            ranges = dict(parse_plant_range(t) for t in args.plant_range)
            return plant_grid(nominal, ranges)
    except ConfigError as e:
        raise UsageError(str(e)) from None
    return None


def _robust_optimize(args, variants, cfg, plant, ref, weight, band, plants, sensors) -> int:
    """Robust and nominal optimum per variant, and both on every plant (the price of robustness)."""
    from ._optimize import optimize
    from ._robust import plant_rows, price_of_robustness

    progress = _progress(sys.stderr.isatty() and not args.json)
    common = dict(starts=args.starts, seed=args.seed, config=cfg, ref=ref, weight=weight, band=band, sensors=sensors)
    robust = optimize(variants, plant=plant, plants=plants, progress=progress, **common)
    nominal = optimize(variants, plant=plant, progress=progress, **common)
    payload = {"plants": plant_rows(plants), "variants": []}
    lines = [
        f"robust tuning over {len(payload['plants'])} plants (design plant M={plant.M:g}, B={plant.B:g}, K={plant.K:g})"
    ]
    for r, n in zip(robust, nominal, strict=True):
        table = price_of_robustness(r.variant, r.best, n.best, plants, ref, weight, band, sensors)
        payload["variants"].append(
            {"variant": r.variant, "robust": r.to_json(), "nominal": n.to_json(), "per_plant": table}
        )
        lines += _result_lines(r, band, False, _objective_label(sensors))
        label = Variant(r.variant).label
        if r.best is None:
            lines.append(f"    {label}: no controller meets the band on every plant")
        worst_nom = max((row["nominal"]["hinf"] for row in table if row["nominal"]), default=math.inf)
        ok_nom = sum(bool(row["nominal"] and row["nominal"]["ok"]) for row in table)
        if n.best is not None:
            lines.append(
                f"    nominal optimum ‖·‖∞ = {n.best.hinf:.7g} on the design plant; on the set: worst {worst_nom:.7g}, "
                f"inside the band on {ok_nom} of {len(table)} plants"
            )
        if r.best is not None and n.best is not None:
            lines.append(
                f"    price of robustness: {100 * (r.best.hinf / n.best.hinf - 1):+.3f} % in ‖·‖∞ over the nominal"
            )
        lines.append("    plant (M, B, K)          robust ‖·‖∞ / margin dB     nominal ‖·‖∞ / margin dB")
        for row in table:
            pl = row["plant"]
            cells = [
                "—"
                if row[k] is None
                else f"{row[k]['hinf']:9.6g} / {row[k]['margin_db']:+8.3g}{'' if row[k]['ok'] else ' ✗'}"
                for k in ("robust", "nominal")
            ]
            lines.append(f"    {pl['M']:.4g}, {pl['B']:.4g}, {pl['K']:.4g}".ljust(29) + f"{cells[0]:<28}{cells[1]}")
    if args.out:
        with open(args.out, "w") as fh:
            json.dump(payload, fh, indent=2)
    print(json.dumps(payload) if args.json else "\n".join(lines))
    failed = [r for r in robust if r.best is None]
    if failed:
        labels = ", ".join(Variant(r.variant).label for r in failed)
        print(
            f"espijax: infeasible: no robust controller of {labels} meets the ±{band:g} dB band on every plant",
            file=sys.stderr,
        )
        return 1
    return 0


@contextlib.contextmanager
def _stdout_to_stderr(enabled: bool):
    """Point file descriptor 1 at stderr while active (``enabled``), so C++ libraries'
    logging cannot mix into the JSON that the command prints on stdout."""
    if not enabled:
        yield
        return
    sys.stdout.flush()
    saved = os.dup(1)
    os.dup2(2, 1)
    try:
        yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)


def cmd_sweep(args) -> int:
    from pathlib import Path

    from ._robust import ConfigError
    from ._sweep import init_distributed, load_config, run_sweep

    multi_host = args.coordinator is not None
    try:
        cfg = load_config(args.config)
        with _stdout_to_stderr(multi_host):  # gloo logs its connections on the C-level stdout
            init_distributed(args.coordinator, args.num_processes, args.process_id)
            import jax

            devices = jax.devices()
            if args.devices is not None:
                if not 1 <= args.devices <= len(devices):
                    raise UsageError(f"--devices must be between 1 and {len(devices)}, got {args.devices}")
                devices = devices[: args.devices]
            outcome = run_sweep(cfg, Path(args.out), devices, progress=_progress(sys.stderr.isatty()))
    except ConfigError as e:
        raise UsageError(str(e)) from None
    payload = {
        "batches": cfg.batches,
        "batches_run": outcome.batches_run,
        "batches_resumed": outcome.batches_resumed,
        "devices": len(devices),
        "results": [r.to_json() for r in outcome.results],
    }
    if args.json:
        print(json.dumps(payload))
    else:
        print(
            f"sweep: {cfg.batches} batches of {cfg.batch_starts} starts × {len(cfg.variants)} variant(s) "
            f"({outcome.batches_resumed} found on disk, {outcome.batches_run} run now, {len(devices)} device(s), "
            f"{outcome.seconds:.1f} s); results in {Path(args.out) / 'results.json'}"
        )
        for r in outcome.results:
            print("\n".join(_result_lines(r, cfg.band, False)))
    return 0 if all(r.best is not None for r in outcome.results) else 1


def cmd_testbed(args) -> int:
    from pathlib import Path

    from ._testbed import RATE, TESTBED_SENSORS, run_experiment, summarise_experiment, write_experiment

    variant = _variant(args.variant)
    plant, ref, _weight, _band = _physics(args)
    c, named = _controller_from_args(variant, args.param or [], args.params, plant, ref)
    sensors = _sensor_options(args, TESTBED_SENSORS)
    rate = _positive("--rate", args.rate if args.rate is not None else RATE)
    seconds = _positive("--seconds", args.seconds if args.seconds is not None else 32.0)
    extra = {} if args.psd is None else {"psd": _positive("--psd", args.psd)}
    if args.signal == "impact":
        extra |= {"impact_peak": _positive("--impact-peak", args.impact_peak)}
    exp = run_experiment(variant, c, plant, sensors, args.signal, seconds, rate, seed=args.seed, **extra)
    summary = summarise_experiment(exp)
    summary |= {"variant": variant, "params": merged_params(named, {}), "rate_hz": rate, "seconds": seconds}
    summary["sensors"] = sensors._asdict()
    out = Path(args.out)
    files = write_experiment(exp, summary, out)
    if args.json:
        print(json.dumps(summary))
        return 0
    dev = summary["max_deviation_from_miso_db"]
    print(
        f"{Variant(variant).label} {args.signal} test at {rate:g} Hz for {seconds:g} s: "
        f"{summary['segments']} segments, γ² >= 0.9 on {summary['coherent_bins']} of {summary['bins']} bins"
    )
    print(
        f"    peak |H1| {_fmt(summary['peak_gain'])} at {_fmt(summary['peak_gain_frequency_rad_s'], ' rad/s')}, "
        f"peak |u| {summary['peak_control_effort_nm']:.4g} N m, saturated samples {summary['saturated_samples']}"
    )
    print(
        f"    deviation where γ² >= 0.9: max {_fmt(dev, ' dB')} from the continuous MISO response, "
        f"{_fmt(summary['max_deviation_from_sampled_db'], ' dB')} from the exact sampled loop; "
        f"95 % of bins within {_fmt(summary['p95_deviation_from_miso_db'], ' dB')}"
    )
    print("    " + ", ".join(str(f) for f in files))
    return 0


def cmd_reproduce(args) -> int:
    from pathlib import Path

    from ._figures import reproduce

    report = reproduce(Path(args.out), args.quick, progress=_progress(sys.stderr.isatty()))
    print(report)
    return 0


_COMMANDS = ("evaluate", "optimize", "sweep", "testbed", "reproduce")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="espijax", description="Tune ESπ impedance controllers (H∞, JAX).")
    sub = parser.add_subparsers(dest="command", parser_class=_Parser)
    ev = sub.add_parser("evaluate", help="exact figures of one controller")
    ev.add_argument("--variant", required=True, help="0..4")
    ev.add_argument(
        "--param",
        action="append",
        metavar="NAME=VALUE",
        help="thesis names: X, m (=m/M) for ESπ1/2; Km, m for ESπ3/4; free set: Kq, Km, Dq, Deta, m (kg m²)",
    )
    ev.add_argument(
        "--params",
        choices=("thesis", "free"),
        default=None,
        help="parameter set (default: thesis, or free if Kq, Dq or Deta is given)",
    )
    _common(ev)
    _noise_options(ev)
    ev.set_defaults(func=cmd_evaluate)
    op = sub.add_parser("optimize", help="certified multi-start optimisation (Table 4.1)")
    op.add_argument("--variant", required=True, help="1, 2, 3, 4 or all")
    op.add_argument("--starts", type=int, default=64, help="random starts per variant (default 64)")
    op.add_argument("--seed", type=int, default=0)
    op.add_argument("--optimizer", choices=("adam", "lbfgs"), default="adam")
    op.add_argument("--params", choices=("thesis", "free"), default="thesis")
    op.add_argument("--out", help="also write the JSON to this file")
    op.add_argument("--plant-set", help="robust tuning over the plant set in this TOML file (grid or samples)")
    op.add_argument(
        "--plant-range",
        action="append",
        metavar="NAME=LO:HI[:COUNT]",
        help="robust tuning over a grid of M, B or K (repeatable; COUNT default 3)",
    )
    _common(op)
    _noise_options(op)
    op.set_defaults(func=cmd_optimize)
    sw = sub.add_parser("sweep", help="resumable, device-sharded sweep from a TOML config")
    sw.add_argument("config", help="sweep config (TOML)")
    sw.add_argument("--out", required=True, help="output folder: manifest.json, records.jsonl, results.json")
    sw.add_argument("--devices", type=int, help="use the first N JAX devices (default: all)")
    sw.add_argument("--json", action="store_true", help="print JSON")
    sw.add_argument("--coordinator", help="multi-host: jax.distributed coordinator HOST:PORT")
    sw.add_argument("--num-processes", type=int, help="multi-host: number of processes")
    sw.add_argument("--process-id", type=int, help="multi-host: this process's index")
    sw.set_defaults(func=cmd_sweep)
    tb = sub.add_parser("testbed", help="virtual testbed: sampled loop, noise or impact test, H1 estimate")
    tb.add_argument("--variant", required=True, help="0..4")
    tb.add_argument("--param", action="append", metavar="NAME=VALUE", help="as for evaluate")
    tb.add_argument("--params", choices=("thesis", "free"), default=None, help="parameter set (as for evaluate)")
    tb.add_argument("--signal", required=True, choices=("noise", "impact"), help="excitation")
    tb.add_argument("--seconds", type=float, help="simulated time [s] (default 32)")
    tb.add_argument("--rate", type=float, help="controller rate [Hz] (default 3000)")
    tb.add_argument("--psd", type=float, help="noise on q [W/Hz] (default 1e-9 noise test, 1e-14 impact test)")
    tb.add_argument("--impact-peak", type=float, default=10.0, help="impact torque peak [N m] (default 10)")
    tb.add_argument("--seed", type=int, default=0)
    tb.add_argument("--out", default="out/testbed", help="output folder (default out/testbed)")
    tb.add_argument("--observer-gain", type=float, help="momentum observer gain K_O [1/s] (default: torque sensor)")
    tb.add_argument("--derivative-corner", type=float, help="τ̇_ext filter corner [rad/s] (default 500, ESπ0 only)")
    tb.add_argument("--velocity-corner", type=float, help="q̇, θ̇ filter corner [rad/s] (default 500)")
    _common(tb)
    tb.set_defaults(func=cmd_testbed)
    rp = sub.add_parser("reproduce", help="the thesis's figures and tables, and new studies -> report.md")
    rp.add_argument("--out", default="out", help="output folder (default ./out)")
    rp.add_argument("--quick", action="store_true", help="few starts, coarse grids")
    rp.set_defaults(func=cmd_reproduce)
    return parser


def _enable_compilation_cache() -> None:
    """Persist XLA compilations between CLI runs (first run compiles, later runs load)."""
    import jax

    path = os.environ.get("ESPIJAX_CACHE", os.path.join(os.path.expanduser("~"), ".cache", "espijax"))
    try:
        os.makedirs(path, exist_ok=True)
        jax.config.update("jax_compilation_cache_dir", path)
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.2)
    except OSError:
        pass  # read-only home: run without the cache


def main(argv: list[str] | None = None) -> int:
    try:
        _enable_compilation_cache()
        parser = build_parser()
        args = parser.parse_args(argv)
        if not getattr(args, "func", None):
            raise UsageError("choose a command: " + ", ".join(_COMMANDS))
        return args.func(args)
    except UsageError as e:
        print(f"espijax: error: {e}", file=sys.stderr)
        return 2
    except ValueError as e:
        print(f"espijax: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("espijax: interrupted", file=sys.stderr)
        return 130


def entry() -> None:
    sys.exit(main())
