"""The problem file: a design problem as TOML (or the same tables as a JSON object).

One table per part, keys named as the control engineering they describe::

    [plant]                       # kind = flexible_joint | rigid_joint | mass_chain | state_space | transfer_function
    kind = "flexible_joint"
    M = 1.0
    dK = 0.8

    [[controller]]                # a table per block: gain | pid | pd | lead_lag | transfer_function | rational | espi
    block = "pid"
    measure = "theta"             # the plant output it reads (omit for a feedforward of r)
    reference = true              # reads r - y (true) or -y (false)

    [params.kp]                   # one table per parameter: box, scale = "log" | "linear", fixed, bounds
    box = [20, 2000]              # the start box; bounds = [lo, hi] are hard limits (ends may be "inf")

    [[goal]]                      # kind = peak | band | sensitivity | complementary | decay | damping
    kind = "peak"
    channels = [["n_theta", "u"], ["tau_ext", "u"]]
    weights = [{num = [150], den = [1, 300, 3e4, 1e6]}, "none"]

    [[plant_set]]                 # optional, robust tuning: each table changes keys of [plant]
    K = 350.0

    [tune]                        # optional: starts, seed, steps, learning_rate, active_set
    starts = 16

A block's parameters are named after its arguments (``kp``, ``ki``, ``kd``, ``tf`` for a PID;
``k``, ``z``, ``p`` for a lead–lag; ``{prefix}b0..`` and ``{prefix}a0..`` for a fixed-order
transfer function), renamed with ``names = {kp = "kp_motor"}``. A ``rational`` block gives its
coefficients as expressions in its parameters (``num = ["2*w*z", "w*w"]``, ``den = ["w/50", "1"]``):
numbers, names, ``+ - * /``, parentheses and integer powers only, so the same expression runs in
float64 for the optimiser and in exact rationals for the proof. An ``espi`` block is ESπ's
implemented law (`EspiBlock`: ``variant``, ``velocity_corner``, ``derivative_corner``,
``observer_gain`` or ``accelerometer = true``, ``model = [M, B, K]``), reading
``measure = ["q", "theta", "tau_ext_measured"]`` (``"ddq"`` for the accelerometer; two names with
an observer), its parameters ``Kq, Km, Dq, Deta, m``; with ``law = "siso"`` it is the thesis's
3-DoF law (3.19) (`EspiSisoBlock`: ``variant``, ``set = "thesis" | "free"``, ``model``, ``Kv``),
reading q_d = r, ``measure = ["q", "tau_ext_measured"]`` (the default), its parameters the
thesis set's (``X``, ``m`` = m/M; ``Km``, ``m``) or the free set's. A band's ``grid`` is a list of
frequencies [rad/s], ``"thesis"`` (0.1:0.1:10 ∪ 11:1:1000 rad/s), or ``{from, to, points}``
(log-spaced). Every error names the file and the key.
"""

from __future__ import annotations

import ast
import math
import operator

import numpy as np

from .._config import config_number, config_table, read_toml
from .._errors import ConfigError, InputError
from .._limits import MAX_PLANTS, check_range
from ..response import THESIS_GRID
from ._blocks import PID, Feedback, Gain, LeadLag, Param, RationalBlock, TransferFunctionBlock
from ._espi import EspiBlock
from ._espi_siso import siso_feedback
from ._goals import (
    Band,
    ComplementaryPeak,
    DecayRate,
    GainMargin,
    PeakGain,
    PhaseMargin,
    PoleDamping,
    SensitivityPeak,
    Weighting,
)
from ._lti import flexible_joint, mass_chain, rigid_joint, state_space, transfer_function
from ._problem import DesignProblem

__all__ = ["TUNE_KEYS", "problem_from_dict", "read_problem", "tune_options"]

