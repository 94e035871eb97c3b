"""``espijax optimize``: certified multi-start optimisation, nominal or robust over a plant set."""

from __future__ import annotations

import math
import sys

from .._errors import InputError
from .._limits import check_plants
from .._robust import (
    load_plant_set,
    parse_plant_range,
    plant_grid,
    plant_rows,
    price_of_robustness,
    robustness_price,
)
from ..identification import read_plant_file, sigma_box
from ..model import TABLE_4_1, Plant, Reference, Variant, Weight, from_thesis, thesis_vector
from ..proof import attach_proofs
from ..response import evaluate, prefetch_evaluate
from ..tuning import OptimizeConfig, VariantResult, check_memory, optimize
from . import _options as opt
from . import _problem
from ._render import (
    echo_lines,
    objective_label,
    print_json,
    problem_echo,
    progress_printer,
    proof_lines,
    result_lines,
    robust_lines,
    versioned,
    write_json,
)


def add_parser(sub) -> None:
    op = sub.add_parser(
        "optimize",
        help="certified multi-start optimisation (Table 4.1, or a design problem file)",
        epilog="examples: `espijax optimize --variant all --out lab/opt` (writes lab/opt/result.json, which "
        "`--from lab/opt` of evaluate, export, testbed and verify reads); "
        "`espijax optimize --problem experiments/problems/pid_joint.toml`",
    )
    opt.add_variant_option(op, several=True, zero=False, note="required unless --problem")
    op.add_argument(
        "--problem",
        metavar="FILE",
        help="a design problem file (TOML: plant, controller blocks, parameters, goals; see the README) "
        "in place of the thesis problem (default: none, the thesis problem)",
    )
    op.add_argument("--starts", type=int, help="random starts per variant (default 64; with --problem, its [tune])")
    op.add_argument("--seed", type=int, help="seed of the random starts (default 0; with --problem, its [tune])")
    op.add_argument(
        "--optimizer",
        choices=("adam", "lbfgs"),
        default="adam",
        help="optax optimiser of the surrogate stage (default adam)",
    )
    op.add_argument(
        "--params",
        choices=("thesis", "free"),
        help="thesis: tune X or Km and m/M (the rest by the thesis's rules); free: tune Kq, Km, Dq, Deta, m (default "
        "thesis)",
    )
    op.add_argument("--out", metavar="DIR", help=f"{opt.OUT_HELP}: the JSON as DIR/{opt.RESULT_FILE} (default: none)")
    op.add_argument(
        "--plant-set",
        metavar="FILE",
        help="robust tuning over the plant set in this TOML file (a [grid] or samples) (default: none, nominal)",
    )
    op.add_argument(
        "--robust-sigma",
        type=float,
        metavar="SIGMA",
        help="with --plant-file: robust tuning over the corners of the ±SIGMA·stderr box of the fitted parameters "
        "(default: none, nominal)",
    )
    op.add_argument(
        "--plant-range",
        action="append",
        metavar="NAME=LO:HI[:COUNT]",
        help="robust tuning over a grid of M, B or K (repeatable; COUNT default 3) (default: none, nominal)",
    )
    opt.add_problem_options(op)
    opt.add_noise_options(op)
    opt.add_progress_option(op)
    op.set_defaults(func=run)


def plant_set(args, nominal: Plant) -> Plant | None:
    """The plant set of ``--plant-set FILE``, ``--plant-range ...`` or ``--robust-sigma`` (None: nominal tuning)."""
    given = [f for f, v in (("--plant-set", args.plant_set), ("--plant-range", args.plant_range)) if v]
    if args.robust_sigma is not None:
        given.append("--robust-sigma")
    if len(given) > 1:
        raise InputError(f"give one of --plant-set, --plant-range and --robust-sigma, not {' and '.join(given)}")
    if args.robust_sigma is not None:
        if args.plant_file is None:
            raise InputError("--robust-sigma needs --plant-file (the standard errors of an identified plant)")
        plant, stderr = read_plant_file(args.plant_file)
        sigma = opt.ranged("robust_sigma", "--robust-sigma", args.robust_sigma)
        return plant_grid(nominal, sigma_box(plant, stderr, sigma))
    if args.plant_set:
        plants = load_plant_set(args.plant_set, nominal)
        if len(plants.K) < 2:
            raise InputError(f"--plant-set {args.plant_set}: one plant is the nominal problem; give at least two")
        return plants
    if args.plant_range:
        ranges = [parse_plant_range(t) for t in args.plant_range]
        names = [name for name, _ in ranges]
        if len(set(names)) < len(names):
            raise InputError(f"--plant-range: {next(n for n in names if names.count(n) > 1)} given twice")
        plants = plant_grid(nominal, dict(ranges))
    else:
        return None
    if len(plants.K) < 2:
        raise InputError(
            "--plant-range: a plant set of one plant is the nominal problem; give LO:HI[:COUNT] or two values"
        )
    return plants


