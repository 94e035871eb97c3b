"""``espijax sensitivity``: elasticities of a certified optimum to the problem's data, in one command.

The optimum of ESπ``--variant`` (thesis parameter set, nominal SISO problem) is found and certified as
`espijax optimize` finds it, then differentiated (`espijax.optimum_sensitivity`: the KKT system, the
envelope term where the objective peaks at a finite frequency). ``--check`` re-optimises the problem
at p·e^(±1e-3) for every p (`espijax.reoptimise`: the exact polish from the optimum, certified and
its local check verified) and prints the central differences beside.
With ``--problem FILE`` the elasticities of a design problem's optimum to the file's numbers named by
``--of`` (`espijax.design_sensitivity`: the KKT system of the epigraph form where it applies, else exact
re-optimisation by central differences; ``--check`` prints the re-optimisation beside the KKT values):
the plant's, the goals', the parameters' fixed values and bounds, and the blocks' constants (an ``espi``
block's ``model = [M, B, K]``, ``Kv``, filter corners and observer gain: ``controller.0.model.0``).
"""

from __future__ import annotations

import math
import sys

from .._errors import InputError
from ..model import THESIS_NAMES, Reference
from ..tuning import SENSITIVITY_PARAMS, optimize, optimum_sensitivity, reoptimise
from . import _options as opt
from . import _problem as _design
from ._render import echo_lines, print_json, print_table, problem_echo, versioned

#: the relative step of ``--check``'s central differences (in log p)
CHECK_STEP = 1e-3


def add_parser(sub) -> None:
    se = sub.add_parser(
        "sensitivity",
        help="elasticities of the certified optimum to the problem's data",
        epilog="examples: `espijax sensitivity --variant 2 --check`; `espijax sensitivity --problem "
        "experiments/problems/pid_joint.toml --of plant.K,goal.impedance_band.upper`",
    )
    opt.add_variant_option(se, several=False, zero=False, note="required unless --problem")
    se.add_argument(
        "--problem",
        metavar="FILE",
        help="a design problem file: its optimum's elasticities to the file's numbers named by --of, by the KKT "
        "system of the epigraph form where it applies, else by exact re-optimisation (the polish from the optimum, "
        "certified) at p·e^(±1e-3) (default: the thesis problem of the other flags)",
    )
    se.add_argument(
        "--of",
        metavar="PATH[,PATH...]",
        help="with --problem: the data, as dotted paths of the file (plant.K, goal.impedance_band.upper, "
        "goal.noise_disturbance.weights.0.num.0, params.NAME.fixed; a block's constants: an espi block's model "
        "controller.0.model.0 (its M; .1 B, .2 K), controller.0.Kv of the 3-DoF law, its filter corners; a goal "
        "by its name, a list item by its index); refused: a block's structure (variant, order), a start box, "
        "[tune]; required with --problem",
    )
    se.add_argument(
        "--param",
        action="append",
        metavar="NAME=VALUE[,...]",
        help="with --problem: the certified point to differentiate at (default: tune it, as optimize does)",
    )
    se.add_argument(
        "--starts", type=int, help="random starts of the optimisation (default 64; with --problem, its [tune])"
    )
    se.add_argument("--seed", type=int, help="seed of the random starts (default 0; with --problem, its [tune])")
    se.add_argument(
        "--check",
        action="store_true",
        help="compare with exact re-optimisation at p·e^(±1e-3) by central differences (each re-optimum "
        "the exact polish from the optimum, certified and its local check verified; otherwise it says why)",
    )
    opt.add_problem_options(se)
    se.set_defaults(func=run)


def _problem(args):
    """The problem of the flags, refused (naming the flag) where the sensitivity has no parameter for it."""
    if args.variant is None:
        raise InputError("--variant is required (1, 2, 3 or 4), or --problem FILE")
    for flag, key in (("--of", "of"), ("--param", "param")):
        if getattr(args, key) is not None:
            raise InputError(f"{flag} applies with --problem only")
    v = opt.variant(args.variant)
    if v == 0:
        raise InputError("--variant 0: ESπ0 has no parameter to differentiate (choose 1, 2, 3 or 4)")
    plant, ref, weight, band = opt.physics(args)
    if any(getattr(plant, k) for k in ("dK", "dtheta", "dq")):
        raise InputError("--plant: the sensitivity is taken in M, B, K only; the dampers dK, dtheta, dq must be 0")
    if ref.zeta != Reference().zeta:
        raise InputError(f"--reference: the sensitivity is taken in Kv only; zeta must be {Reference().zeta:g}")
    if args.starts is not None and args.starts < 1:
        raise InputError("--starts must be at least 1")
    return v, plant, ref, weight, band


