"""The proof stage (`espijax.proof`) against independent references: numpy's roots (Routh and
Sturm counts), the 50-digit mpmath models of `reference.py` (loops, H∞, the band), the
network poles of the substitution model, and hand-made claims that must be refused."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from fractions import Fraction

import mpmath as mp
import numpy as np
import pytest
from conftest import CASES, STABLE_CASES, case_params
from hypothesis import given, settings
from hypothesis import strategies as st
from reference import miso_linear_solve, objective_gain, objective_peak, three_dof
from test_fuzz import independent_poles

import espijax as ej
from espijax.proof import (
    ExactProblem,
    check_point,
    count_roots,
    exact_miso_loop,
    exact_siso_loop,
    is_hurwitz_exact,
    isolate_roots,
    proof_line,
    prove_point,
    right_half_plane_roots,
)

PLANT = (1.0, 0.598, 374.0)
DEFAULT = ExactProblem.of(PLANT, (200.0, 0.7), (150.0, 100.0), 6.0)
EXACT_PLANT = tuple(map(Fraction, PLANT))
EXACT_REF = (Fraction(200.0), Fraction(0.7))
EXACT_WEIGHT = (Fraction(150.0), Fraction(100.0))
OMEGAS = (0.3, 7.0, 41.5, 180.0, 2.5e3)

#: the certified ESπ2 optimum of `espijax optimize --variant 2` (seed 0), free-set floats as printed
ESPI2_OPTIMUM = {
    "Kq": 273.54689996474536,
    "Km": 743.8706460663054,
    "Dq": 23.15495463029243,
    "Deta": 8.972999498495472,
    "m": 0.39091343962765435,
}
#: what Nelder–Mead finds on a frequency-sampled ‖[w_N N, D]‖ (blind to stability) with the band as a
#: penalty, started at X = -1.5, m/M = -0.05: X = -1.17845867, m/M = -1.40262323, "objective" 3.599
NEGATIVE_X, NEGATIVE_M = -1.17845867, -1.40262323


def exact(params):
    return {k: Fraction(params[k]) for k in ("Kq", "Km", "Dq", "Deta", "m")}


def value(p, x):
    return sum(Fraction(c) * x**k for k, c in enumerate(p))


def mp_ratio(pair, omega):
    """An exact ratio of polynomials in x = ω², evaluated at a float ω (exact, then to mpmath)."""
    x = Fraction(omega) ** 2
    r = value(pair[0], x) / value(pair[1], x)
    return mp.mpf(r.numerator) / r.denominator


def mp_z_over_zv_abs2(variant, params, omega):
    omega = mp.mpf(omega)
    s = mp.mpc(0, omega)
    Dv2 = 4 * mp.mpf(0.7) ** 2 * 200
    zv_abs2 = abs(s**2 + 200) ** 2 / omega**2 + Dv2  # |M s² + D_V s + K_V|²/ω² with M = 1, s = jω
    return abs(three_dof(variant, params, s)["Z"]) ** 2 / zv_abs2


# ---- the exact toolkit ----


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.floats(-4, 4), st.floats(0, 4)), min_size=1, max_size=4))
def test_routh_counts_the_right_half_plane_roots_that_numpy_finds(pairs):
    # roots at least 0.05 from the imaginary axis, so numpy's roots decide the sign surely
    roots = []
    for re, im in pairs:
        re = math.copysign(max(abs(re), 0.05), re)
        roots += [complex(re, im), complex(re, -im)] if im > 0.05 else [complex(re, 0.0)]
    coeffs = np.real(np.poly(roots))[::-1]  # ascending, float: the exact polynomial is these floats
    p = tuple(Fraction(float(c)) for c in coeffs)
    expected = int(np.sum(np.roots(coeffs[::-1]).real > 0))
    assert is_hurwitz_exact(p) == (expected == 0)
    # a zero in Routh's first column stops the count; it only happens where p is not Hurwitz
    rhp = right_half_plane_roots(p)
    assert rhp == expected if rhp is not None else expected > 0


def from_roots(roots, base=(Fraction(1),)):
    """``base(x) · Π (x - r)`` over ``roots`` (repeat a root for its multiplicity), ascending coefficients."""
    p = tuple(base)
    for r in roots:
        p = tuple((p[k - 1] if k else 0) - r * (p[k] if k < len(p) else 0) for k in range(len(p) + 1))
    return p


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.fractions(-20, 20, max_denominator=50), min_size=1, max_size=7),
    st.fractions(-25, 25, max_denominator=7),
    st.fractions(0, 30, max_denominator=7),
)
def test_sturm_counts_the_distinct_real_roots_in_an_interval(roots, a, width):
    # p = Π (x - r_i)² (x² + 1): double roots and a complex pair, so the count is of distinct roots
    p = from_roots([r for r in roots for _ in range(2)], base=(Fraction(1), Fraction(0), Fraction(1)))
    b = a + width
    assert count_roots(p, a, b) == len({r for r in roots if a < r <= b})


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.fractions(-20, 20, max_denominator=50), min_size=1, max_size=6, unique=True),
    st.lists(st.integers(1, 3), min_size=7, max_size=7),
    st.fractions(-25, 25, max_denominator=7),
    st.fractions(0, 30, max_denominator=7),
    st.sampled_from([Fraction(1, 10**9), Fraction(1, 1000), Fraction(1, 3), Fraction(100)]),
    st.sampled_from(["none", "a", "midpoint", "b"]),
)
def test_isolated_root_intervals_each_hold_one_root_and_are_narrow(roots, multiplicity, a, length, width, extra):
    # p = Π (x - r_i)^m_i (x² + 1), with a root drawn on a, on b or on the midpoint of (a, b]:
    # each interval (lo, hi] holds exactly one distinct r_i of (a, b], in order
    b = a + length
    roots += {"none": [], "a": [a], "midpoint": [a + length / 2], "b": [b]}[extra]
    repeated = [r for r, m in zip(roots, multiplicity, strict=False) for _ in range(m)]
    p = from_roots(repeated, base=(Fraction(1), Fraction(0), Fraction(1)))
    inside = sorted({r for r in roots if a < r <= b})
    intervals = isolate_roots(p, a, b, width)
    assert len(intervals) == len(inside)
    for (lo, hi), r in zip(intervals, inside, strict=True):  # sorted, so the k-th holds the k-th root
        assert a <= lo < r <= hi <= b and hi - lo <= width
    assert all(h1 <= l2 for (_, h1), (l2, _) in zip(intervals, intervals[1:], strict=False))  # disjoint


@pytest.mark.parametrize("sign", [1, -1])
def test_roots_over_twenty_decades_are_isolated_from_a_loose_bound(sign):
    # roots at ±1e-9 ... ±1e11 (as ω² spreads over the thesis's 1e-3 ... 1e7 rad/s), some double,
    # from the interval (0, 2^200] (or its mirror): each interval, 1e-12 wide, holds its own root
    roots = [sign * Fraction(10) ** k for k in range(-9, 12, 2)] + [sign * Fraction(3, 7)]
    p = from_roots([r for i, r in enumerate(roots) for _ in range(1 + i % 2)])
    a, b = (Fraction(0), Fraction(2) ** 200) if sign > 0 else (-(Fraction(2) ** 200), Fraction(0))
    intervals = isolate_roots(p, a, b, Fraction(1, 10**12))
    assert len(intervals) == len(roots)
    for (lo, hi), r in zip(intervals, sorted(roots), strict=True):
        assert lo < r <= hi and hi - lo <= Fraction(1, 10**12)


# ---- the exact loops against the 50-digit models ----


@case_params(CASES)
def test_exact_siso_loop_matches_the_50_digit_thesis_chain(name, variant, params):
    lp = exact_siso_loop(variant, exact(params), EXACT_PLANT, EXACT_REF, EXACT_WEIGHT)
    for w in OMEGAS:
        ref_sigma2 = objective_gain(variant, params, w) ** 2
        # the exact loop is exact and the reference carries 50 digits: agreement to 1e-35 (not 1e-16)
        assert abs(mp_ratio(lp.objective, w) / ref_sigma2 - 1) < mp.mpf(10) ** -35, w
        assert abs(mp_ratio(lp.band, w) / mp_z_over_zv_abs2(variant, params, w) - 1) < mp.mpf(10) ** -35, w


MISO_SENSORS = [
    {},
    {"observer_gain": 100.0},
    {"observer_gain": 50.0, "derivative_corner": 300.0, "velocity_corner": 2000.0},
]


@pytest.mark.parametrize("sensors", MISO_SENSORS, ids=["sensor", "observer", "all"])
@case_params([c for c in CASES if c[0] in ("espi0-thesis", "espi2-table41", "espi3-random0", "espi4-fig41")])
def test_exact_miso_loop_matches_the_50_digit_linear_solve(name, variant, params, sensors):
    lp = exact_miso_loop(variant, exact(params), EXACT_PLANT, EXACT_REF, EXACT_WEIGHT, dict(sensors))
    ref = miso_linear_solve(variant, params, OMEGAS, **sensors)
    for k, w in enumerate(OMEGAS):
        wn2 = 150.0**2 / abs(complex(0, w) + 100.0) ** 6
        sigma2 = wn2 * (abs(ref["u_nq"][k]) ** 2 + abs(ref["u_ntheta"][k]) ** 2) + abs(ref["u_tau"][k]) ** 2
        # the reference is rounded to complex128 on return: 1e-11 covers its rounding and conditioning
        assert float(mp_ratio(lp.objective, w)) == pytest.approx(sigma2, rel=1e-11), w
        zv2 = abs((complex(0, w) ** 2 + 2 * 0.7 * math.sqrt(200.0) * complex(0, w) + 200.0) / complex(0, w)) ** 2
        assert float(mp_ratio(lp.band, w)) == pytest.approx(abs(ref["Z"][k]) ** 2 / zv2, rel=1e-11), w


def network_poles(variant, params):
    """Poles of the substitution model; ESπ0 (link spring K_q and damper D_q to the ground, no
    virtual coordinate) written here, ESπ1-4 from the fuzz test's network."""
    if variant:
        return independent_poles(variant, [params[k] for k in ("Kq", "Km", "Dq", "Deta", "m")], PLANT)
    M, B, K = PLANT
    A = np.block(
        [
            [np.zeros((2, 2)), np.eye(2)],
            [
                -np.array([[(K + params["Kq"]) / M, -K / M], [-K / B, K / B]]),
                -np.diag([params["Dq"] / M, params["Deta"] / B]),
            ],
        ]
    )
    return np.linalg.eigvals(A)


