"""``espijax evaluate``: the exact figures of one controller."""

from __future__ import annotations

from .._errors import InputError
from ..model import Variant
from ..proof import attach_proofs, exact_stands, proof_line
from ..response import evaluate
from ..tuning import certify_controller
from . import _options as opt
from . import _problem
from ._from import add_from_option, apply_from
from ._render import echo_lines, fmt, objective_label, print_json, print_table, problem_echo, versioned, write_json

UNITS = {"Kq": " N m/rad", "Km": " N m/rad", "Dq": " N m s/rad", "Deta": " N m s/rad", "m": " kg m²"}


def add_parser(sub) -> None:
    ev = sub.add_parser(
        "evaluate",
        help="exact figures of one controller",
        epilog="examples: `espijax evaluate --variant 2 --param X=2.72 --param m=0.39`; "
        "`espijax evaluate --from lab/opt --variant 2` (the optimum that `optimize --out lab/opt` wrote); "
        "`espijax evaluate --problem experiments/problems/pid_joint.toml --param kp=150,ki=4,kd=25,tf=0.003`",
    )
    opt.add_variant_option(ev, several=False, zero=True, note="required unless --problem or --from")
    ev.add_argument(
        "--problem",
        metavar="FILE",
        help="a design problem file (TOML) in place of the thesis problem: --param gives its parameters by name "
        "(default: none, the thesis problem)",
    )
    opt.add_param_options(ev)
    ev.add_argument("--out", metavar="DIR", help=f"{opt.OUT_HELP}: the JSON as DIR/{opt.RESULT_FILE} (default: none)")
    add_from_option(ev)
    opt.add_problem_options(ev)
    opt.add_noise_options(ev)
    ev.set_defaults(func=run)


def run(args) -> int:
    if args.problem is not None:
        if args.source is not None:
            raise InputError("give --problem or --from, not both")
        return _problem.run_evaluate(args)
    apply_from(args)
    if args.variant is None:
        raise InputError("--variant is required (0..4), or --problem FILE, or --from RESULT")
    variant, plant, ref, weight, band, c, named, param_set = opt.one_controller(args)
    sensors = opt.noise_model_sensors(args)
    out = opt.result_path(args)
    sampling = opt.noise_model_sampling(args, sensors, [variant])
    ev = evaluate(variant, c, plant, ref, weight, band, named=named)
    miso = None
    if sensors is not None:
        ct = certify_controller(variant, c, plant, ref, weight, band, sensors, sampling=sampling)
        miso = {
            "hinf": ct.hinf,
            "peak_frequency": ct.peak_frequency,
            "impedance_margin_db": ct.margin_db,
            "stable": ct.stable,
            "certified": ct.certified,
            "sensors": sensors._asdict(),
        }
        if sampling is not None:
            miso["sampling"] = sampling._asdict()
    block = "sampled" if sampling is not None else "miso"
    echo = problem_echo(plant, ref, weight, band, param_set, sensors, None, sampling)
    payload = versioned("evaluate", echo, **ev.to_json(), **({} if miso is None else {block: miso}))
    proofs = [proof for _, proof in attach_proofs(payload)]
    # one verdict: where float64 cannot compute a figure or the proof contradicts it, the exact result stands
    payload.update(exact_stands("evaluate", payload, proofs[0]))
    if out is not None:
        write_json(out, payload)
    if args.json:
        print_json(payload)
        return 0
    rows = [("problem", echo_lines(echo)[0].removeprefix("problem: ")), ("variant", Variant(variant).label)]
    # parameters in full precision (shortest round-trip repr): the printed values give the same point back
    rows += [("m/M" if k == "m" else k, repr(val)) for k, val in named.items()]
    # Km is listed once; the physical m [kg m²] stays beside the thesis's m/M
    rows += [
        (k, f"{val!r}{UNITS[k]}") for k, val in ev.physical.items() if val is not None and k not in named.keys() - {"m"}
    ]
    rows += _figure_rows(payload, band)
    name = "MISO" if sampling is None else "sampled"
    if miso is not None:
        rows += [
            (f"{name} " + objective_label(sensors), fmt(miso["hinf"])),
            (f"{name} peak frequency", fmt(miso["peak_frequency"], " rad/s")),
            (f"{name} band excess, grid (≤ 0 inside)", fmt(miso["impedance_margin_db"], " dB")),
            (f"{name} stable", fmt(miso["stable"])),
        ]
    rows += [
        ("proof" if i == 0 else f"{name} proof", proof_line(p).removeprefix("proof (exact): "))
        for i, p in enumerate(proofs)
    ]
    print_table(rows)
    return 0


#: how a figure float64 cannot compute at this point is shown
UNRESOLVED = "not computable in float64"


def _figure_rows(payload: dict, band: float) -> list[tuple[str, str]]:
    """The float figures of an evaluated point (after `exact_stands`), the verdicts, and the float64 note."""
    f64 = payload["float64"]
    gone = set(f64["unresolved"])
    show = lambda key, unit="": UNRESOLVED if key in gone else fmt(payload[key], unit)  # noqa: E731
    exact = "" if f64["resolved"] else " (exact proof)"
    rows = [
        ("‖[w_N N, D]‖∞", show("hinf")),
        ("peak frequency", show("peak_frequency", " rad/s")),
        ("band excess, grid (≤ 0 inside)", show("impedance_margin_db", " dB")),
        (
            "band excess, exact (≤ 0 inside)",
            show("impedance_margin_continuous_db", " dB")
            if "impedance_margin_continuous_db" in gone
            else f"{show('impedance_margin_continuous_db', ' dB')} at {show('impedance_margin_frequency', ' rad/s')}",
        ),
        (f"feasible (±{band:g} dB)", fmt(payload["feasible"]) + exact),
        ("stable", fmt(payload["stable"]) + exact),
        ("max pole real part", show("max_pole_real", " 1/s")),
        ("min pole damping", show("min_pole_damping")),
    ]
    for label, key in (("M_S", "ms"), ("M_T", "mt")):
        gone_here = f"{key}_db" in gone
        rows.append(
            (label, UNRESOLVED if gone_here else f"{show(key + '_db', ' dB')} at {show(key + '_frequency', ' rad/s')}")
        )
    if not f64["resolved"]:
        rows.append(("float64", f"cannot resolve this point: {f64['reason']}; the exact proof's verdicts stand"))
    return rows
