"""``--problem FILE``: a general design problem (`espijax.design`) through optimize, evaluate and verify.

The result document echoes the problem file's tables, so `verify` rebuilds the problem from the
document alone and proves the printed point again in exact arithmetic.
"""

from __future__ import annotations

import math
import sys

from .._errors import InputError
from .._limits import CONTROLLER_MAGNITUDE, check_range
from ..design import (
    SENSITIVITY_STEP,
    Band,
    ComplementaryPeak,
    DesignProblem,
    GainMargin,
    PhaseMargin,
    SensitivityPeak,
    certify_design,
    data_path,
    design_sensitivity,
    problem_from_dict,
    read_problem,
    tune,
    tune_options,
)
from ..proof import prove_design
from . import _options as opt
from ._render import print_json, versioned, write_json

#: the flags of the thesis problem that a problem file states itself
ESPI_FLAGS = {
    "variant": "--variant",
    "plant": "--plant",
    "plant_file": "--plant-file",
    "reference": "--reference",
    "weight": "--weight",
    "params": "--params",
    "plant_set": "--plant-set",
    "robust_sigma": "--robust-sigma",
    "plant_range": "--plant-range",
    "observer_gain": "--observer-gain",
    "derivative_corner": "--derivative-corner",
    "velocity_corner": "--velocity-corner",
    "rate": "--rate",
    "delay": "--delay",
    "discretisation": "--discretisation",
}


def refuse_espi_flags(args) -> None:
    """`InputError` naming a thesis-problem flag given beside ``--problem``."""
    defaults = {"band": None, "noise_model": None, "optimizer": "adam"}
    given = [flag for key, flag in ESPI_FLAGS.items() if getattr(args, key, None) not in (None, [])]
    given += [f"--{k.replace('_', '-')}" for k, v in defaults.items() if getattr(args, k, v) != v]
    if given:
        raise InputError(
            f"--problem: {given[0]} does not apply: the problem file states the plant, controller and goals"
        )


def _proof_json(proof) -> dict:
    goals = [
        {"name": g.name, "met": g.met, "provable": g.provable, "detail": g.detail}
        | ({} if g.enclosure is None else {"enclosure": list(g.enclosure)})
        for g in proof.goals
    ]
    return {"stable": proof.stable, "proven": proof.proven, "unproven": list(proof.unproven), "goals": goals}


def _result_json(cert: dict) -> dict:
    return {k: cert[k] for k in ("certified", "stable", "objective", "values", "goals", "outside_bounds")}


def _polish_lines(result) -> list[str]:
    """The polish and the local check of a tuned point, in words."""
    if result.local_check is None:
        return []
    lc = result.local_check
    check = (
        f"verified: no certified probe of {lc.probes} improves by more than {lc.tol:g} (relative)"
        if lc.verified
        else f"NOT verified: a certified probe improves by {lc.best_relative_improvement:.3g} (relative)"
    )
    return [
        f"    exact polish: objective {result.descent_objective:.9g} (best descent end point) → "
        f"{result.objective:.9g} in {result.polish_polls} polls",
        f"    local check (radii {', '.join(f'{r:g}' for r in lc.radii)}): {check}",
    ]


def _figure_line(goal, fig: dict) -> str:
    met = "" if fig.get("met") is None else (": met" if fig["met"] else ": NOT met")
    if isinstance(goal, Band):
        where = f", interval excess {fig['interval_excess_db']:+.6g} dB" if "interval_excess_db" in fig else ""
        return f"{goal.name}: grid excess {fig['grid_excess_db']:+.6g} dB (≤ 0 inside){where}{met}"
    if isinstance(goal, GainMargin | PhaseMargin):
        unit = "dB" if isinstance(goal, GainMargin) else "°"
        at = "no crossover" if fig["frequency"] is None else f"at {fig['frequency']:.6g} rad/s"
        return f"{goal.name}: {fig['value']:.6g} {unit} {at}, bound {fig['bound']:g} {unit}{met}"
    if "frequency" in fig:
        value = f"‖·‖∞ = {fig['value']:.6g} at {fig['frequency']:.6g} rad/s"
        if isinstance(goal, SensitivityPeak | ComplementaryPeak):
            return f"{goal.name}: {value} ({20 * math.log10(fig['value']):.4g} dB), bound {goal.max_db:g} dB{met}"
        return f"{goal.name}: {value}" + (" (soft)" if fig["bound"] is None else f", bound {fig['bound']:g}{met}")
    return f"{goal.name}: {fig['value']:.6g}, bound {fig['bound']:g}{met}"


