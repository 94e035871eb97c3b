"""``--from FILE``: the optimum, the problem and the plant of an earlier result, so that verbs chain.

``FILE`` is an ``optimize`` or ``evaluate`` result (its JSON, or the folder its ``--out`` wrote, holding
``result.json``), or a ``plant.json`` that ``identify`` wrote (or its folder). A result gives the point
(variant, parameters in full precision, parameter set), the plant, the reference, the weight, the band
and, for the MISO model, the sensors; a plant file gives the plant only. The values are put into the
verb's own flags as their text (shortest round-trip repr, so every float comes back bit for bit), and
every check of those flags runs as if they had been typed.

A result of the sampled model (``noise_model = "sampled"``) also gives its ``sampling``: ``evaluate``
evaluates the sampled loop again at its rate, delay and discretisation; ``export`` and ``testbed`` take
the rate and the discretisation (and the testbed the delay, whole samples only: a fractional one is
refused), so the controller exported or simulated is the one that was certified.

A flag given beside ``--from`` that the file fixes is refused (`InputError`, exit 2), never silently
overridden either way; ``--variant`` only picks a variant the result holds.
"""

from __future__ import annotations

import os
from pathlib import Path

from .._errors import InputError
from .._read import read_json
from ..model import FREE_NAMES, PLANT_KEYS, THESIS_NAMES
from ._options import IDEAL, RESULT_FILE, SENSOR_FLAGS

#: the files ``--from FOLDER`` looks for, in this order
FOLDER_FILES = (RESULT_FILE, "plant.json")

#: what a result fixes: the attribute of ``args`` and its flag
_PROBLEM_FLAGS = {
    "plant": "--plant",
    "plant_file": "--plant-file",
    "reference": "--reference",
    "weight": "--weight",
    "band": "--band",
    "param": "--param",
    "params": "--params",
}

#: ``--from``'s help
FROM_HELP = (
    "take the optimum (variant, parameters, parameter set), the plant, reference, weight, band and sensors "
    f"from an optimize or evaluate result (its JSON, or the --out folder holding {RESULT_FILE}), or the plant "
    "alone from an identify plant.json (or its folder); a sampled result gives its rate, delay and "
    "discretisation too; a flag the file fixes is refused beside it (default: none)"
)


def add_from_option(p) -> None:
    """``--from FILE`` (stored as ``args.source``)."""
    p.add_argument("--from", dest="source", metavar="FILE", help=FROM_HELP)


def source_path(text: str, option: str = "--from", names: tuple[str, ...] = FOLDER_FILES) -> str:
    """``text``, or the first of ``names`` in the folder ``text`` (`InputError` naming ``option`` if none)."""
    if os.path.isdir(text):
        for name in names:
            if os.path.isfile(os.path.join(text, name)):
                return os.path.join(text, name)
        raise InputError(f"{option} {text}: a folder with no {' or '.join(names)} in it")
    return text


def is_plant_file(text: str) -> bool:
    """Whether ``--from text`` names a plant.json (or a folder whose first file of `FOLDER_FILES` is one)."""
    path = source_path(text)
    doc = read_json(path, label=f"--from {path}")
    return isinstance(doc, dict) and "M" in doc and "verb" not in doc


def _given(args, attr: str) -> bool:
    return getattr(args, attr, None) not in (None, [])


def _refuse_given(args, path: str, attrs: dict[str, str], what: str) -> None:
    for attr, flag in attrs.items():
        if _given(args, attr):
            raise InputError(f"{flag} conflicts with --from {path}, which fixes {what}: drop one of them")