TUNE_KEYS = ("starts", "seed", "steps", "learning_rate", "active_set")
_PLANTS = {
    "flexible_joint": ("M", "B", "K", "dK", "dtheta", "dq"),
    "rigid_joint": ("J", "d"),
    "mass_chain": ("masses", "springs", "dampers"),
    "state_space": ("A", "B", "C", "D", "inputs", "outputs"),
    "transfer_function": ("num", "den", "inputs", "outputs"),
}
_OPS = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul, ast.Div: operator.truediv}


def expression(text: str, names: tuple[str, ...], where: str):
    """A rational expression in ``names`` as a function of a parameter mapping (module docstring)."""
    try:
        tree = ast.parse(str(text), mode="eval").body
    except SyntaxError:
        raise ConfigError(f"{where}: {text!r} is not an expression") from None

    def check(node):
        if isinstance(node, ast.BinOp) and type(node.op) in _OPS:
            check(node.left), check(node.right)
        elif isinstance(node, ast.BinOp) and isinstance(node.op, ast.Pow):
            if not (
                isinstance(node.right, ast.Constant) and type(node.right.value) is int and 0 <= node.right.value <= 8
            ):
                raise ConfigError(f"{where}: {text!r}: only integer powers 0..8 are allowed")
            check(node.left)
        elif isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub | ast.UAdd):
            check(node.operand)
        elif isinstance(node, ast.Constant) and type(node.value) in (int, float) and math.isfinite(node.value):
            pass
        elif isinstance(node, ast.Name) and node.id in names:
            pass
        else:
            raise ConfigError(f"{where}: {text!r}: only numbers, the block's parameters ({', '.join(names)}), "
                              "+ - * /, parentheses and integer powers are allowed")  # fmt: skip

    check(tree)

    def run(node, p):
        if isinstance(node, ast.BinOp):
            left = run(node.left, p)
            if isinstance(node.op, ast.Pow):
                out = 1
                for _ in range(node.right.value):
                    out = out * left
                return out
            return _OPS[type(node.op)](left, run(node.right, p))
        if isinstance(node, ast.UnaryOp):
            v = run(node.operand, p)
            return -v if isinstance(node.op, ast.USub) else v
        if isinstance(node, ast.Constant):
            return node.value
        return p[node.id]

    return lambda p: run(tree, p)


def _numbers(where: str, value, positive=False) -> list[float]:
    if not isinstance(value, list) or not value:
        raise ConfigError(f"{where}: expected a non-empty list of numbers")
    return [config_number(f"{where}[{i}]", x, positive=positive) if positive else _real(f"{where}[{i}]", x)
            for i, x in enumerate(value)]  # fmt: skip


def _ranged(name: str, value, where: str) -> float:
    try:
        return check_range(name, value, where)
    except InputError as e:
        raise ConfigError(str(e)) from None


def _real(where: str, x) -> float:
    if isinstance(x, bool) or not isinstance(x, int | float) or not math.isfinite(x):
        raise ConfigError(f"{where}: expected a finite number, got {x!r}")
    return float(x)


def _names(where: str, value) -> tuple[str, ...]:
    if not isinstance(value, list) or not all(isinstance(x, str) for x in value):
        raise ConfigError(f"{where}: expected a list of names")
    return tuple(value)