@case_params(CASES)
def test_stability_proof_agrees_with_the_network_poles(name, variant, params):
    proof = prove_point(variant, params, DEFAULT)
    poles = network_poles(variant, params)
    assert proof.stable == bool(np.max(poles.real) < 0), np.max(poles.real)


# ---- the H∞ enclosure ----


@case_params(STABLE_CASES)
def test_enclosure_contains_the_50_digit_norm_and_is_1e_10_wide(name, variant, params):
    enc = prove_point(variant, params, DEFAULT).hinf
    ref, _ = objective_peak(variant, params)
    assert enc.proven
    lo2 = mp.mpf(enc.lo_squared.numerator) / enc.lo_squared.denominator
    hi2 = mp.mpf(enc.hi_squared.numerator) / enc.hi_squared.denominator
    # the reference is a maximum found by search, so it may sit *below* the true norm by its
    # search error (~1e-30): it must not exceed the proven upper bound, nor fall below lo by more
    assert ref**2 <= hi2
    assert ref**2 >= lo2 * (1 - mp.mpf(10) ** -25)
    assert enc.hi / enc.lo - 1 <= 1e-10
    assert enc.lo <= float(ref) <= enc.hi


def test_espi0_objective_is_improper_and_its_enclosure_infinite():
    name, variant, params = CASES[0]
    assert variant == 0
    enc = prove_point(variant, params, DEFAULT).hinf
    assert enc.lo == enc.hi == math.inf and enc.proven
    assert objective_gain(variant, params, 1e6) > objective_gain(variant, params, 1e4) * 50  # grows like ω²


