"""Result files as points to prove: the documents that `optimize`, `evaluate` and `sweep` write.

Every point is rebuilt from the file alone: the problem from the document's echo (or a
sweep's config), the controller from the physical parameters the point prints.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import NamedTuple

from .._errors import InputError
from .._read import read_json
from ._claims import proof_json, prove_points
from ._prove import ExactProblem, PointProof
from ._schema import check_result


class ResultPoint(NamedTuple):
    """A reported point: ``fields`` is the point's own object in the document (its claims; a
    ``proof`` block is written into it), ``implied`` the claims its place makes (a distinct
    optimum is certified).

    Parameters
    ----------
    label : str
        The point's label (``ESπ2 optimum``).
    variant : int
        The ESπ variant.
    params : dict
        Its physical parameters.
    fields : dict
        Its object in the document.
    problem : ExactProblem
        Its problem, exactly.
    implied : dict
        The claims its place makes.

    Raises
    ------
    Nothing.
    """

    label: str
    variant: int
    params: dict
    fields: dict
    problem: ExactProblem
    implied: dict


def _get(d: dict, key: str, where: str):
    if not isinstance(d, dict) or key not in d:
        raise InputError(f"{where}: no key {key!r}")
    return d[key]


def _plant(p: dict, where: str) -> tuple:
    """(M, B, K, dK, dtheta, dq) of a plant object; dampers absent (files before them) are 0."""
    return tuple(_get(p, k, where) for k in ("M", "B", "K")) + tuple(p.get(k, 0.0) for k in ("dK", "dtheta", "dq"))


def _problem(echo: dict, where: str, sensors=None, plants=None, sampling=None) -> ExactProblem:
    plant = _get(echo, "plant", where)
    ref = _get(echo, "reference", where)
    weight = _get(echo, "weight", where)
    band = echo.get("band_db", echo.get("band"))
    rows = None if plants is None else [_plant(p, where) for p in plants]
    try:
        return ExactProblem.of(
            _plant(plant, where),
            (_get(ref, "Kv", where), _get(ref, "zeta", where)),
            (_get(weight, "KN", where), _get(weight, "wc", where)),
            band,
            sensors,
            rows,
            sampling,
        )
    except InputError as e:
        raise InputError(f"{where}: {e}") from None


def _variant(d: dict, where: str) -> int:
    v = _get(d, "variant", where)
    if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v <= 4:
        raise InputError(f"{where}: variant must be 0..4, got {v!r}")
    return v


def _params(d: dict, where: str) -> dict:
    p = _get(d, "params", where)
    if not isinstance(p, dict):
        raise InputError(f"{where}: params must be an object")
    return p


def _result_points(label: str, r: dict, problem: ExactProblem, where: str) -> list[ResultPoint]:
    """The points of one variant result (`VariantResult.to_json`): the optimum, its distinct
    optima (certified by construction), the least infeasible point, the Table 4.1 point."""
    v = _variant(r, where)
    out = []
    if r.get("certified") and "params" in r:
        out.append(ResultPoint(f"{label} optimum", v, _params(r, where), r, problem, {}))
        for j, o in enumerate(r.get("distinct_optima") or []):
            out.append(
                ResultPoint(f"{label} distinct optimum {j + 1}", v, _params(o, where), o, problem, {"certified": True})
            )
    li = r.get("least_infeasible")
    if isinstance(li, dict):
        out.append(ResultPoint(f"{label} least infeasible point", v, _params(li, where), li, problem, {}))
    t41 = r.get("table_4_1")
    if isinstance(t41, dict):
        t41_problem = _nominal_siso(problem)
        out.append(
            ResultPoint(f"{label} Table 4.1 point", _variant(t41, where), _params(t41, where), t41, t41_problem, {})
        )
    return out


def _nominal_siso(problem: ExactProblem) -> ExactProblem:
    """The Table 4.1 points are evaluated on the nominal SISO problem."""
    return ExactProblem(problem.plants[:1], problem.ref, problem.weight, problem.band_db, None)


def _digest(config: dict) -> str:
    """A sweep config's hash, as the sweep computes it (`SweepConfig.digest`)."""
    return hashlib.sha256(json.dumps(config, sort_keys=True).encode()).hexdigest()


def _verb_of(doc, sibling_manifest: dict | None, where: str) -> tuple[str | None, dict]:
    """The document's verb and the document to traverse (a sweep's results with its manifest's config)."""
    verb = doc.get("verb") if isinstance(doc, dict) else None
    if verb is None and isinstance(doc, dict) and "results" in doc and sibling_manifest is not None:
        if not isinstance(sibling_manifest, dict):
            raise InputError(f"{where}: its manifest.json is not an object")
        cfg = _get(sibling_manifest, "config", where)
        if doc.get("config_hash") != sibling_manifest.get("config_hash"):
            raise InputError(f"{where}: its config_hash is not its manifest.json's: the results of another sweep")
        if not isinstance(cfg, dict) or _digest(cfg) != sibling_manifest.get("config_hash"):
            raise InputError(f"{where}: its manifest.json's config does not hash to its config_hash (edited)")
        verb, doc = "sweep", {"config": cfg, "results": doc["results"], "problem": cfg}
    if verb not in ("evaluate", "optimize", "sweep"):
        raise InputError(f"{where}: not an optimize, evaluate or sweep result (verb {verb!r})"[:300])
    return verb, doc


