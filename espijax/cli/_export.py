"""``espijax export``: the tuned controller as the discrete-time system the testbed runs, for a real-time target.

Writes ``controller.json`` (A, B, C, D and the metadata), and with ``--format c`` also
``espi_controller.h`` and ``espi_controller.c`` (dependency-free C99).
"""

from __future__ import annotations

from .._errors import InputError
from ..model import Sampling, merged_params
from ..testbed import RATE, c_header, c_source, export_controller
from . import _options as opt
from ._from import add_from_option, apply_from
from ._render import echo_lines, fmt, print_json, problem_echo, versioned, write_file, write_json


def add_parser(sub) -> None:
    ex = sub.add_parser(
        "export",
        help="the discrete controller (JSON, C99) for a real-time system",
        epilog="examples: `espijax export --from lab/opt --format c --out lab/export` (the optimum that "
        "`optimize --out lab/opt` wrote); `espijax export --variant 2 --format c --out ctl`",
    )
    opt.add_variant_option(ex, several=False, zero=True, note="required unless --from")
    add_from_option(ex)
    opt.add_param_options(ex)
    ex.add_argument("--rate", type=float, help=f"controller rate [Hz] (default {RATE:g}; with --from, the result's)")
    ex.add_argument(
        "--discretisation",
        choices=("tustin", "zoh"),
        help="the controller's discretisation: tustin (bilinear, no pre-warping; the default) or zoh (its "
        "zero-order-hold, step-invariant equivalent, as --noise-model sampled --discretisation zoh tunes it; "
        "with --from a sampled result, the result's)",
    )
    ex.add_argument(
        "--delay",
        type=opt.whole_samples,
        help="the loop's computational delay [whole samples] that the export's stability check (the spectral "
        "radius) is made with; the controller does not depend on it (default 0; with --from a sampled result, "
        "the result's)",
    )
    ex.add_argument(
        "--format",
        choices=("json", "c"),
        default="json",
        help="json: controller.json; c: also espi_controller.h and .c (C99) (default json)",
    )
    ex.add_argument(
        "--torque-limit",
        type=float,
        help="emit a saturating controller: u clamped to ±this [N m]. Clamping, not back-calculation: the "
        "controller's states (filters, observer, q_m) are driven by the measurements only, so they stay "
        "consistent under saturation and nothing winds up (default: not saturated)",
    )
    ex.add_argument(
        "--setpoint-rate",
        type=float,
        help="limit the set point's rate [rad/s]: q_d moves at most this/rate a sample, so a step becomes a "
        "ramp and does not pass the torque limit at once (default: not limited)",
    )
    ex.add_argument(
        "--out", metavar="DIR", help=f"{opt.OUT_HELP} (default: a new folder out/export, out/export-2, ...)"
    )
    ex.add_argument(
        "--noise-model",
        choices=("miso",),
        help="the export is always the implementation's loop, miso (the default and only choice)",
    )
    opt.add_noise_options(ex, sampled=True)
    opt.add_problem_options(ex)
    ex.set_defaults(func=run)


def run(args) -> int:
    apply_from(args, sampled=True)
    if args.variant is None:
        raise InputError("--variant is required (0..4), or --from RESULT")
    variant, plant, ref, weight, band, c, named, param_set = opt.one_controller(args)
    sensors = opt.sensor_options(args, sampled=True)
    rate = opt.ranged("rate", "--rate", RATE if args.rate is None else args.rate)
    limit = None if args.torque_limit is None else opt.ranged("torque_limit", "--torque-limit", args.torque_limit)
    ramp = None if args.setpoint_rate is None else opt.ranged("setpoint_rate", "--setpoint-rate", args.setpoint_rate)
    out = opt.out_folder(args, "export")  # made by the first write, after the work
    names = ["controller.json"] + (["espi_controller.h", "espi_controller.c"] if args.format == "c" else [])
    opt.not_an_input("--out", [out / n for n in names], args)
    step = None if ramp is None else ramp / rate
    discretisation = args.discretisation or "tustin"
    delay = opt.delay_samples(args)
    exported = export_controller(variant, c, plant, sensors, rate, limit, step, discretisation, delay)
    echo = problem_echo(plant, ref, weight, band, param_set, sensors, sampling=Sampling(rate, delay, discretisation))
    physical = {k: float(getattr(c, k)) for k in ("Kq", "Km", "Dq", "Deta", "m")}
    payload = versioned("export", echo, variant=variant, params=merged_params(named, physical), **exported.to_json())
    files = [out / "controller.json"]
    write_json(files[0], payload)
    if args.format == "c":
        files += [out / "espi_controller.h", out / "espi_controller.c"]
        write_file(files[1], c_header(exported))
        write_file(files[2], c_source(exported))
    if args.json:
        print_json(payload | {"files": [str(f) for f in files]})
        return 0
    meta = exported.metadata()
    lines = echo_lines(echo) + [
        f"ESπ{variant} controller at {fmt(rate)} Hz: {meta['states']} states, {meta['discretisation']}",
        f"    inputs y = ({', '.join(meta['inputs'])}); output {meta['output']}",
        f"    velocity filter {fmt(meta['velocity_filter_corner_rad_s'])} rad/s; "
        f"external torque {meta['external_torque']}"
        + (f"; jerk filter {fmt(meta['jerk_filter_corner_rad_s'])} rad/s" if variant == 0 else ""),
        f"    sampled closed loop on this plant, delay {delay} sample(s): spectral radius "
        f"{exported.spectral_radius:.9g} (< 1: stable)",
        *(
            []
            if limit is None
            else [f"    u clamped to ±{fmt(limit)} N m (the state updated as without the limit: nothing winds up)"]
        ),
        *([] if ramp is None else [f"    set point limited to {fmt(ramp)} rad/s ({fmt(ramp / rate)} rad a sample)"]),
        "files: " + ", ".join(str(f) for f in files),
    ]
    print("\n".join(lines))
    return 0
