"""``espijax testbed``: the virtual testbed's noise or impact test, with the H1 estimate."""

from __future__ import annotations

import csv
import io

from .._errors import InputError
from .._plot import rational_phase_deg
from ..model import Sampling, merged_params, transfer_functions
from ..testbed import (
    PLANT_TEST_EXCITATIONS,
    PLANT_TEST_PD,
    PLANT_TEST_SENSOR_PSD,
    PLANT_TEST_TORQUE,
    RATE,
    SATURATION,
    Quantisation,
    check_samples,
    multisine_periods,
    plant_test,
    run_experiment,
    summarise_experiment,
)
from . import _options as opt
from ._from import add_from_option, apply_from, is_plant_file
from ._render import (
    echo_lines,
    print_json,
    problem_echo,
    progress_printer,
    testbed_lines,
    versioned,
    write_experiment,
    write_file,
)


def add_parser(sub) -> None:
    tb = sub.add_parser(
        "testbed",
        help="virtual testbed: sampled loop, noise or impact test, H1 estimate",
        description="The sampled closed loop (or the plant alone) simulated; H1 is the frequency-response estimate "
        "cross-spectrum / auto-spectrum (2.23), γ² its coherence (2.24).",
        epilog="examples: `espijax testbed --from lab/opt --signal noise --out lab/check` (the optimum that "
        "`optimize --out lab/opt` wrote, on its plant); "
        "`espijax testbed --variant 2 --signal noise --seconds 4 --out tb`",
    )
    opt.add_variant_option(tb, several=False, zero=True, note="required unless --from; not for --signal plant")
    add_from_option(tb)
    opt.add_param_options(tb)
    tb.add_argument(
        "--signal",
        required=True,
        choices=("noise", "impact", "plant"),
        help="noise on q or impacts at the link (closed loop), or plant: a torque excitation of the plant alone "
        "(a weak PD holds it) for identification, written as time_s,u,q,theta",
    )
    tb.add_argument(
        "--excitation",
        choices=PLANT_TEST_EXCITATIONS,
        help="--signal plant: multisine (the default: a random-phase multisine repeated over the record, periods "
        "of at most 5 s, at least 6, from its periodic steady state: leakage-free) or noise (white torque noise)",
    )
    tb.add_argument("--seconds", type=float, help="simulated time [s] (default 32; 30 for --signal plant)")
    tb.add_argument("--rate", type=float, help="controller rate [Hz] (default 3000)")
    tb.add_argument("--psd", type=float, help="noise on q [W/Hz] (default 1e-9 noise test, 1e-14 impact test)")
    tb.add_argument("--impact-peak", type=float, default=10.0, help="impact torque peak [N m] (default 10)")
    tb.add_argument(
        "--torque-limit",
        type=float,
        help="motor torque limit [N m]: u is saturated at ±this; the report gives the time the command "
        "spent past it (default 100)",
    )
    tb.add_argument(
        "--delay",
        type=opt.whole_samples,
        help="computational delay [whole samples]: u_k is applied d samples late (default 0)",
    )
    tb.add_argument(
        "--discretisation",
        choices=("tustin", "zoh"),
        help="the controller's discretisation: tustin (the default) or zoh (its zero-order-hold equivalent)",
    )
    tb.add_argument(
        "--encoder-counts",
        type=int,
        help="encoder resolution of q and θ [counts per link-side revolution]: the sensors round to the "
        "nearest count; the report compares u's quantisation share with the white-noise model "
        "(variance Δ²/12 a sample) (default: exact sensors)",
    )
    tb.add_argument(
        "--torque-resolution",
        type=float,
        help="torque sensor resolution [N m] (τ_meas rounded to it; read only without an observer) (default: exact)",
    )
    tb.add_argument("--seed", type=int, default=0, help="seed of the noise (default 0)")
    tb.add_argument(
        "--out", metavar="DIR", help=f"{opt.OUT_HELP} (default: a new folder out/testbed, out/testbed-2, ...)"
    )
    opt.add_noise_options(tb, sampled=True)
    opt.add_problem_options(tb)
    opt.add_format_option(tb)
    opt.add_progress_option(tb)
    tb.set_defaults(func=run)


def run(args) -> int:
    if args.signal == "plant":
        return _plant_test(args)
    apply_from(args, sampled=True)
    if args.variant is None:
        raise InputError("--variant is required for the noise and impact tests, or --from RESULT")
    variant, plant, ref, weight, band, c, named, param_set = opt.one_controller(args)
    sensors = opt.sensor_options(args, sampled=True)
    rate = opt.ranged("rate", "--rate", args.rate if args.rate is not None else RATE)
    seconds = opt.ranged("seconds", "--seconds", args.seconds if args.seconds is not None else 32.0)
    extra = {} if args.psd is None else {"psd": opt.ranged("psd", "--psd", args.psd)}
    if args.signal == "impact":
        extra |= {"impact_peak": opt.ranged("impact_peak", "--impact-peak", args.impact_peak)}
    extra |= _loop_options(args)
    seed = opt.seed(args.seed)
    check_samples(seconds, rate, ("--seconds", "--rate"))
    out = opt.out_folder(args, "testbed")
    say = progress_printer(opt.progress_enabled(args, quiet=args.json)) or (lambda _msg: None)
    say(f"{args.signal} test: {seconds * rate:.0f} samples at {rate:g} Hz")
    exp = run_experiment(variant, c, plant, sensors, args.signal, seconds, rate, seed=seed, **extra)
    say("H1 estimate done; writing files")
    summary = summarise_experiment(exp)
    summary |= {"variant": variant, "params": merged_params(named, {}), "rate_hz": rate, "seconds": seconds}
    summary["sensor_resolution"] = {
        "encoder_counts": args.encoder_counts,
        "torque_resolution_nm": extra["quantisation"].torque_resolution,
    }
    summary["sensors"] = sensors._asdict()
    summary["discretisation"] = extra["discretisation"]
    sampling = Sampling(rate, extra["delay"], extra["discretisation"])  # the loop the testbed ran
    echo = problem_echo(plant, ref, weight, band, param_set, sensors, sampling=sampling)
    payload = versioned("testbed", echo, **summary, out=str(out))
    siso = transfer_functions(variant, c, plant)["N" if args.signal == "noise" else "D"]  # the figure's phase branch
    siso_phase = rational_phase_deg(*siso.coefficients(), exp.estimate.omega[1:])
    files = write_experiment(exp, payload, out, args.format, siso_phase)
    if args.json:
        print_json(payload | {"files": [str(f) for f in files]})
        return 0
    print("\n".join(echo_lines(echo) + testbed_lines(variant, args.signal, summary, files)))
    return 0