def _lines(path: str, problem: DesignProblem, cert: dict, proof, head: str) -> list[str]:
    out = [f"problem: {path} (a design problem file)", head]
    out.append("    " + "  ".join(f"{k} = {v!r}" for k, v in cert["values"].items()))
    out += [f"    {_figure_line(g, cert['goals'][g.name])}" for g in problem.goals]
    out.append(
        f"    stable: {'yes' if cert['stable'] else 'no'}; objective (the largest soft peak) {cert['objective']:.9g}"
    )
    out.append(
        "proof (exact rational arithmetic; `espijax verify` re-checks a JSON file): "
        + ("stable" if proof.stable else "NOT stable")
    )
    for g in proof.goals:
        enc = "" if g.enclosure is None else f", ‖·‖∞ ∈ [{g.enclosure[0]:.12g}, {g.enclosure[1]:.12g}]"
        state = {True: "proven", False: "REFUTED", None: "undecided"}[g.met] if g.provable else "unproven"
        out.append(f"    {g.name}: {state}{enc} ({g.detail})")
    return out


def _emit(args, verb: str, path: str, tables: dict, body: dict, lines: list[str]) -> None:
    payload = versioned(verb, {"file": path, "tables": tables}, kind="design", **body)
    out = opt.result_path(args)
    if out is not None:
        write_json(out, payload)
    if args.json:
        print_json(payload)
    else:
        print("\n".join(lines))


def _tune_options(args, tables: dict) -> dict:
    """The file's ``[tune]`` options with ``--starts`` and ``--seed`` (checked) over them."""
    options = tune_options(tables, args.problem)
    if args.starts is not None:
        options["starts"] = args.starts
    if args.seed is not None:
        options["seed"] = opt.seed(args.seed)
    return options


def run_optimize(args) -> int:
    """``optimize --problem FILE``: tune, certify and prove; exit 1 where no start is certified."""
    refuse_espi_flags(args)
    problem, tables = read_problem(args.problem)
    options = _tune_options(args, tables)
    result = tune(problem, **options)
    proof = prove_design(problem.description(), result.values)
    cert = result.certificate
    head = (
        f"certified point of {result.certified_starts} certified start(s) of {result.starts}"
        if result.certified
        else f"INFEASIBLE: none of {result.starts} starts met every hard goal; the closest end point"
    )
    tuned = {"starts": result.starts, "certified_starts": result.certified_starts,
             "descent_objective": result.descent_objective, "polish_polls": result.polish_polls,
             "local_check": None if result.local_check is None else result.local_check.as_json()}  # fmt: skip
    body = {"result": _result_json(cert) | tuned, "options": options, "proof": _proof_json(proof)}
    lines = _lines(args.problem, problem, cert, proof, head)
    lines[4 + len(problem.goals) : 4 + len(problem.goals)] = _polish_lines(result)  # after the stable line
    _emit(args, "optimize", args.problem, tables, body, lines)
    if not result.certified:
        print(f"espijax: infeasible: no start of {args.problem} met every hard goal", file=sys.stderr)
        return 1
    return 0


def parse_values(problem: DesignProblem, items: list[str] | None) -> dict:
    """``--param NAME=VALUE`` (repeatable) as parameter values of ``problem`` (`InputError` naming the flag)."""
    values = {}
    for item in items or []:
        for part in item.split(","):
            if "=" not in part:
                raise InputError(f"--param: expected NAME=VALUE, got {part!r}")
            k, v = (t.strip() for t in part.split("=", 1))
            if k in values:
                raise InputError(f"--param: {k} given twice")
            values[k] = check_range(k, opt.number(f"--param {k}", v), f"--param {k}", CONTROLLER_MAGNITUDE)
    try:
        problem.theta(values)
    except InputError as e:
        raise InputError(f"--param: {e}") from None
    return values


