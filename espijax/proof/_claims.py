"""Claims of a result file, re-proven: what `espijax verify` checks.

A result point claims, through its fields:

- ``stable``: the closed loop is stable (or not);
- ``hinf``: the value of ‖·‖∞ ("inf" for an unstable or improper loop);
- ``impedance_margin_db`` ≤ 0: every thesis-grid point inside the band (> 0: one outside);
- ``impedance_margin_continuous_db`` ≤ 0: the band holds on all of [0.1, 1000] rad/s;
- ``certified``: stable, grid band inside and a finite ‖·‖∞;
- a ``proof`` block: the verdicts written with the point.

Each claim is **proven**, **refuted** or **undecided**. A claimed ‖·‖∞ is proven when it
lies in the proven enclosure widened by `CLAIM_RTOL` (the float peak search's value is
accurate to about 1e-13 relative; the enclosure is 1e-10 wide).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from decimal import ROUND_CEILING, ROUND_FLOOR, Context, Decimal

from ._prove import PointProof, prove_point

#: relative tolerance of a claimed ‖·‖∞ against the proven enclosure
CLAIM_RTOL = 1e-9


@dataclass(frozen=True)
class Verdict:
    """One claim of one point: ``status`` is "proven", "refuted" or "undecided".

    Parameters
    ----------
    point : str
        The point's label (``ESπ2 optimum``).
    claim : str
        The claim checked (``stable``, ``hinf``, ...).
    status : str
        "proven", "refuted" or "undecided".
    detail : str
        What was proven, in words.

    Raises
    ------
    Nothing.
    """

    point: str
    claim: str
    status: str
    detail: str

    def to_json(self) -> dict:
        return {"point": self.point, "claim": self.claim, "status": self.status, "detail": self.detail}


def _number(x) -> float | None:
    """A JSON number by the espijax number policy ("inf", "-inf" strings; null: absent)."""
    if x is None or isinstance(x, bool):
        return None
    if isinstance(x, str):
        return {"inf": math.inf, "-inf": -math.inf}.get(x)
    return float(x)


def _verdict(point: str, claim: str, claimed, proven, detail: str) -> Verdict:
    if proven is None:
        return Verdict(point, claim, "undecided", detail)
    return Verdict(point, claim, "proven" if claimed == proven else "refuted", detail)


def _hinf_verdict(point: str, claimed: float, proof: PointProof) -> Verdict:
    enc = proof.hinf
    if enc is None:  # unstable: the objective is ∞ by definition
        ok = claimed == math.inf
        return Verdict(point, "hinf", "proven" if ok else "refuted", f"claimed {claimed!r}; the loop is unstable: ∞")
    where = f"claimed {claimed!r}; proven ‖·‖∞ ∈ [{enc.lo!r}, {enc.hi!r}]"
    if not enc.proven:
        if claimed < enc.lo * (1 - CLAIM_RTOL):
            return Verdict(point, "hinf", "refuted", where + " (below the proven lower bound)")
        return Verdict(point, "hinf", "undecided", where + " (the upper bound could not be proven)")
    if claimed < enc.lo * (1 - CLAIM_RTOL):
        return Verdict(point, "hinf", "refuted", where + " (below the true norm)")
    if claimed > enc.hi * (1 + CLAIM_RTOL):
        return Verdict(point, "hinf", "refuted", where + " (above the true norm)")
    return Verdict(point, "hinf", "proven", where)


def _band_word(inside: bool | None) -> str:
    return {True: "inside", False: "outside", None: "undecided"}[inside]


def check_point(label: str, fields: dict, proof: PointProof) -> list[Verdict]:
    """The verdicts on the claims in ``fields`` (a point of a result file) against ``proof``.

    Parameters
    ----------
    label : str
        The point's label.
    fields : dict
        The point's object in the document (its claims).
    proof : PointProof
        Its proof.

    Returns
    -------
    list of Verdict
        One per claim present.

    Raises
    ------
    Nothing.
    """
    out = []
    if isinstance(fields.get("stable"), bool):
        out.append(_verdict(label, "stable", fields["stable"], proof.stable, f"Routh–Hurwitz: {_stability(proof)}"))
    hinf = _number(fields.get("hinf"))
    if hinf is not None:
        out.append(_hinf_verdict(label, hinf, proof))
    for claim, key, inside, where in (
        ("grid band", "impedance_margin_db", proof.grid_band_inside, _grid_where(proof)),
        ("continuous band", "impedance_margin_continuous_db", proof.continuous_band_inside, _continuous_where(proof)),
    ):
        margin = _number(fields.get(key))
        if margin is not None and not math.isnan(margin):
            said = "inside" if margin <= 0 else "outside"
            detail = f"claimed {said} (margin {margin!r} dB); proven {_band_word(inside)}{where}"
            out.append(_verdict(label, claim, margin <= 0, inside, detail))
    if isinstance(fields.get("certified"), bool):
        proven = proof.certified if proof.grid_band_inside is not None or not proof.stable else None
        detail = f"claimed {fields['certified']}; proven {'undecided' if proven is None else proven}"
        out.append(
            _verdict(
                label, "certified", fields["certified"], proven, detail + " (stable, grid band inside, finite ‖·‖∞)"
            )
        )
    if isinstance(fields.get("proof"), dict):
        out += _check_proof_block(label, fields["proof"], proof)
    return out


#: the figures of a point (JSON keys) that rest on each claim the proof decides
_CLAIM_FIGURES = {
    "stable": (
        "stable",
        "hinf",
        "peak_frequency",
        "max_pole_real",
        "min_pole_damping",
        "ms_db",
        "ms_frequency",
        "mt_db",
        "mt_frequency",
    ),
    "hinf": ("hinf", "peak_frequency"),
    "grid band": ("impedance_margin_db",),
    "continuous band": ("impedance_margin_continuous_db", "impedance_margin_frequency"),
    "certified": (),
}


def exact_stands(label: str, fields: dict, proof: PointProof) -> dict:
    """``fields`` (an evaluated point, JSON) with one verdict: the exact result stands.

    Where float64 could not compute a figure (``fields["float64"]["unresolved"]``, the reason
    beside it) or a float figure contradicts the proof (a refuted claim of `check_point`), the
    figure is ``null`` and named in ``float64.unresolved`` with the reason, and the verdicts
    ``stable``, ``feasible`` (the grid band) and ``certified`` are the proof's. A point float64
    resolves, and the proof confirms, comes back unchanged.

    Parameters
    ----------
    label : str
        The point's label.
    fields : dict
        The evaluated point (JSON).
    proof : PointProof
        Its proof.

    Returns
    -------
    dict
        ``fields`` itself where nothing is unresolved or refuted, else a copy with those figures null, named
        in ``float64.unresolved``, and the verdicts set from the proof.

    Raises
    ------
    Nothing.
    """
    f64 = fields.get("float64") or {}
    unresolved = list(f64.get("unresolved") or [])
    reasons = [f64["reason"]] if f64.get("reason") else []
    refuted = [v for v in check_point(label, fields, proof) if v.status == "refuted" and v.claim in _CLAIM_FIGURES]
    for v in refuted:
        unresolved += [k for k in _CLAIM_FIGURES[v.claim] if k not in unresolved]
    if refuted:
        claims = ", ".join(v.claim for v in refuted)
        reasons.append(f"float64's {claims} contradicted by the exact proof ({refuted[0].detail})")
    if not unresolved and not refuted:
        return fields
    out = {**fields, **{k: None for k in unresolved}}
    out["stable"] = proof.stable
    out["feasible"] = proof.grid_band_inside
    out["certified"] = proof.certified
    out["float64"] = {
        "resolved": False,
        "unresolved": unresolved,
        "reason": "; ".join(reasons),
        "verdicts": "exact proof",
    }
    return out


def _check_proof_block(label: str, block: dict, proof: PointProof) -> list[Verdict]:
    """A written proof block must say what the proof says now."""
    fresh = proof_json(proof)
    out = []
    for key in ("stable", "grid_band", "continuous_band"):
        if key in block:
            ok = block[key] == fresh[key]
            out.append(
                Verdict(
                    label, f"proof.{key}", "proven" if ok else "refuted", f"written {block[key]!r}, now {fresh[key]!r}"
                )
            )
    if "hinf_enclosure" in block and fresh["hinf_enclosure"] is not None and block["hinf_enclosure"] is not None:
        lo, hi = (_number(x) for x in block["hinf_enclosure"])
        new_lo, new_hi = (_number(x) for x in fresh["hinf_enclosure"])
        ok = lo <= new_hi * (1 + CLAIM_RTOL) and new_lo <= hi * (1 + CLAIM_RTOL)
        out.append(
            Verdict(
                label,
                "proof.hinf_enclosure",
                "proven" if ok else "refuted",
                f"written [{lo!r}, {hi!r}], now [{new_lo!r}, {new_hi!r}]",
            )
        )
    return out


def _stability(proof: PointProof) -> str:
    bad = [lp.stability for lp in proof.loops if not lp.stability.stable]
    if not bad:
        return f"every root of χ in the open left half plane ({len(proof.loops)} plant(s))"
    s = bad[0]
    n = (
        "a zero in the first column"
        if s.right_half_plane_roots is None
        else "a root at z = -1 (the sampled loop's χ in w below its formal degree)"
        if s.right_half_plane_roots == 0
        else f"{s.right_half_plane_roots} root(s) with Re ≥ 0"
    )
    root = f", a real root in {_interval(*s.real_root, 6, outward=True)}" if s.real_root else ""
    return f"unstable: {n}{root}"


def _grid_where(proof: PointProof) -> str:
    for lp in proof.loops:
        f, w = lp.grid_band.first_outside, lp.grid_band.worst_outside
        if f:
            return (
                f" (first at ω = {f[0]:g} rad/s, {f[2]} side, excess {f[1]:.3g} dB; "
                f"largest at ω = {w[0]:g} rad/s, {w[1]:.6g} dB)"
            )
    return ""


def _continuous_where(proof: PointProof) -> str:
    for lp in proof.loops:
        cb = lp.continuous_band
        if cb.inside is False:
            return f" (on ω ∈ {_interval(*cb.outside_on, 9, outward=False)} rad/s, {cb.side} side)"
    return ""


def proof_json(proof: PointProof) -> dict:
    """The ``proof`` block of a point in a result file (floats by the JSON number policy).

    Parameters
    ----------
    proof : PointProof
        The proof.

    Returns
    -------
    dict
        ``method``, ``stable``, ``stability``, ``hinf_enclosure``, ``hinf_upper_bound_proven``,
        ``hinf_witness_frequency``, ``grid_band`` (inside, outside, undecided) with its first and worst point
        outside, ``continuous_band`` and the rest of the block.

    Raises
    ------
    Nothing.
    """
    enc = proof.hinf
    grid = next((lp.grid_band for lp in proof.loops if lp.grid_band.first_outside), None)
    cont = next((lp.continuous_band for lp in proof.loops if lp.continuous_band.inside is False), None)
    return {
        "method": "exact rational arithmetic (espijax.proof)",
        "stable": proof.stable,
        "stability": _stability(proof),
        "hinf_enclosure": None if enc is None else [enc.lo, enc.hi],
        "hinf_upper_bound_proven": None if enc is None else enc.proven,
        "hinf_witness_frequency": None if enc is None else enc.witness,
        "grid_band": _band_word(proof.grid_band_inside),
        "grid_band_first_outside": None if grid is None else _outside_json(grid.first_outside),
        "grid_band_worst_outside": None if grid is None else _outside_json(grid.worst_outside),
        "continuous_band": _band_word(proof.continuous_band_inside),
        "continuous_band_outside_on": None if cont is None else list(cont.outside_on),
        "certified": proof.certified,
    }


def _outside_json(o: tuple[float, float, str]) -> dict:
    return {"frequency": o[0], "excess_db": o[1], "side": o[2]}


def _interval(lo: float, hi: float, digits: int, outward: bool) -> str:
    """``[lo, hi]`` in ``digits`` significant digits, each end rounded the safe way: the printed
    interval holds [lo, hi] (``outward``: an enclosure, a root's bracket) or lies inside it (a
    proven-outside interval), so the printed claim is as true as the proven one. Inward, a few more
    digits are taken where the interval is narrower than the last one."""
    while True:
        a, b = _directed(lo, digits, up=not outward), _directed(hi, digits, up=outward)
        if outward or digits >= 15 or float(a) <= float(b):
            return f"[{a}, {b}]"
        digits += 1


def _directed(x: float, digits: int, up: bool) -> str:
    """x in ``digits`` (≤ 15) significant digits, rounded toward +∞ (``up``) or -∞, as ``:g`` writes it."""
    if not math.isfinite(x):
        return f"{x:g}"
    rounded = Context(prec=digits, rounding=ROUND_CEILING if up else ROUND_FLOOR).plus(Decimal(x))
    return f"{float(rounded):.{digits}g}"  # the float nearest a ≤15-digit decimal prints as that decimal


def proof_line(proof: PointProof) -> str:
    """The proof of a point in one line of text.

    Parameters
    ----------
    proof : PointProof
        The proof.

    Returns
    -------
    str
        E.g. "stable, ‖·‖∞ ∈ [3.79025107252, 3.79025107289], grid band inside, continuous band outside (...)".

    Raises
    ------
    Nothing.
    """
    enc = proof.hinf
    stable = "stable" if proof.stable else "UNSTABLE"
    hinf = "‖·‖∞ = ∞ (unstable)" if enc is None else f"‖·‖∞ ∈ {_interval(enc.lo, enc.hi, 12, outward=True)}"
    if enc is not None and not enc.proven:
        hinf += " (upper bound not proven)"
    grid = f"grid band {_band_word(proof.grid_band_inside)}{_grid_where(proof)}"
    cont = f"continuous band {_band_word(proof.continuous_band_inside)}{_continuous_where(proof)}"
    return f"proof (exact): {stable}, {hinf}, {grid}, {cont}"


def prove_points(points) -> list[PointProof]:
    """`prove_point` of each `ResultPoint`; a point met twice (the optimum is also its first distinct
    optimum) is proven once.

    Parameters
    ----------
    points : sequence of ResultPoint
        The points (`points_of`, `read_points`).

    Returns
    -------
    list of PointProof
        One per point, in order.

    Raises
    ------
    InputError
        A point whose parameters are missing or not finite.
    """
    cache: dict = {}
    out = []
    for pt in points:
        key = (pt.variant, tuple(sorted((k, v) for k, v in pt.params.items() if v is not None)), id(pt.problem))
        if key not in cache:
            cache[key] = prove_point(pt.variant, pt.params, pt.problem)
        out.append(cache[key])
    return out


def verify_points(points) -> list[Verdict]:
    """Re-prove each `ResultPoint` and check its claims (its fields and the claims its place implies).

    A point with no claim to check gets an "undecided" verdict (claim ``claims``): a point, or a
    document, with nothing checked is never reported as proven.

    Parameters
    ----------
    points : sequence of ResultPoint
        The points of a document.

    Returns
    -------
    list of Verdict
        One per claim, in order.

    Raises
    ------
    InputError
        A point whose parameters are missing or not finite.
    """
    out = []
    for pt, proof in zip(points, prove_points(points), strict=True):
        verdicts = check_point(pt.label, {**pt.fields, **pt.implied}, proof)  # a point's place is not overridden
        out += verdicts or [Verdict(pt.label, "claims", "undecided", "the point makes no claim to check: not proven")]
    return out
