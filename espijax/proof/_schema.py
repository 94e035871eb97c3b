"""The schema of each result document `espijax verify` reads, checked before any proof work.

A proof checker must refuse what it cannot read: a claim of the wrong type is not a claim that
can be dropped, and NaN compares false with everything. `check_result` walks an optimize,
evaluate or sweep document (a sweep's ``results.json`` with its manifest's config) and raises
one `InputError` naming the path of the first offending field, e.g.
``variants[1].hinf: a number is needed, got a string``.

What the schema holds:

- every number anywhere in the document is a finite float64 (the JSON number policy, `espijax._json`,
  never writes NaN or ±Infinity; ±∞ are the strings ``"inf"``, ``"-inf"``);
- the problem (plant, reference, weight, band, sensors) in the ranges of `espijax._limits.RANGES`
  (the command line's and the configs'), every parameter 0 or of size in `CONTROLLER_MAGNITUDE`
  (past it one exact proof takes minutes), no unknown key (a misspelt ``dk`` would prove another plant), plant sets of
  at most `MAX_PROOF_PLANTS` plants;
- every reported point's parameters (numbers or null) and claims: ``stable`` and
  ``certified`` booleans, ``hinf`` and the margins numbers or ``"inf"``/``"-inf"`` (null:
  the quantity does not exist, no claim), the claims each kind of point always carries
  present, and a ``proof`` block of the shape `proof_json` writes.

Fields verify does not read (seconds, local_check, ms_db, ...) are only held to finiteness.
"""

from __future__ import annotations

import math

from .._errors import InputError
from .._limits import CONTROLLER_MAGNITUDE, MAX_PLANTS, check_range

#: the most plants a document's plant set may hold (optimize's `MAX_PLANTS`)
MAX_PROOF_PLANTS = MAX_PLANTS
_PLANT = ("M", "B", "K")
_DAMPERS = ("dK", "dtheta", "dq")
_SENSORS = ("observer_gain", "derivative_corner", "velocity_corner")
_BAND_WORDS = ("inside", "outside", "undecided")


def _kind(x) -> str:
    """The JSON type of ``x`` in words."""
    if x is None:
        return "null"
    if isinstance(x, bool):
        return f"a boolean ({'true' if x else 'false'})"
    if isinstance(x, str):
        return "a string"
    if isinstance(x, list):
        return "a list"
    if isinstance(x, dict):
        return "an object"
    if isinstance(x, float) and math.isnan(x):
        return "NaN"
    if isinstance(x, float) and math.isinf(x):
        return "Infinity" if x > 0 else "-Infinity"
    return "a number"


def _fail(path: str, message: str):
    raise InputError(f"{path}: {message}")


def _join(path: str, key) -> str:
    return f"{path}[{key}]" if isinstance(key, int) else (f"{path}.{key}" if path else str(key))


def _finite_everywhere(x, path: str, depth: int = 0) -> None:
    """Every number in ``x`` a finite float64 (NaN, ±Infinity and integers past 2¹⁰²⁴ are not)."""
    if isinstance(x, float) and not math.isfinite(x):
        _fail(path or "document", f"a finite number is needed, got {_kind(x)}")
    if isinstance(x, int) and not isinstance(x, bool) and abs(x) >= 2**1024:
        _fail(path or "document", "a finite number is needed, got an integer past float64")
    if isinstance(x, dict):
        for k, v in x.items():
            _finite_everywhere(v, _join(path, k), depth + 1)
    elif isinstance(x, list):
        for i, v in enumerate(x):
            _finite_everywhere(v, _join(path, i), depth + 1)


def _obj(d, path: str, keys=None) -> dict:
    """``d`` an object; with ``keys``, none but those."""
    if not isinstance(d, dict):
        _fail(path or "document", f"an object is needed, got {_kind(d)}")
    if keys is not None:
        unknown = sorted(set(d) - set(keys))
        if unknown:
            _fail(_join(path, unknown[0]), f"unknown key (allowed: {', '.join(keys)})")
    return d


def _need(d: dict, key: str, path: str):
    if key not in d:
        _fail(_join(path, key), "missing")
    return d[key]


def _list(x, path: str, max_len: int | None = None) -> list:
    if not isinstance(x, list):
        _fail(path, f"a list is needed, got {_kind(x)}")
    if max_len is not None and len(x) > max_len:
        _fail(path, f"at most {max_len} entries, got {len(x)}")
    return x


def _num(x, path: str, *, inf=False, null=False) -> None:
    """A finite JSON number (``inf``: or "inf"/"-inf"; ``null``: or null)."""
    if x is None and null:
        return
    if inf and x in ("inf", "-inf"):
        return
    if isinstance(x, bool) or not isinstance(x, int | float):
        _fail(path, f"a number is needed, got {_kind(x)}")
    try:
        ok = math.isfinite(x)
    except OverflowError:  # an integer past float64
        ok = False
    if not ok:
        _fail(path, f"a finite number is needed, got {_kind(x) if isinstance(x, float) else 'an integer past float64'}")