def run_evaluate(args) -> int:
    """``evaluate --problem FILE --param NAME=VALUE ...``: a point's exact figures and its proof."""
    refuse_espi_flags(args)
    problem, tables = read_problem(args.problem)
    cert = certify_design(problem, parse_values(problem, args.param))
    proof = prove_design(problem.description(), cert["values"])
    head = "certified point" if cert["certified"] else "NOT certified: " + _why_not(cert)
    body = {"result": _result_json(cert), "proof": _proof_json(proof)}
    _emit(args, "evaluate", args.problem, tables, body, _lines(args.problem, problem, cert, proof, head))
    return 0


def _why_not(cert) -> str:
    """Why a point is not certified, in words: unstable, the hard goals it misses, parameters out of bounds."""
    reasons = [] if cert["stable"] else ["unstable"]
    missed = [name for name, g in cert["goals"].items() if g.get("met") is False]
    if missed:
        reasons.append(f"misses {', '.join(missed)}")
    if cert["outside_bounds"]:
        reasons.append(f"{', '.join(cert['outside_bounds'])} outside its bounds")
    return "; ".join(reasons) or "not stable and feasible"


def _claim(doc: dict, where: str, key: str, kind):
    v = doc.get(key) if isinstance(doc, dict) else None
    ok = isinstance(v, bool) if kind is bool else (isinstance(v, int | float) and not isinstance(v, bool))
    if not ok or (kind is float and not (math.isfinite(v) or v == math.inf)):
        raise InputError(f"{where}.{key}: {'true or false' if kind is bool else 'a number'} is needed, got {v!r}")
    return v


def verify_design(path: str, doc: dict) -> list[tuple[str, str, str]]:
    """``(claim, status, detail)`` of a design result document, re-proven from its problem tables.

    Every claim the document makes (stable, certified, the objective, each goal's ``met``) is
    checked against the exact proof; a claim of the wrong type is bad input (`InputError`).
    """
    problem_tables = doc.get("problem", {}).get("tables") if isinstance(doc.get("problem"), dict) else None
    if not isinstance(problem_tables, dict):
        raise InputError(f"{path}: problem.tables: the problem file's tables are needed")
    problem = problem_from_dict(problem_tables, f"{path}: problem.tables")
    result = doc.get("result")
    if not isinstance(result, dict):
        raise InputError(f"{path}: result: a table is needed")
    values = result.get("values")
    if not isinstance(values, dict):
        raise InputError(f"{path}: result.values: a table of parameter values is needed")
    for k in values:
        check_range(k, _claim(values, f"{path}: result.values", k, float), f"{path}: result.values.{k}",
                    CONTROLLER_MAGNITUDE)  # fmt: skip
    stable, certified = (
        _claim(result, f"{path}: result", "stable", bool),
        _claim(result, f"{path}: result", "certified", bool),
    )
    objective = _claim(result, f"{path}: result", "objective", float)
    try:
        problem.theta(values)
    except InputError as e:
        raise InputError(f"{path}: result.values: {e}") from None
    proof = prove_design(problem.description(), values)
    out = [("stable", "proven" if proof.stable == stable else "refuted", f"claimed {stable}, proof {proof.stable}")]
    goals = result.get("goals") if isinstance(result.get("goals"), dict) else {}
    for g in proof.goals:
        claimed = goals.get(g.name, {}).get("met") if isinstance(goals.get(g.name), dict) else None
        if g.enclosure is not None and g.name in goals and isinstance(goals[g.name].get("value"), int | float):
            v = goals[g.name]["value"]
            inside = g.enclosure[0] * (1 - 1e-9) <= v <= g.enclosure[1] * (1 + 1e-9)
            out.append(
                (f"{g.name} value", "proven" if inside else "refuted", f"claimed {v!r}, proven ∈ {list(g.enclosure)}")
            )
        if not g.provable:
            out.append((f"{g.name} met", "unproven", g.detail))
        elif claimed is not None:
            status = "proven" if g.met is claimed else "undecided" if g.met is None else "refuted"
            out.append((f"{g.name} met", status, f"claimed {claimed}, proof: {g.detail}"))
    soft = [g.enclosure for g in proof.goals if g.enclosure is not None and goals.get(g.name, {}).get("bound") is None]
    if soft and stable:
        lo, hi = max(e[0] for e in soft), max(e[1] for e in soft)
        inside = lo * (1 - 1e-9) <= objective <= hi * (1 + 1e-9)
        out.append(
            ("objective", "proven" if inside else "refuted", f"claimed {objective!r}, proven ∈ [{lo!r}, {hi!r}]")
        )
    if certified:
        ok = proof.proven
        out.append(("certified", "proven" if ok else "refuted", "stability and every provable hard goal proven"))
    return out