def _plant(doc: dict, where: str):
    kind = doc.get("kind")
    if kind not in _PLANTS:
        raise ConfigError(f"{where}.kind: expected one of {', '.join(_PLANTS)}, got {kind!r}")
    t = config_table(where, doc, ("kind",) + _PLANTS[kind])
    args = {k: v for k, v in t.items() if k != "kind"}
    if kind in ("flexible_joint", "rigid_joint"):
        # the joint's quantities in the range table's ranges (J as an inertia, d as a damper)
        same = {"J": "M", "d": "dq"}
        vals = {k: _ranged(same.get(k, k), v, f"{where}.{k}") for k, v in args.items()}
        return (flexible_joint if kind == "flexible_joint" else rigid_joint)(**vals)
    if kind == "mass_chain":
        return mass_chain(*(
            _numbers(f"{where}.{k}", args[k], positive=k != "dampers") if k in args else None
            for k in ("masses", "springs", "dampers")
        ))  # fmt: skip
    if kind == "state_space":
        mats = [args.get(k, []) for k in "ABCD"]
        return state_space(
            *mats, _names(f"{where}.inputs", args.get("inputs")), _names(f"{where}.outputs", args.get("outputs"))
        )
    return transfer_function(_numbers(f"{where}.num", args.get("num")), _numbers(f"{where}.den", args.get("den")),
                             _names(f"{where}.inputs", args.get("inputs", ["u"])),
                             _names(f"{where}.outputs", args.get("outputs", ["y"])))  # fmt: skip


_BLOCK_KEYS = ("block", "measure", "reference", "names", "order", "prefix", "params", "num", "den")
_ESPI_KEYS = ("variant", "velocity_corner", "derivative_corner", "observer_gain", "accelerometer", "model", "law",
              "set", "Kv")  # fmt: skip


def _block(doc: dict, where: str):
    kind = doc.get("block") if isinstance(doc, dict) else None
    t = config_table(where, doc, _BLOCK_KEYS + (_ESPI_KEYS if kind == "espi" else ()))
    names = t.get("names", {})
    if not isinstance(names, dict) or not all(isinstance(v, str) for v in names.values()):
        raise ConfigError(f"{where}.names: expected a table of parameter names")
    n = lambda k: names.get(k, k)  # noqa: E731
    if kind == "gain":
        block = Gain(n("k"))
    elif kind in ("pid", "pd"):
        block = PID(n("kp"), None if kind == "pd" else n("ki"), n("kd"), n("tf"))
    elif kind == "lead_lag":
        block = LeadLag(n("k"), n("z"), n("p"))
    elif kind == "transfer_function":
        block = TransferFunctionBlock(int(config_number(f"{where}.order", t.get("order"), kind=int, positive=False)),
                                      str(t.get("prefix", "")))  # fmt: skip
    elif kind == "rational":
        params = _names(f"{where}.params", t.get("params"))
        num = [expression(e, params, f"{where}.num[{i}]") for i, e in enumerate(t.get("num") or [])]
        den = [expression(e, params, f"{where}.den[{i}]") for i, e in enumerate(t.get("den") or [])]
        if not den:
            raise ConfigError(f"{where}.den: expected a list of expressions")
        source = (tuple(map(str, t.get("num") or [])), tuple(map(str, t["den"])))  # the expressions define it
        block = RationalBlock(params, len(den) - 1, lambda p: ([f(p) for f in num], [f(p) for f in den]), source)
    elif kind == "espi" and t.get("law", "implemented") != "implemented":
        return siso_feedback(t, where)  # law = "siso": the 3-DoF law (3.19)
    elif kind == "espi":
        block = _espi(t, where)
    else:
        raise ConfigError(
            f"{where}.block: expected gain, pid, pd, lead_lag, transfer_function, rational or espi, got {kind!r}"
        )
    measure = t.get("measure")
    if isinstance(measure, list) and all(isinstance(m, str) for m in measure):
        measure = tuple(measure)
    elif measure is not None and not isinstance(measure, str):
        raise ConfigError(f"{where}.measure: expected a plant output's name (a list for a block of several inputs)")
    reference = t.get("reference", block.inputs == 1)
    if isinstance(reference, list) and all(isinstance(r, bool) for r in reference):
        reference = tuple(reference)
    elif not isinstance(reference, bool):
        raise ConfigError(f"{where}.reference: expected true or false (or a list of them)")
    try:
        return Feedback(block, measure, reference)
    except InputError as e:
        raise ConfigError(f"{where}: {e}") from None