def test_a_claimed_norm_below_or_above_the_true_one_is_refused():
    name, variant, params = next(c for c in CASES if c[0] == "espi2-table41")
    proof = prove_point(variant, params, DEFAULT)
    ref = float(objective_peak(variant, params)[0])
    status = lambda g: check_point("p", {"hinf": g}, proof)[0].status  # noqa: E731
    assert status(ref) == "proven"
    assert status(ref * (1 + 1e-12)) == "proven"  # float rounding of a correct claim
    assert status(ref * (1 - 1e-7)) == "refuted"  # below the true norm
    assert status(ref * (1 + 1e-7)) == "refuted"  # above it
    assert status(math.inf) == "refuted"


# ---- stability: the unstable optimum of an unconstrained optimiser ----


def test_the_unstable_negative_x_and_m_optimum_is_proven_unstable():
    Kv, M = 200.0, 1.0
    Kq, Km = Kv * (NEGATIVE_X + 1) / NEGATIVE_X, Kv * (NEGATIVE_X + 1)  # (3.30), (3.31)
    params = {"Kq": Kq, "Km": Km, "Dq": 0.7 * 2 * math.sqrt(Kq * M), "Deta": 0.3 * 2 * math.sqrt(374.0 * 0.598)}
    params["m"] = NEGATIVE_M * M
    poles = independent_poles(2, [params[k] for k in ("Kq", "Km", "Dq", "Deta", "m")], PLANT)
    worst = poles[np.argmax(poles.real)]
    assert worst.real == pytest.approx(4.93, abs=0.01)  # the network model's pole pair at +4.93 ± 2.76j
    proof = prove_point(2, params, DEFAULT)
    assert not proof.stable and proof.loops[0].stability.right_half_plane_roots == 2
    claims = {"stable": True, "hinf": 3.599243478376, "certified": True}
    verdicts = {v.claim: v.status for v in check_point("negative", claims, proof)}
    assert verdicts == {"stable": "refuted", "hinf": "refuted", "certified": "refuted"}