def run_sensitivity(args) -> int:
    """``sensitivity --problem FILE --of PATH,...``: the optimum (tuned, or ``--param``), then its elasticities."""
    refuse_espi_flags(args)
    if not args.of:
        raise InputError("--of: name the data to differentiate by (e.g. --of plant.K,goal.impedance_band.upper)")
    paths = [p.strip() for p in args.of.split(",")]
    if "" in paths:
        raise InputError(f"--of {args.of}: an empty item (the paths are separated by single commas)")
    twice = next((p for i, p in enumerate(paths) if p in paths[:i]), None)
    if twice is not None:
        raise InputError(f"--of: {twice} given twice")
    problem, tables = read_problem(args.problem)
    try:
        for p in paths:
            data_path(tables, p)
    except InputError as e:
        raise InputError(f"--of: {e}") from None
    if args.param:
        values = parse_values(problem, args.param)
        cert = certify_design(problem, values)
        if not cert["certified"]:
            print(f"espijax: not certified: the --param point of {args.problem}: {_why_not(cert)}", file=sys.stderr)
            return 1
    else:
        result = tune(problem, **_tune_options(args, tables))
        if not result.certified:
            print(f"espijax: infeasible: no start of {args.problem} met every hard goal", file=sys.stderr)
            return 1
        cert = result.certificate
    s = design_sensitivity(tables, cert["values"], paths, method="kkt" if args.check else "auto")
    check = design_sensitivity(tables, cert["values"], paths, method="reoptimise") if args.check else None
    payload = versioned("sensitivity", {"file": args.problem, "tables": tables}, kind="design",
                        optimum=_result_json(cert), step=SENSITIVITY_STEP, elasticities=s, check=check)  # fmt: skip
    if args.json:
        print_json(payload)
        return 0
    print(f"problem: {args.problem} (a design problem file)")
    print(
        f"optimum: objective {cert['objective']:.9g} at " + "  ".join(f"{k} = {v!r}" for k, v in cert["values"].items())
    )
    print(
        "elasticities ∂ log y/∂ log p: by the KKT system of the epigraph form where it applies, else by exact "
        f"re-optimisation at p·e^(±{SENSITIVITY_STEP:g}) (polished, certified)"
        + ("; beside them re-optimisation" if check else "")
    )
    active = next((e["active"] for e in s.values() if e.get("active")), None)
    if active:
        print("active constraints: " + "; ".join(active))
    for p in paths:
        line = f"    {p}: {_design_cells(s[p])}"
        print(line + (f"   | {_design_cells(check[p])}" if check else ""))
    return 0


def _design_cells(e: dict) -> str:
    """One elasticity's cells (the method, ε_J, each ε_θ) or its error."""
    if e["objective"] is None:
        return f"({e['method']}) {e['error']}"
    cells = "  ".join(f"{k} {v:+.5f}" for k, v in e["params"].items())
    fell = f" [KKT refused: {e['kkt_refused']}]" if e.get("kkt_refused") else ""
    return f"({e['method']}) objective {e['objective']:+.5f}   {cells}{fell}"


def design_document(verb: str, path: str, tables: dict, r: dict) -> dict:
    """The result document of a design sweep (`espijax.design_sweep`'s dict): the problem's tables, the
    polished point's certificate, local check and proof, as `verify` reads a design document."""
    body = {"sweep": {k: r[k] for k in ("batches", "batches_run", "batches_resumed", "certified_starts")}}
    if r["certified"]:
        body["result"] = _result_json(r["certificate"]) | {
            "descent_objective": r["descent_objective"], "polish_polls": r["polish_polls"],
            "local_check": r["local_check"]}  # fmt: skip
        body["proof"] = _proof_json(r["proof"])
    return versioned(verb, {"file": path, "tables": tables}, kind="design", **body)