def _variant_result(doc: dict, args, path: str) -> dict:
    """The variant's object of an optimize result (``--variant`` picks one where it holds several)."""
    variants = doc.get("variants")
    if not isinstance(variants, list) or not variants or not all(isinstance(r, dict) for r in variants):
        raise InputError(f"--from {path}: an optimize result with no variants")
    held = [r.get("variant") for r in variants]
    if _given(args, "variant"):
        picked = [r for r in variants if str(r.get("variant")) == str(args.variant).strip()]
        if not picked:
            raise InputError(f"--variant {args.variant}: --from {path} holds ESπ{', ESπ'.join(map(str, held))} only")
        r = picked[0]
    elif len(variants) > 1:
        raise InputError(f"--from {path} holds ESπ{', ESπ'.join(map(str, held))}: give --variant to pick one")
    else:
        r = variants[0]
    r = r.get("robust", r)  # a robust result: its robust optimum, tuned on the echoed design plant
    if not r.get("certified"):
        raise InputError(f"--from {path}: ESπ{r.get('variant')} has no certified optimum in it")
    return r


def _point(doc: dict, args, path: str) -> tuple[int, dict]:
    """The variant and the parameters of the result's point."""
    if doc.get("verb") == "optimize":
        r = _variant_result(doc, args, path)
    else:
        r = doc
        if _given(args, "variant") and str(args.variant).strip() != str(r.get("variant")):
            raise InputError(f"--variant {args.variant} conflicts with --from {path}, an ESπ{r.get('variant')} point")
    v, params = r.get("variant"), r.get("params")
    if isinstance(v, bool) or v not in range(5) or not isinstance(params, dict):
        raise InputError(f"--from {path}: no variant 0..4 with its params")
    return v, params


def _param_texts(v: int, params: dict, param_set: str, path: str) -> list[str]:
    """``NAME=VALUE`` of the point's parameter set, each value its shortest round-trip repr."""
    names = THESIS_NAMES[v] if param_set == "thesis" else FREE_NAMES
    keys = {n: ("m/M" if n == "m" and param_set == "thesis" else n) for n in names}
    if param_set == "free":  # an element the variant does not use is null (Km of ESπ0, m of ESπ1/3)
        keys = {n: k for n, k in keys.items() if params.get(k) is not None}
    missing = [k for k in keys.values() if not isinstance(params.get(k), (int, float)) or isinstance(params[k], bool)]
    if missing:
        raise InputError(f"--from {path}: params has no number {missing[0]!r}")
    return [f"{n}={float(params[k])!r}" for n, k in keys.items()]


def _set_sensors(args, sensors: dict | None, path: str, sampled: bool, variant: int) -> None:
    """The result's MISO sensors into the sensor flags (None: a SISO result leaves them to the flags).

    An ideal derivative (a null corner) cannot be sampled: refused for the sampled loop where the variant
    uses it (q̇, θ̇ always; τ̇_ext in ESπ0 only), else left to the default, which the law does not read."""
    if sensors is None:
        return
    _refuse_given(args, path, SENSOR_FLAGS, "the sensors of its loop")
    for k in SENSOR_FLAGS:
        value = sensors.get(k)
        if value is None and k != "observer_gain":
            if sampled and (k == "velocity_corner" or variant == 0):
                raise InputError(
                    f"--from {path}: its loop has an ideal derivative ({k} null), which cannot be sampled; "
                    f"tune it with {SENSOR_FLAGS[k]} RAD_S"
                )
            value = None if sampled else IDEAL
        setattr(args, k, value)


#: a sampled result's ``sampling`` keys and the flags they fill
_SAMPLING_FLAGS = {"rate": "--rate", "delay": "--delay", "discretisation": "--discretisation"}


def _set_noise_model(args, echo: dict, path: str, sampled: bool) -> None:
    """The result's noise model into ``--noise-model`` (siso, miso or sampled); a different one given beside
    ``--from`` is refused. ``sampled``: the verb always runs the implementation's loop (export: its only
    choice, miso, stands for it; testbed: no such flag)."""
    model = echo.get("noise_model") or ("siso" if echo.get("sensors") is None else "miso")
    if sampled or not hasattr(args, "noise_model"):
        return
    if args.noise_model not in (None, model):
        raise InputError(f"--noise-model {args.noise_model} conflicts with --from {path}, a {model} result: drop it")
    args.noise_model = model