def _espi(t: dict, where: str) -> EspiBlock:
    for k in ("set", "Kv"):
        if k in t:
            raise ConfigError(f'{where}.{k}: only the 3-DoF law (law = "siso") takes {k}')
    variant = config_number(f"{where}.variant", t.get("variant"), kind=int, positive=False)
    corners = {k: config_number(f"{where}.{k}", t[k]) for k in ("velocity_corner", "derivative_corner", "observer_gain")
               if k in t}  # fmt: skip
    model = _numbers(f"{where}.model", t.get("model", [1.0, 0.598, 374.0]), positive=True)
    if len(model) != 3:
        raise ConfigError(f"{where}.model: expected [M, B, K]")
    accelerometer = t.get("accelerometer", False)
    if not isinstance(accelerometer, bool):
        raise ConfigError(f"{where}.accelerometer: expected true or false")
    try:
        return EspiBlock(variant, corners.pop("velocity_corner", None), model=tuple(model),
                         accelerometer=accelerometer, **corners)  # fmt: skip
    except InputError as e:
        raise ConfigError(f"{where}: {e}") from None


def _param(name: str, doc: dict, where: str) -> Param:
    t = config_table(where, doc, ("box", "scale", "fixed", "bounds"))
    scale = t.get("scale", "log")
    if scale not in ("log", "linear"):
        raise ConfigError(f'{where}.scale: expected "log" or "linear", got {scale!r}')
    box = _numbers(f"{where}.box", t.get("box", [1e-2, 1e2]))
    fixed = None if "fixed" not in t else _real(f"{where}.fixed", t["fixed"])
    if len(box) != 2:
        raise ConfigError(f"{where}.box: expected [lo, hi]")
    bounds = None if "bounds" not in t else _bounds(f"{where}.bounds", t["bounds"])
    try:
        return Param(name, tuple(box), scale == "log", fixed, bounds)
    except InputError as e:
        raise ConfigError(f"{where}: {e}") from None


def _bounds(where: str, value) -> tuple[float, float]:
    """``[lo, hi]``, either end a number or the string "inf" / "-inf"."""
    if not isinstance(value, list) or len(value) != 2:
        raise ConfigError(f'{where}: expected [lo, hi] (numbers, or "-inf" / "inf")')
    ends = {"-inf": -float("inf"), "inf": float("inf")}
    return tuple(ends[v] if isinstance(v, str) and v in ends else _real(where, v) for v in value)


def _weight(value, where: str):
    if value == "none":
        return None
    t = config_table(where, value, ("num", "den"))
    return Weighting(tuple(_numbers(f"{where}.num", t.get("num"))), tuple(_numbers(f"{where}.den", t.get("den"))))


def _grid(value, where: str) -> np.ndarray:
    if value == "thesis":
        return THESIS_GRID
    if isinstance(value, dict):
        t = config_table(where, value, ("from", "to", "points"))
        a, b = (config_number(f"{where}.{k}", t.get(k)) for k in ("from", "to"))
        k = config_number(f"{where}.points", t.get("points"), kind=int)
        if not (a < b and 2 <= k <= 100_000):
            raise ConfigError(f"{where}: expected from < to and 2..100000 points")
        return np.logspace(math.log10(a), math.log10(b), k)
    return np.asarray(_numbers(where, value, positive=True))


def _bound(value, grid: np.ndarray, where: str):
    """A band bound [dB]: a number, one number per grid point, or ``{steps = [[ω_0, b_0], [ω_1, b_1], ...]}``
    (b_i from ω_i on; ω_0 at or below the grid's first frequency)."""
    if isinstance(value, list):
        return _numbers(where, value)
    if isinstance(value, dict):
        t = config_table(where, value, ("steps",))
        steps = t.get("steps")
        if not isinstance(steps, list) or not steps or not all(isinstance(x, list) and len(x) == 2 for x in steps):
            raise ConfigError(f"{where}.steps: expected [[frequency, dB], ...]")
        w = [config_number(f"{where}.steps[{i}][0]", x[0]) for i, x in enumerate(steps)]
        b = [_real(f"{where}.steps[{i}][1]", x[1]) for i, x in enumerate(steps)]
        if any(a >= c for a, c in zip(w, w[1:], strict=False)) or w[0] > grid[0]:
            raise ConfigError(f"{where}.steps: frequencies must rise, the first at or below {grid[0]:g} rad/s")
        return np.asarray(b)[np.searchsorted(w, grid, side="right") - 1]
    return _real(where, value)