def _bool(x, path: str, null=False) -> None:
    if not (isinstance(x, bool) or (null and x is None)):
        _fail(path, f"true or false is needed, got {_kind(x)}")


def _int(x, path: str, lo: int, hi: int) -> int:
    if isinstance(x, bool) or not isinstance(x, int) or not lo <= x <= hi:
        _fail(
            path,
            f"an integer {lo}..{hi} is needed, got {x!r}"
            if isinstance(x, int)
            else f"an integer {lo}..{hi} is needed, got {_kind(x)}",
        )
    return x


def _quantity(x, path: str, name: str, rng=None) -> None:
    """A number in the range of quantity ``name`` (`espijax._limits.RANGES`, the CLI's and config's)."""
    _num(x, path)
    check_range(name, x, path, rng)


def _plant(p, path: str) -> None:
    _obj(p, path, _PLANT + _DAMPERS)
    for k in _PLANT:
        _quantity(_need(p, k, path), _join(path, k), k)
    for k in _DAMPERS:
        if k in p:
            _quantity(p[k], _join(path, k), k)


def _sensors(s, path: str, null=True) -> None:
    if s is None and null:
        return
    _obj(s, path, _SENSORS)
    for k, v in s.items():
        if v is not None:
            _quantity(v, _join(path, k), k)


def _problem(echo, path: str, band_key: str) -> None:
    """The problem echo of a document (``band_key``: "band_db", or a sweep config's "band")."""
    _obj(echo, path)
    _plant(_need(echo, "plant", path), _join(path, "plant"))
    ref = _obj(_need(echo, "reference", path), _join(path, "reference"), ("Kv", "zeta"))
    weight = _obj(_need(echo, "weight", path), _join(path, "weight"), ("KN", "wc"))
    for d, keys, where in ((ref, ("Kv", "zeta"), "reference"), (weight, ("KN", "wc"), "weight")):
        for k in keys:
            _quantity(_need(d, k, _join(path, where)), _join(_join(path, where), k), k)
    _quantity(_need(echo, band_key, path), _join(path, band_key), "band")
    if "sensors" in echo:
        _sensors(echo["sensors"], _join(path, "sensors"))
    if echo.get("sampling") is not None:
        _sampling(echo["sampling"], _join(path, "sampling"))


def _sampling(s, path: str) -> None:
    """A sampled model's rate [Hz] (finite, its Nyquist frequency above the band's 1000 rad/s),
    delay (samples in [0, 8], a fraction allowed) and discretisation (tustin or zoh)."""
    _obj(s, path, ("rate", "delay", "discretisation"))
    _num(_need(s, "rate", path), _join(path, "rate"))
    rate = float(s["rate"])
    if not math.pi * rate > 1000.0:
        _fail(_join(path, "rate"), f"{rate!r} Hz puts the band's grid past Nyquist (π·rate ≤ 1000 rad/s)"[:200])
    delay = _need(s, "delay", path)
    _num(delay, _join(path, "delay"))
    if not 0 <= delay <= 8:
        _fail(_join(path, "delay"), f"a number of samples in [0, 8] is needed, got {delay!r}"[:200])
    if _need(s, "discretisation", path) not in ("tustin", "zoh"):
        _fail(_join(path, "discretisation"), f"tustin or zoh is needed, got {s['discretisation']!r}"[:200])


def _plants(plants, path: str) -> None:
    for i, p in enumerate(_list(plants, path, MAX_PROOF_PLANTS)):
        _plant(p, _join(path, i))
    if not plants:
        _fail(path, "the plant set is empty")


def _params(d: dict, path: str) -> None:
    params = _obj(_need(d, "params", path), _join(path, "params"))
    for k, v in params.items():
        if v is not None:  # any sign (a non-physical point is proven unstable), but a bounded size
            _quantity(v, _join(_join(path, "params"), k), k, CONTROLLER_MAGNITUDE)


def _proof_block(b, path: str) -> None:
    _obj(b, path)
    _bool(_need(b, "stable", path), _join(path, "stable"))
    for k in ("grid_band", "continuous_band"):
        w = _need(b, k, path)
        if w not in _BAND_WORDS:
            _fail(_join(path, k), f"one of {', '.join(_BAND_WORDS)} is needed, got {w!r}"[:200])
    enc = _need(b, "hinf_enclosure", path)
    if enc is not None:
        where = _join(path, "hinf_enclosure")
        if len(_list(enc, where)) != 2:
            _fail(where, f"[lo, hi] is needed, got {len(enc)} entries")
        for i, x in enumerate(enc):
            _num(x, _join(where, i), inf=True)
    for k in ("certified", "hinf_upper_bound_proven"):
        if k in b:
            _bool(b[k], _join(path, k), null=k != "certified")


