"""One verdict where float64 and the exact proof disagree (issue 33, item 1).

Tiny and huge parameters of every variant: float64 loses poles near the axis and peaks of badly
scaled polynomials there, the exact proof (rational arithmetic, independent of the JAX code) does
not. The reference of every assertion is the proof block of the same document: the verdicts must be
the proof's, a float figure that is given must agree with it, and a figure float64 cannot compute is
null (named, with the reason), never a made-up ``inf``.
"""

from __future__ import annotations

import json
import math

import pytest

import espijax as ej

# (variant, thesis parameter, value): the extremes of every parameter of every variant. The values
# are where today's float figures contradicted the proof (1e-300, 1e-100, 1e100) or sat on the edge
# of float64's resolution (1e-20: a pole at -5e-22 rad/s), plus 1e20 where float64 still resolves.
REGISTRY = [
    (v, name, value)
    for v in (1, 2, 3, 4)
    for name in ej.THESIS_NAMES[v]
    for value in (1e-300, 1e-100, 1e-20, 1e20, 1e100)
    # ESπ2's X and ESπ4's Km at 1e100: the proof's enclosure search alone takes ~6 s there
    if not (value == 1e100 and (v, name) in ((2, "X"), (4, "Km")))
]


def cli(capsys, *args):
    from espijax.cli import main

    code = main(list(args))
    out = capsys.readouterr()
    return code, out.out, out.err


def _evaluate(capsys, v, name, value, *extra):
    return cli(capsys, "evaluate", "--variant", str(v), "--param", f"{name}={value!r}", *extra)


def _num(x):
    return {"inf": math.inf, "-inf": -math.inf}.get(x, x) if isinstance(x, str) else x


@pytest.mark.parametrize(("v", "name", "value"), REGISTRY, ids=[f"esp{v}-{n}={x:g}" for v, n, x in REGISTRY])
def test_the_json_carries_one_verdict_the_proof_s(capsys, v, name, value):
    code, out, err = _evaluate(capsys, v, name, value, "--json")
    if code == 1:  # coefficients beyond float64: refused as a numerical failure, no figures at all
        assert "overflow float64" in err
        return
    assert code == 0, err
    doc = json.loads(out)
    proof, f64 = doc["proof"], doc["float64"]
    # the verdicts are the proof's
    assert doc["stable"] is proof["stable"]
    assert doc["certified"] is proof["certified"]
    if proof["grid_band"] != "undecided":
        assert doc["feasible"] is (proof["grid_band"] == "inside")
    # what float64 cannot compute is null, named, with the reason (stable: the proof's verdict)
    for key in set(f64["unresolved"]) - {"stable"}:
        assert doc[key] is None, key
    assert f64["resolved"] is (not f64["unresolved"])
    assert bool(f64["reason"]) is (not f64["resolved"])
    # every figure that is given agrees with the proof
    enc = proof["hinf_enclosure"]
    if doc["hinf"] is not None and enc is not None:
        lo, hi = (_num(x) for x in enc)
        assert lo * (1 - ej.CLAIM_RTOL) <= _num(doc["hinf"]) <= hi * (1 + ej.CLAIM_RTOL), (doc["hinf"], enc)
    if proof["stable"]:  # a stable loop has finite ‖S‖∞, ‖T‖∞: never "inf"
        assert doc["ms_db"] != "inf" and doc["mt_db"] != "inf"
        if enc is not None and math.isfinite(_num(enc[1])):
            assert doc["hinf"] != "inf"
    for key, band in (("impedance_margin_db", "grid_band"), ("impedance_margin_continuous_db", "continuous_band")):
        if doc[key] is not None and proof[band] != "undecided":
            assert (_num(doc[key]) <= 0) is (proof[band] == "inside"), (key, doc[key], proof[band])


def test_km_1e_300_text_says_float64_cannot_resolve_it_and_gives_the_proof_s_verdict(capsys):
    """The issue's example: ESπ3 with Km = 1e-300 printed ``stable no``, ``‖·‖∞ inf`` and ``proof: stable``."""
    code, out, err = _evaluate(capsys, 3, "Km", 1e-300)
    assert code == 0, err
    rows = {line[:33].strip(): line[33:].strip() for line in out.splitlines()}
    assert rows["stable"] == "yes (exact proof)"
    assert rows["‖[w_N N, D]‖∞"] == "not computable in float64"
    assert "inf" not in rows["M_S"] and "inf" not in rows["M_T"]
    assert rows["float64"].startswith("cannot resolve this point:") and "imaginary axis" in rows["float64"]
    assert rows["proof"].startswith("stable, ‖·‖∞ ∈ [3.61297661848, 3.61297661884]")


def test_the_document_with_the_exact_verdicts_verifies(capsys, tmp_path):
    """`espijax verify` re-proves what the document now claims: every claim proven."""
    code, out, err = _evaluate(capsys, 2, "m", 1e100, "--json")
    assert code == 0, err
    path = tmp_path / "e.json"
    path.write_text(out)
    assert all(vd.status == "proven" for vd in ej.verify_file(str(path)))


def test_the_api_names_what_float64_cannot_compute():
    """`ej.evaluate` has no proof: ``stable`` is None and the figures NaN there, with the reason."""
    th = ej.thesis_vector(3, {"Km": 1e-300})
    ev = ej.evaluate(3, ej.from_thesis(3, th))
    assert ev.stable is None and not ev.certified
    assert math.isnan(ev.hinf) and {"stable", "hinf", "ms_db", "mt_db"} <= set(ev.unresolved)
    assert "imaginary axis" in ev.float64_reason
    assert json.loads(ej.dumps(ev.to_json()))["hinf"] is None
    # Km = 1e-100: a first-column entry 8.8e-83 of the largest; ESπ2 X = 1e-100: the band search
    # found less than the grid points (a continuous excess of -5.995 dB below a grid excess of +3.35 dB)
    assert ej.evaluate(3, ej.from_thesis(3, ej.thesis_vector(3, {"Km": 1e-100}))).stable is None
    lost = ej.evaluate(2, ej.from_thesis(2, ej.thesis_vector(2, {"X": 1e-100})))
    assert "impedance_margin_continuous_db" in lost.unresolved and math.isnan(lost.impedance_margin_continuous_db)
    # a well-posed point (Table 4.1's ESπ3) is resolved and untouched
    ok = ej.evaluate(3, ej.from_thesis(3, ej.thesis_vector(3, ej.TABLE_4_1[3])))
    assert ok.unresolved == () and ok.float64_reason is None and ok.stable is True and math.isfinite(ok.hinf)


def test_the_proof_encloses_a_norm_beyond_float64_s_squares():
    """‖·‖∞ ≈ 3.2e299 (ESπ1, X = 1e300): its square is beyond float64; the enclosure used to overflow."""
    prob = ej.ExactProblem.of((1.0, 0.598, 374.0), (200.0, 0.7), (150.0, 100.0), 6.0)
    c = ej.from_thesis(1, ej.thesis_vector(1, {"X": 1e300}))
    enc = ej.prove_point(1, ej.physical_dict(1, c), prob).hinf
    assert enc.proven and 3.19e299 < enc.lo <= enc.hi < 3.2e299