_GOAL_KEYS = {
    "peak": ("kind", "name", "channels", "weights", "bound"),
    "band": ("kind", "name", "channel", "reference", "grid", "lower", "upper", "interval", "inverse"),
    "sensitivity": ("kind", "name", "max_db"),
    "complementary": ("kind", "name", "max_db"),
    "decay": ("kind", "name", "min_rate"),
    "damping": ("kind", "name", "min_zeta"),
    "gain_margin": ("kind", "name", "min_db"),
    "phase_margin": ("kind", "name", "min_deg"),
}


def _goal(doc: dict, where: str):
    kind = doc.get("kind") if isinstance(doc, dict) else None
    if kind not in _GOAL_KEYS:
        raise ConfigError(f"{where}.kind: expected one of {', '.join(_GOAL_KEYS)}, got {kind!r}")
    t = config_table(where, doc, _GOAL_KEYS[kind])
    named = {"name": str(t["name"])} if "name" in t else {}
    if kind == "peak":
        chans = t.get("channels")
        if not isinstance(chans, list) or not chans:
            raise ConfigError(f"{where}.channels: expected a list of [input, signal] pairs")
        weights = [_weight(w, f"{where}.weights[{i}]") for i, w in enumerate(t.get("weights", []))]
        bound = None if "bound" not in t else config_number(f"{where}.bound", t["bound"])
        return PeakGain(tuple(tuple(c) for c in chans), tuple(weights), bound, **named)
    if kind == "band":
        grid = _grid(t.get("grid", "thesis"), f"{where}.grid")
        bounds = {k: _bound(t[k], grid, f"{where}.{k}") for k in ("lower", "upper") if k in t}
        interval = None if "interval" not in t else tuple(_numbers(f"{where}.interval", t["interval"], positive=True))
        ref = config_table(f"{where}.reference", t.get("reference"), ("num", "den"))
        reference = Weighting(tuple(_numbers(f"{where}.reference.num", ref.get("num"))),
                              tuple(_numbers(f"{where}.reference.den", ref.get("den"))))  # fmt: skip
        inverse = t.get("inverse", False)
        if not isinstance(inverse, bool):
            raise ConfigError(f"{where}.inverse: expected true or false")
        return Band(tuple(t.get("channel") or ()), reference, grid, interval=interval, inverse=inverse, **bounds,
                    **named)  # fmt: skip
    value = {"sensitivity": "max_db", "complementary": "max_db", "decay": "min_rate", "damping": "min_zeta",
             "gain_margin": "min_db", "phase_margin": "min_deg"}[kind]  # fmt: skip
    x = config_number(f"{where}.{value}", t.get(value))
    cls = {"sensitivity": SensitivityPeak, "complementary": ComplementaryPeak, "decay": DecayRate,
           "damping": PoleDamping, "gain_margin": GainMargin, "phase_margin": PhaseMargin}[kind]  # fmt: skip
    return cls(x, **named)


