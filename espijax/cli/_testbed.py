"""``espijax testbed``: the virtual testbed's noise or impact test, with the H1 estimate."""

from __future__ import annotations

from pathlib import Path

from ..model import merged_params
from ..testbed import RATE, TESTBED_SENSORS, run_experiment, summarise_experiment
from . import _options as opt
from ._render import print_json, testbed_lines, write_experiment


def add_parser(sub) -> None:
    tb = sub.add_parser("testbed", help="virtual testbed: sampled loop, noise or impact test, H1 estimate")
    tb.add_argument("--variant", required=True, help="0..4")
    tb.add_argument("--param", action="append", metavar="NAME=VALUE", help="as for evaluate")
    tb.add_argument("--params", choices=("thesis", "free"), default=None, help="parameter set (as for evaluate)")
    tb.add_argument("--signal", required=True, choices=("noise", "impact"), help="excitation")
    tb.add_argument("--seconds", type=float, help="simulated time [s] (default 32)")
    tb.add_argument("--rate", type=float, help="controller rate [Hz] (default 3000)")
    tb.add_argument("--psd", type=float, help="noise on q [W/Hz] (default 1e-9 noise test, 1e-14 impact test)")
    tb.add_argument("--impact-peak", type=float, default=10.0, help="impact torque peak [N m] (default 10)")
    tb.add_argument("--seed", type=int, default=0, help="seed of the noise (default 0)")
    tb.add_argument("--out", default="out/testbed", help="output folder (default out/testbed)")
    tb.add_argument("--observer-gain", type=float, help="momentum observer gain K_O [1/s] (default: torque sensor)")
    tb.add_argument("--derivative-corner", type=float, help="τ̇_ext filter corner [rad/s] (default 500, ESπ0 only)")
    tb.add_argument("--velocity-corner", type=float, help="q̇, θ̇ filter corner [rad/s] (default 500)")
    opt.add_problem_options(tb)
    tb.set_defaults(func=run)


def run(args) -> int:
    variant = opt.variant(args.variant)
    plant, ref, _weight, _band = opt.physics(args)
    c, named = opt.controller_from_args(variant, args.param or [], args.params, plant, ref)
    sensors = opt.sensor_options(args, TESTBED_SENSORS)
    rate = opt.positive("--rate", args.rate if args.rate is not None else RATE)
    seconds = opt.positive("--seconds", args.seconds if args.seconds is not None else 32.0)
    extra = {} if args.psd is None else {"psd": opt.positive("--psd", args.psd)}
    if args.signal == "impact":
        extra |= {"impact_peak": opt.positive("--impact-peak", args.impact_peak)}
    exp = run_experiment(variant, c, plant, sensors, args.signal, seconds, rate, seed=args.seed, **extra)
    summary = summarise_experiment(exp)
    summary |= {"variant": variant, "params": merged_params(named, {}), "rate_hz": rate, "seconds": seconds}
    summary["sensors"] = sensors._asdict()
    files = write_experiment(exp, summary, Path(args.out))
    if args.json:
        print_json(summary)
        return 0
    print("\n".join(testbed_lines(variant, args.signal, summary, files)))
    return 0