def run(args) -> int:
    if args.problem is not None:
        return _problem.run_optimize(args)
    if args.variant is None:
        raise InputError("--variant is required (1, 2, 3, 4 or all), or --problem FILE")
    args.starts = 64 if args.starts is None else args.starts
    args.seed = 0 if args.seed is None else args.seed
    args.params = "thesis" if args.params is None else args.params
    free = args.params == "free"
    variants = opt.optimize_variants(args.variant)
    plant, ref, weight, band = opt.physics(args)
    if args.starts < 1:
        raise InputError("--starts must be at least 1")
    seed = opt.seed(args.seed)
    cfg = OptimizeConfig(optimizer=args.optimizer, free=free)
    sensors = opt.noise_model_sensors(args)
    sampling = opt.noise_model_sampling(args, sensors, variants)
    plants = plant_set(args, plant)
    if plants is not None:  # every plant in the ranges of one plant (a ±σ box past M = 0 included)
        flag = "--plant-set" if args.plant_set else "--plant-range" if args.plant_range else "--robust-sigma"
        check_plants(plant_rows(plants), flag)
    try:
        check_memory(len(variants), args.starts, 1 if plants is None else len(plants.K))
    except InputError as e:
        raise InputError(f"--starts {args.starts}: {e}") from None
    out = opt.result_path(args)
    progress = progress_printer(opt.progress_enabled(args, quiet=args.json))
    common = dict(starts=args.starts, seed=seed, config=cfg, ref=ref, weight=weight, band=band, sensors=sensors)
    echo = problem_echo(plant, ref, weight, band, args.params, sensors, plants, sampling)
    if plants is not None:
        return _robust(args, out, echo, variants, plant, plants, progress, common, sampling)
    then = (prefetch_evaluate,) if sensors is None else ()  # the evaluations below
    results = optimize(variants, plant=plant, progress=progress, prefetch=then, sampling=sampling, **common)
    # the SISO figures (Table 4.1, M_S, M_T) describe the thesis model only
    default_problem = (plant, ref, weight, band) == (Plant(), Reference(), Weight(), 6.0) and not free
    default_problem = default_problem and sensors is None
    for r in results:
        if r.best is not None and sensors is None:
            r.evaluation = evaluate(r.variant, r.best.controller, plant, ref, weight, band, named=r.best.named)
        if default_problem and r.variant in TABLE_4_1:
            named = TABLE_4_1[r.variant]
            r.thesis = evaluate(r.variant, from_thesis(r.variant, thesis_vector(r.variant, named)), named=named)
    variants_json = [r.to_json() for r in results]
    for r, d in zip(results, variants_json, strict=True):
        d["noise_model"] = args.noise_model
        if sensors is not None:
            d["sensors"] = sensors._asdict()
        if sampling is not None:
            d["sampling"] = sampling._asdict()
        if r.thesis is not None:
            d["table_4_1"] = r.thesis.to_json()
    payload = versioned("optimize", echo, variants=variants_json)
    label = objective_label(sensors, sampling)
    _emit(
        args,
        out,
        payload,
        lambda: echo_lines(echo) + [ln for r in results for ln in result_lines(r, band, default_problem, label)],
    )
    return _infeasible(results, band, robust=False)


def _emit(args, out, payload: dict, text) -> None:
    """Prove every point of ``payload`` (its proof blocks), write ``--out``, print JSON or ``text()`` and the proofs."""
    proofs = attach_proofs(payload)
    if out is not None:
        write_json(out, payload)
    if args.json:
        print_json(payload)
    else:
        print("\n".join(text() + proof_lines(proofs)))


def _robust(args, out, echo, variants, plant, plants, progress, common, sampling=None) -> int:
    """Robust and nominal optimum per variant, and both on every plant (the price of robustness); under
    the sampled model every plant's loop is its own hold equivalent."""
    robust = optimize(variants, plant=plant, plants=plants, progress=progress, sampling=sampling, **common)
    nominal = optimize(variants, plant=plant, progress=progress, sampling=sampling, **common)
    ref, weight, band, sensors = common["ref"], common["weight"], common["band"], common["sensors"]
    payload = versioned("optimize", echo, plants=plant_rows(plants), variants=[])
    tables = []
    for r, n in zip(robust, nominal, strict=True):
        table = price_of_robustness(r.variant, r.best, n.best, plants, ref, weight, band, sensors, sampling)
        price = None
        if r.best is not None and n.best is not None:
            price = robustness_price(r.variant, r.best, n.best, plant, table, ref, weight, band, sensors, sampling)
        tables.append((table, price))
        payload["variants"].append(
            {
                "variant": r.variant,
                "robust": r.to_json(),
                "nominal": n.to_json(),
                "per_plant": table,
                "price_of_robustness": price,
            }
        )
    label = objective_label(sensors, sampling)
    _emit(args, out, payload, lambda: echo_lines(echo) + robust_lines(plant, robust, nominal, tables, band, label))
    return _infeasible(robust, band, robust=True)


def _infeasible(results: list[VariantResult], band: float, robust: bool) -> int:
    """Exit code 1 with one line on stderr if a variant has no certified point, else 0."""
    failed = [r for r in results if r.best is None]
    if not failed:
        return 0
    labels = ", ".join(Variant(r.variant).label for r in failed)
    if any(not math.isfinite(r.least_infeasible.margin_db) for r in failed if r.least_infeasible is not None):
        print(
            f"espijax: numerical failure: {labels}: the closed loop cannot be evaluated in float64 at any start "
            "(coefficients overflow); check the plant, reference and weight",
            file=sys.stderr,
        )
        return 1
    if robust:
        msg = f"no robust controller of {labels} meets the ±{band:g} dB band on every plant"
    else:
        li = min((r.least_infeasible for r in failed), key=lambda o: o.margin_db)
        msg = (
            f"no start of {labels} reached the ±{band:g} dB band "
            f"(least infeasible: grid margin {li.margin_db:+.4g} dB, ≤ 0 would be inside)"
        )
    print(f"espijax: infeasible: {msg}", file=sys.stderr)
    return 1