#: the certified optima of `espijax optimize --variant all` (seed 0) as printed: their continuous bands
#: are proven outside on an interval (Section 4.2: the grid hides a dip between its points)
PRINTED_OPTIMA = [
    (1, {"X": 5.398030568791927}),
    (2, {"X": 2.7193532303315426, "m": 0.3909134396276584}),
    (3, {"Km": 1154.6430160326865}),
    (4, {"Km": 801.6539623533926, "m": 0.22148136475028982}),
]


@pytest.mark.parametrize("variant,named", PRINTED_OPTIMA, ids=[f"espi{v}" for v, _ in PRINTED_OPTIMA])
def test_the_printed_proof_line_rounds_each_bound_the_way_that_keeps_it_true(variant, named):
    """The enclosure printed holds the proven one (lo down, hi up) and the proven-outside interval
    printed lies inside the proven one (start up, end down), each within one unit of its last digit."""
    import re  # here: the module's Routh test names its loop variable `re`

    c = ej.from_thesis(variant, ej.thesis_vector(variant, named))
    proof = prove_point(variant, {k: float(getattr(c, k)) for k in ("Kq", "Km", "Dq", "Deta", "m")}, DEFAULT)
    line = proof_line(proof)
    lo, hi = map(Fraction, re.search(r"‖·‖∞ ∈ \[([^,]+), ([^\]]+)\]", line).groups())
    enc = proof.hinf
    assert lo <= Fraction(enc.lo) and Fraction(enc.hi) <= hi, line
    assert Fraction(enc.lo) - lo < lo * Fraction(1, 10**11) and hi - Fraction(enc.hi) < hi * Fraction(1, 10**11)
    band = proof.loops[0].continuous_band
    assert band.inside is False  # the reason these points are here
    a, b = map(Fraction, re.search(r"on ω ∈ \[([^,]+), ([^\]]+)\]", line).groups())
    assert Fraction(band.outside_on[0]) <= a < b <= Fraction(band.outside_on[1]), line
    assert a - Fraction(band.outside_on[0]) < a * Fraction(1, 10**8), line


# ---- the band: a point 1e-9 dB outside ----


def _mp_levels(variant, params):
    """20 log10 |Z/Z_V| at the thesis grid, in 50 digits."""
    grid = [mp.mpf(k) / 10 for k in range(1, 101)] + [mp.mpf(k) for k in range(11, 1001)]
    return grid, [10 * mp.log10(mp_z_over_zv_abs2(variant, params, w)) for w in grid]


@pytest.fixture(scope="module")
def boundary_points():
    """The ESπ2 optimum moved in D_q until its worst grid point sits at ±1e-9 dB outside/inside the
    band, by Newton steps on the 50-digit level at that point, then checked on the whole grid."""
    grid, levels = _mp_levels(2, ESPI2_OPTIMUM)
    k = max(range(len(grid)), key=lambda i: abs(levels[i]))
    w = grid[k]
    out = {}
    for target in (mp.mpf("1e-9"), mp.mpf("-1e-9")):
        p = dict(ESPI2_OPTIMUM)
        for _ in range(4):
            lev = lambda dq, p=p: abs(10 * mp.log10(mp_z_over_zv_abs2(2, p | {"Dq": dq}, w))) - 6  # noqa: E731
            f, h = lev(p["Dq"]) - target, 1e-7
            p["Dq"] = float(p["Dq"] - f / ((lev(p["Dq"] + h) - lev(p["Dq"] - h)) / (2 * h)))
        _, full = _mp_levels(2, p)
        margin = max(abs(x) for x in full) - 6
        out[float(target)] = (p, float(margin), float(w))
    return out