def points_of(doc: dict, where: str, sibling_manifest: dict | None = None) -> list[ResultPoint]:
    """Every reported point of a result document (see the module docstring), after the document
    is held to its verb's schema (`check_result`): `InputError` names ``where`` and the field.

    Parameters
    ----------
    doc : dict
        The result document.
    where : str
        How errors name the document (its file).
    sibling_manifest : dict or None
        A sweep's ``manifest.json`` beside its ``results.json`` (None: none).

    Returns
    -------
    list of ResultPoint
        Every reported point.

    Raises
    ------
    InputError
        A document that breaks its verb's schema (`check_result`), naming ``where`` and the field.
    """
    verb, doc = _verb_of(doc, sibling_manifest, where)
    try:
        check_result(doc, verb)
    except InputError as e:
        raise InputError(f"{where}: {e}") from None
    return _points(doc, verb, where)


def _points(doc: dict, verb: str, where: str) -> list[ResultPoint]:
    """The points of a document of ``verb`` (its shape checked, or espijax's own output)."""
    if verb == "evaluate":
        echo = _get(doc, "problem", where)
        v = _variant(doc, where)
        pts = [ResultPoint(f"ESπ{v} evaluate (SISO)", v, _params(doc, where), doc, _problem(echo, where), {})]
        if isinstance(doc.get("miso"), dict):
            miso = doc["miso"]
            prob = _problem(echo, where, sensors=_get(miso, "sensors", where))
            pts.append(ResultPoint(f"ESπ{v} evaluate (MISO)", v, _params(doc, where), miso, prob, {}))
        if isinstance(doc.get("sampled"), dict):
            sm = doc["sampled"]
            prob = _problem(echo, where, sensors=_get(sm, "sensors", where), sampling=_get(sm, "sampling", where))
            pts.append(ResultPoint(f"ESπ{v} evaluate (sampled)", v, _params(doc, where), sm, prob, {}))
        return pts
    if verb == "optimize":
        echo = _get(doc, "problem", where)
        nominal = _problem(echo, where, sensors=echo.get("sensors"), sampling=echo.get("sampling"))
        pts = []
        if doc.get("plants") is not None:
            sampling = echo.get("sampling")
            robust = _problem(echo, where, sensors=echo.get("sensors"), plants=doc["plants"], sampling=sampling)
            for entry in _get(doc, "variants", where):
                v = _variant(entry, where)
                pts += _result_points(f"ESπ{v} robust", _get(entry, "robust", where), robust, where)
                pts += _result_points(f"ESπ{v} nominal", _get(entry, "nominal", where), nominal, where)
            return pts
        for r in _get(doc, "variants", where):
            pts += _result_points(f"ESπ{_variant(r, where)}", r, nominal, where)
        return pts
    cfg = _get(doc, "config", where)
    sensors, sampling = cfg.get("sensors"), cfg.get("sampling")  # a sweep's noise model (none: siso)
    prob = _problem(cfg, where, sensors=sensors, plants=cfg.get("plants"), sampling=sampling)
    pts = []
    for r in _get(doc, "results", where):
        pts += _result_points(f"ESπ{_variant(r, where)}", r, prob, where)
    return pts


def read_points(path: str, doc=None) -> list[ResultPoint]:
    """The points of a result file; a sweep's ``results.json`` reads its folder's ``manifest.json``.
    ``doc``: the file's document where the caller has read it already (`espijax._read.read_json`).

    Parameters
    ----------
    path : str
        The result file.
    doc : dict or None
        Its document, where already read (None: read here).

    Returns
    -------
    list of ResultPoint
        Every reported point with its claims and its exact problem.

    Raises
    ------
    InputError
        An unreadable file, a document that is not a result or breaks its schema.
    """
    p = Path(path)
    if doc is None:
        doc = read_json(p, label=path)  # a regular file, capped, shallow, no key twice
    manifest = None
    if isinstance(doc, dict) and "verb" not in doc and (p.parent / "manifest.json").exists():
        manifest = read_json(p.parent / "manifest.json")
    pts = points_of(doc, path, manifest)
    if not pts:
        raise InputError(f"{path}: no reported point to verify")
    return pts


def attach_proofs(doc: dict) -> list[tuple[ResultPoint, PointProof]]:
    """Prove every reported point of a document a verb is about to write, and write each
    point's ``proof`` block into it (the same traversal `espijax verify` reads back).

    Parameters
    ----------
    doc : dict
        An optimize, evaluate or sweep document (changed in place: each point gets its ``proof`` block).

    Returns
    -------
    list of tuple of ResultPoint, PointProof
        Each point and its proof, in the document's order.

    Raises
    ------
    InputError
        A document that is not of a known verb.
    """
    verb, doc = _verb_of(doc, None, "output")
    points = _points(doc, verb, "output")
    proofs = prove_points(points)
    for pt, proof in zip(points, proofs, strict=True):
        pt.fields["proof"] = proof_json(proof)
    return list(zip(points, proofs, strict=True))