def run(args) -> int:
    if args.problem is not None:
        return _design.run_sensitivity(args)
    v, plant, ref, weight, band = _problem(args)
    seed = opt.seed(0 if args.seed is None else args.seed)
    args.starts = 64 if args.starts is None else args.starts
    base = {"M": plant.M, "B": plant.B, "K": plant.K, "Kv": ref.Kv, "band": band, "KN": weight.KN, "wc": weight.wc}
    r = optimize([v], starts=args.starts, seed=seed, plant=plant, ref=ref, weight=weight, band=band)[0]
    if r.best is None:
        print(f"espijax: infeasible: no start of ESπ{v} reached the ±{band:g} dB band", file=sys.stderr)
        return 1
    try:
        s = optimum_sensitivity(v, r.best.z, base)
    except InputError as e:  # the optimum is not smooth there (tied peaks): a failed result, not bad input
        print(f"espijax: not differentiable: {e}", file=sys.stderr)
        return 1
    names = THESIS_NAMES[v]
    implicit = {
        p: {"hinf": float(s["dlogJ"][i]), **{n: float(s["dz"][j][i]) for j, n in enumerate(names)}}
        for i, p in enumerate(SENSITIVITY_PARAMS)
    }
    check = _check(v, r.best.z, base, names) if args.check else None
    echo = problem_echo(plant, ref, weight, band, "thesis")
    payload = versioned(
        "sensitivity",
        echo,
        variant=v,
        optimum={"params": dict(r.best.named), "hinf": r.best.hinf},
        peak_frequency=s["peak_frequency"],
        active_frequencies=[float(w) for w in s["active_frequencies"]],
        multipliers=[float(x) for x in s["lambda"]],
        elasticities=implicit,
        check=check,
    )
    if args.json:
        print_json(payload)
        return 0
    print(echo_lines(echo)[0])
    peak = "∞" if math.isinf(s["peak_frequency"]) else f"{s['peak_frequency']:.6g} rad/s"
    print(
        f"ESπ{v} optimum ‖·‖∞ = {r.best.hinf:.7g} (peak at {peak}), active grid constraints at "
        f"{', '.join(f'{w:g}' for w in s['active_frequencies']) or 'none'} rad/s; "
        "elasticities (∂ log y/∂ log p)" + (", beside them re-optimisation at p·e^(±1e-3)" if check else "")
    )
    print_table([(p, _row(implicit[p], None if check is None else check[p], names)) for p in SENSITIVITY_PARAMS])
    if check is not None and all(check[p]["hinf"] is not None for p in SENSITIVITY_PARAMS):
        worst = max(SENSITIVITY_PARAMS, key=lambda p: abs(implicit[p]["hinf"] - check[p]["hinf"]))
        print(
            f"largest difference in the elasticity of ‖·‖∞*: {abs(implicit[worst]['hinf'] - check[worst]['hinf']):.2g} "
            f"({worst}); each re-optimum is certified and its local check verified, so a large one means the "
            "optimum is not smooth in that parameter (or moved to another local optimum)"
        )
    return 0


def _row(imp: dict, fd: dict | None, names) -> str:
    cells = "  ".join(f"{k} {imp[k]:+.4f}" for k in ("hinf", *names))
    if fd is None:
        return cells
    if fd.get("hinf") is None:
        return cells + f"   | re-optimisation: {fd['error']}"
    return cells + "   | " + "  ".join(f"{k} {fd[k]:+.4f}" for k in ("hinf", *names))


def _check(v: int, z, base: dict, names) -> dict:
    """Central differences of exact re-optimisation (`reoptimise`: certified, locally verified) for every p;
    where either end is not a verified re-optimum, no difference and the reason."""
    h = CHECK_STEP
    changes = [{p: base[p] * math.exp(sign * h)} for p in SENSITIVITY_PARAMS for sign in (1, -1)]
    res = reoptimise(v, z, changes, base)
    out = {}
    for i, p in enumerate(SENSITIVITY_PARAMS):
        plus, minus = res[2 * i], res[2 * i + 1]
        bad = next((r for r in (plus, minus) if not r.verified), None)
        if bad is not None:
            end = f"{p}·e^({'+' if bad is plus else '-'}{h:g})"
            out[p] = {"hinf": None, "error": f"the re-optimum at {end}: {bad.reason}"}
            continue
        out[p] = {"hinf": (math.log(plus.hinf) - math.log(minus.hinf)) / (2 * h)}
        out[p].update({n: float((plus.z[j] - minus.z[j]) / (2 * h)) for j, n in enumerate(names)})
    return out