def _loop_options(args) -> dict:
    """``--torque-limit``, ``--delay``, ``--encoder-counts``, ``--torque-resolution``, each range-checked."""
    limit = SATURATION if args.torque_limit is None else opt.ranged("torque_limit", "--torque-limit", args.torque_limit)
    delay = opt.delay_samples(args)
    counts = (
        None if args.encoder_counts is None else opt.ranged("encoder_counts", "--encoder-counts", args.encoder_counts)
    )
    res = args.torque_resolution
    res = None if res is None else opt.ranged("torque_resolution", "--torque-resolution", res)
    counts = None if counts is None else int(counts)
    quantisation = Quantisation(counts, counts, res)
    return {
        "torque_limit": limit,
        "delay": delay,
        "quantisation": quantisation,
        "discretisation": args.discretisation or "tustin",
    }


def _plant_test(args) -> int:
    """``--signal plant``: the open-loop plant test, written as a time-series CSV for `espijax identify`."""
    if args.variant is not None or args.param:
        raise InputError("--signal plant runs the plant without the controller: drop --variant and --param")
    for flag in ("torque_limit", "delay", "encoder_counts", "torque_resolution", "discretisation"):
        if getattr(args, flag) is not None:
            raise InputError(f"--{flag.replace('_', '-')} is a setting of the closed loop: not for --signal plant")
    if args.source is not None and not is_plant_file(args.source):
        raise InputError("--signal plant runs the plant without the controller: --from takes a plant.json here")
    apply_from(args, sampled=True)
    excitation = args.excitation or PLANT_TEST_EXCITATIONS[0]
    plant, ref, weight, band = opt.physics(args)
    rate = opt.ranged("rate", "--rate", args.rate if args.rate is not None else RATE)
    seconds = opt.ranged("seconds", "--seconds", args.seconds if args.seconds is not None else 30.0)
    seed = opt.seed(args.seed)
    check_samples(seconds, rate, ("--seconds", "--rate"))
    psd = PLANT_TEST_SENSOR_PSD if args.psd is None else opt.ranged("psd", "--psd", args.psd)
    out = opt.out_folder(args, "testbed")
    test = plant_test(plant, seconds, rate, sensor_psd=psd, seed=seed, excitation=excitation)
    fh = io.StringIO(newline="")
    w = csv.writer(fh)
    w.writerow(["time_s", "u", "q", "theta"])
    w.writerows([repr(float(v)) for v in row] for row in zip(test.time, test.u, test.q, test.theta, strict=True))
    path = write_file(out / "plant_test.csv", fh.getvalue())  # atomically; the folder made here
    echo = problem_echo(plant, ref, weight, band, None)
    summary = {
        "signal": "plant",
        "rate_hz": rate,
        "seconds": seconds,
        "samples": int(test.time.size),
        "excitation": excitation,
        "periods": multisine_periods(int(round(seconds * rate)), rate)[1] if excitation == "multisine" else None,
        "torque_std_nm": PLANT_TEST_TORQUE,
        "sensor_psd": psd,
        "pd": {"kp": test.pd[0], "kd": test.pd[1], "omega0_rad_s": PLANT_TEST_PD[0], "zeta": PLANT_TEST_PD[1]},
        "files": [str(path)],
    }
    if args.json:
        print_json(versioned("testbed", echo, **summary))
        return 0
    print(
        "\n".join(
            echo_lines(echo)
            + [
                f"plant test: {seconds:g} s at {rate:g} Hz, torque {_excitation(excitation, seconds, rate)} "
                f"{PLANT_TEST_TORQUE:g} N m (std), "
                f"weak PD on θ (K_p {test.pd[0]:.3g}, K_d {test.pd[1]:.3g}), sensor noise {psd:g} W/Hz",
                f"files: {path}  (espijax identify {path})",
            ]
        )
    )
    return 0


def _excitation(excitation: str, seconds: float, rate: float) -> str:
    """The plant test's excitation in words: "noise", or "multisine (6 periods of 5 s)"."""
    if excitation == "noise":
        return "noise"
    period, periods = multisine_periods(int(round(seconds * rate)), rate)
    return f"multisine ({periods} periods of {period / rate:g} s)"