@pytest.mark.parametrize("target", [1e-9, -1e-9], ids=["outside", "inside"])
def test_a_point_1e_9_db_from_the_band_is_decided_exactly(boundary_points, target):
    params, margin, omega = boundary_points[target]
    assert margin == pytest.approx(target, abs=2e-12)  # the Newton steps reached the target (50 digits)
    grid = prove_point(2, params, DEFAULT).loops[0].grid_band
    if target > 0:
        assert grid.inside is False
        assert grid.worst_outside[0] == pytest.approx(omega) and grid.worst_outside[1] == pytest.approx(
            margin, abs=1e-12
        )
    else:
        assert grid.inside is True and grid.first_outside is None


# ---- result files ----


@pytest.fixture(scope="module")
def evaluate_file(tmp_path_factory):
    """`espijax evaluate --json` of the Table 4.1 ESπ4 point, as a file."""
    import contextlib
    import io

    from espijax.cli import main

    text = io.StringIO()
    with contextlib.redirect_stdout(text):
        code = main(["evaluate", "--variant", "4", "--param", "Km=1000.6", "--param", "m=0.0754", "--json"])
    assert code == 0
    path = tmp_path_factory.mktemp("verify") / "evaluate.json"
    path.write_text(text.getvalue())
    return path


def verify(capsys, *args):
    from espijax.cli import main

    code = main(["verify", *map(str, args)])
    return code, capsys.readouterr()


def test_verify_reproves_an_evaluate_file(evaluate_file, capsys):
    code, out = verify(capsys, evaluate_file, "--json")
    assert code == 0, out.out
    doc = json.loads(out.out)
    assert doc["verb"] == "verify" and doc["claims"] == doc["proven"] >= 5
    claims = {v["claim"] for v in doc["verdicts"]}
    assert {"stable", "hinf", "grid band", "continuous band", "certified", "proof.hinf_enclosure"} <= claims


@pytest.mark.parametrize("delta", [1, 2**40], ids=["last-digit", "large"])
def test_a_tampered_file_is_reproven_or_refused_as_its_numbers_dictate(evaluate_file, tmp_path, capsys, delta):
    doc = json.loads(evaluate_file.read_text())
    kq = doc["params"]["Kq"]
    tampered = kq + delta * math.ulp(kq)  # the last printed digit, or a change of ~1e-4 relative
    doc["params"]["Kq"] = tampered
    path = tmp_path / "tampered.json"
    path.write_text(json.dumps(doc))
    code, out = verify(capsys, path, "--json")
    verdicts = {v["claim"]: v["status"] for v in json.loads(out.out)["verdicts"]}
    # the judge: the 50-digit norm of the tampered controller against the claimed one
    params = {k: doc["params"][k] for k in ("Kq", "Km", "Dq", "Deta", "m")}
    true_norm = float(objective_peak(4, params)[0])
    claim_holds = abs(doc["hinf"] / true_norm - 1) <= 1e-9
    assert verdicts["hinf"] == ("proven" if claim_holds else "refuted")
    assert code == (0 if all(s == "proven" for s in verdicts.values()) else 1)
    assert claim_holds == (delta == 1)  # so both branches above are exercised


def test_verify_refuses_what_is_not_a_result_with_exit_2(tmp_path, capsys):
    bad = tmp_path / "bad.json"
    cases = {
        "missing": tmp_path / "none.json",
        "not json": bad,
        "a list": tmp_path / "list.json",
        "a testbed summary": tmp_path / "summary.json",
    }
    bad.write_text("{not json")
    cases["a list"].write_text("[1, 2]")
    cases["a testbed summary"].write_text(json.dumps({"verb": "testbed", "problem": {}}))
    for what, path in cases.items():
        code, out = verify(capsys, path)
        lines = out.err.strip().splitlines()
        assert code == 2 and len(lines) == 1 and str(path) in lines[0], (what, out.err)
    # and from the shell: exit code 2, one line, no traceback
    r = subprocess.run([sys.executable, "-m", "espijax", "verify", str(bad)], capture_output=True, text=True)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "Traceback" not in r.stderr