def problem_from_dict(doc: dict, where: str = "problem") -> DesignProblem:
    """A `DesignProblem` from the problem file's tables (module docstring); `ConfigError` names the key.

    Parameters
    ----------
    doc : dict
        The parsed tables: ``[plant]``, ``[[plant_set]]``, ``[[controller]]``, ``[params.NAME]``, ``[[goal]]``,
        ``[tune]``, ``actuator``.
    where : str
        How errors name the file (default "problem").

    Returns
    -------
    DesignProblem
        The problem.

    Raises
    ------
    ConfigError
        An unknown or malformed key, named by its path (``pid.toml.goal[1].bound``); an `InputError` of the
        problem's own checks.
    """
    t = config_table(where, doc, ("plant", "plant_set", "controller", "params", "goal", "tune", "actuator"))
    if not isinstance(t.get("plant"), dict):
        raise ConfigError(f"{where}.plant: a [plant] table is needed")
    plant = _plant(t["plant"], f"{where}.plant")
    others = t.get("plant_set", [])
    if not isinstance(others, list) or not all(isinstance(x, dict) for x in others):
        raise ConfigError(f"{where}.plant_set: expected [[plant_set]] tables (each changes keys of [plant])")
    if len(others) + 1 > MAX_PLANTS:
        raise ConfigError(f"{where}.plant_set: at most {MAX_PLANTS - 1} further plants, got {len(others)}")
    plants = tuple(_plant(t["plant"] | x, f"{where}.plant_set[{i}]") for i, x in enumerate(others))
    for key, what in (("controller", "[[controller]]"), ("goal", "[[goal]]")):
        if not isinstance(t.get(key), list) or not t[key]:
            raise ConfigError(f"{where}.{key}: at least one {what} table is needed")
    params = t.get("params", {})
    if not isinstance(params, dict):
        raise ConfigError(f"{where}.params: expected a table of parameter tables")
    controller = tuple(_named(_block, b, f"{where}.controller[{i}]") for i, b in enumerate(t["controller"]))
    params = tuple(_named(lambda v, w, k=k: _param(k, v, w), v, f"{where}.params.{k}") for k, v in params.items())
    goals = tuple(_named(_goal, g, f"{where}.goal[{i}]") for i, g in enumerate(t["goal"]))
    try:
        return DesignProblem(plant, controller, params, goals, str(t.get("actuator", "u")), plants)
    except InputError as e:
        raise ConfigError(f"{where}: {e}") from None


def _named(parse, value, where: str):
    """``parse(value, where)``, an `InputError` of the objects it builds named by the table's key."""
    try:
        return parse(value, where)
    except ConfigError:
        raise
    except InputError as e:
        raise ConfigError(f"{where}: {e}") from None


def tune_options(doc: dict, where: str = "problem") -> dict:
    """The ``[tune]`` table's options for `espijax.tune` (defaults where absent).

    Parameters
    ----------
    doc : dict
        The parsed tables.
    where : str
        How errors name the file (default "problem").

    Returns
    -------
    dict
        ``starts``, ``steps``, ``seed``, ``learning_rate``, ``active_set`` where given.

    Raises
    ------
    ConfigError
        An unknown key, a value of the wrong kind.
    """
    t = config_table(f"{where}.tune", doc.get("tune", {}), TUNE_KEYS)
    out = {k: config_number(f"{where}.tune.{k}", t[k], kind=int, positive=k != "seed") for k in TUNE_KEYS[:3] if k in t}
    if "learning_rate" in t:
        out["learning_rate"] = config_number(f"{where}.tune.learning_rate", t["learning_rate"])
    if "active_set" in t:
        if not isinstance(t["active_set"], bool):
            raise ConfigError(f"{where}.tune.active_set: expected true or false")
        out["active_set"] = t["active_set"]
    return out


def read_problem(path: str) -> tuple[DesignProblem, dict]:
    """``(problem, tables)`` of a problem file (TOML); the tables are what a result echoes.

    Parameters
    ----------
    path : str
        The TOML file.

    Returns
    -------
    tuple of DesignProblem, dict
        The problem and its tables.

    Raises
    ------
    ConfigError
        An unreadable or malformed file, or a table `problem_from_dict` refuses.
    """
    doc = read_toml(path)
    return problem_from_dict(doc, path), doc