#: the claims a point of each kind always carries (`VariantResult.to_json`, `Evaluation.to_json`)
_CLAIMS = {
    "optimum": ("hinf", "impedance_margin_db", "stable", "certified"),
    "distinct optimum": ("hinf",),
    "least infeasible point": ("impedance_margin_db",),
    "evaluation": ("variant", "hinf", "impedance_margin_db", "stable", "certified"),
    "miso": ("hinf", "impedance_margin_db", "stable", "certified"),
    "sampled": ("hinf", "impedance_margin_db", "stable", "certified"),
}


def _point(d, path: str, kind: str) -> None:
    """One reported point: its parameters (but a MISO block's, which are its document's) and claims."""
    _obj(d, path)
    for k in _CLAIMS[kind]:
        _need(d, k, path)
    if kind not in ("miso", "sampled"):
        _params(d, path)
    if "variant" in d:
        _int(d["variant"], _join(path, "variant"), 0, 4)
    for k in ("stable", "certified"):
        if k in d:
            _bool(d[k], _join(path, k))
    for k in ("hinf", "impedance_margin_db", "impedance_margin_continuous_db"):
        if k in d:
            _num(d[k], _join(path, k), inf=True, null=True)
    if "proof" in d:
        _proof_block(d["proof"], _join(path, "proof"))


def _variant_result(r, path: str) -> None:
    """A `VariantResult.to_json`: a certified optimum with its distinct optima, or none (then
    perhaps its least infeasible point), and perhaps the Table 4.1 point."""
    _obj(r, path)
    _int(_need(r, "variant", path), _join(path, "variant"), 0, 4)
    certified = _need(r, "certified", path)
    _bool(certified, _join(path, "certified"))
    if certified:
        _point(r, path, "optimum")
        for i, o in enumerate(_list(r.get("distinct_optima", []), _join(path, "distinct_optima"))):
            where = _join(_join(path, "distinct_optima"), i)
            _point(o, where, "distinct optimum")
            if o.get("certified", True) is not True:
                _fail(
                    _join(where, "certified"), "a distinct optimum is certified by its place in the result, got false"
                )
    elif "params" in r:
        _fail(_join(path, "params"), "a result with certified false reports no optimum")
    li = r.get("least_infeasible")
    if li is not None:
        _point(li, _join(path, "least_infeasible"), "least infeasible point")
    if r.get("table_4_1") is not None:
        _point(r["table_4_1"], _join(path, "table_4_1"), "evaluation")


def check_result(doc, verb: str) -> None:
    """`InputError` (the offending field's path) unless ``doc`` is a well-formed ``verb`` document:
    "evaluate", "optimize" or "sweep" (``{"config": ..., "results": [...]}``).

    Parameters
    ----------
    doc : object
        The parsed JSON.
    verb : str
        "evaluate", "optimize" or "sweep".

    Raises
    ------
    InputError
        A field of the wrong type, NaN, a missing claim, named by its path (``variants[1].hinf``).
    """
    _finite_everywhere(doc, "")
    _obj(doc, "")
    if verb == "evaluate":
        _problem(_need(doc, "problem", ""), "problem", "band_db")
        _point(doc, "", "evaluation")
        if doc.get("miso") is not None:
            _point(doc["miso"], "miso", "miso")
            _sensors(_need(doc["miso"], "sensors", "miso"), "miso.sensors", null=False)
        if doc.get("sampled") is not None:
            _point(doc["sampled"], "sampled", "sampled")
            _sensors(_need(doc["sampled"], "sensors", "sampled"), "sampled.sensors", null=False)
            _sampling(_need(doc["sampled"], "sampling", "sampled"), "sampled.sampling")
    elif verb == "optimize":
        _problem(_need(doc, "problem", ""), "problem", "band_db")
        variants = _list(_need(doc, "variants", ""), "variants")
        robust = doc.get("plants") is not None
        if robust:
            _plants(doc["plants"], "plants")
        expected = len(doc["plants"]) if robust else None
        if "plant_set_size" in doc["problem"] and doc["problem"]["plant_set_size"] != expected:
            size = doc["problem"]["plant_set_size"]
            _fail(
                "problem.plant_set_size", f"{size!r} is not the number of plants the document lists ({expected})"[:200]
            )
        for i, entry in enumerate(variants):
            where = _join("variants", i)
            if robust:
                _obj(entry, where)
                _int(_need(entry, "variant", where), _join(where, "variant"), 0, 4)
                for k in ("robust", "nominal"):
                    _variant_result(_need(entry, k, where), _join(where, k))
            else:
                _variant_result(entry, where)
    elif verb == "sweep":
        cfg = _need(doc, "config", "")
        _problem(cfg, "config", "band")
        if cfg.get("plants") is not None:
            _plants(cfg["plants"], "config.plants")
        for i, r in enumerate(_list(_need(doc, "results", ""), "results")):
            _variant_result(r, _join("results", i))
    else:
        raise InputError(f"not an optimize, evaluate or sweep result (verb {verb!r})"[:200])