def _set_sampling(args, echo: dict, path: str, sampled: bool) -> None:
    """A sampled result's rate, delay and discretisation into the verb's flags that take them (module
    docstring); nothing for a continuous result. ``sampled``: the verb always runs the sampled loop
    (export, testbed: their delay is whole samples). Refused: such a flag given beside ``--from``, or a
    fractional delay where the verb takes whole samples."""
    if echo.get("noise_model") != "sampled":
        return
    s = echo.get("sampling")
    if not isinstance(s, dict) or s.get("discretisation") not in ("tustin", "zoh"):
        raise InputError(f"--from {path}: a sampled result with no problem.sampling rate, delay and discretisation")
    for k in ("rate", "delay"):
        if not isinstance(s.get(k), (int, float)) or isinstance(s.get(k), bool):
            raise InputError(f"--from {path}: problem.sampling has no number {k!r}")
    flags = {k: f for k, f in _SAMPLING_FLAGS.items() if hasattr(args, k)}
    _refuse_given(args, path, flags, "the sampling of its loop")
    if sampled and hasattr(args, "delay") and not float(s["delay"]).is_integer():
        raise InputError(
            f"--from {path}: its loop has a delay of {s['delay']:g} samples; this verb simulates whole samples only"
        )
    for k in _SAMPLING_FLAGS:
        if hasattr(args, k):
            setattr(args, k, int(s[k]) if k == "delay" and float(s[k]).is_integer() else s[k])


def _keyvals(d: dict, keys, path: str, what: str) -> str:
    if not isinstance(d, dict):
        raise InputError(f"--from {path}: problem.{what} is not an object")
    bad = [k for k in keys if not isinstance(d.get(k), (int, float)) or isinstance(d.get(k), bool)]
    if bad:
        raise InputError(f"--from {path}: problem.{what} has no number {bad[0]!r}")
    return ",".join(f"{k}={float(d[k])!r}" for k in keys)


def apply_from(args, sampled: bool = False) -> None:
    """Fill ``args`` from ``--from`` (module docstring); nothing without it. ``sampled``: the verb runs the
    sampled loop (testbed, export), which needs a velocity filter."""
    if getattr(args, "source", None) is None:
        return
    path = source_path(args.source)
    args.source = path
    doc = read_json(path, label=f"--from {path}")
    if isinstance(doc, dict) and "M" in doc and "verb" not in doc:  # an identify plant.json
        _refuse_given(args, path, {"plant": "--plant", "plant_file": "--plant-file"}, "the plant")
        args.plant_file = path
        return
    if not isinstance(doc, dict) or doc.get("verb") not in ("optimize", "evaluate") or doc.get("kind") == "design":
        raise InputError(f"--from {path}: not an optimize or evaluate result of the thesis problem, nor a plant.json")
    echo = doc.get("problem")
    if not isinstance(echo, dict):
        raise InputError(f"--from {path}: no problem object")
    _refuse_given(args, path, _PROBLEM_FLAGS, "the problem and the point")
    v, params = _point(doc, args, path)
    param_set = "free" if echo.get("param_set") == "free" else "thesis"
    args.variant, args.params = str(v), param_set
    args.param = _param_texts(v, params, param_set, path)
    args.plant = _keyvals(echo.get("plant"), PLANT_KEYS, path, "plant")
    args.reference = _keyvals(echo.get("reference"), ("Kv", "zeta"), path, "reference")
    args.weight = _keyvals(echo.get("weight"), ("KN", "wc"), path, "weight")
    band = echo.get("band_db")
    if not isinstance(band, (int, float)) or isinstance(band, bool):
        raise InputError(f"--from {path}: problem.band_db is not a number")
    args.band = float(band)
    _set_noise_model(args, echo, path, sampled)
    _set_sensors(args, echo.get("sensors"), path, sampled, v)
    _set_sampling(args, echo, path, sampled)


def source_name(args) -> str | None:
    """The file ``--from`` read (for the output's echo), or None."""
    src = getattr(args, "source", None)
    return None if src is None else str(Path(src))
