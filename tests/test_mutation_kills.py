"""Tests that kill the mutants a hand-made audit found surviving the suite (issue 33, item 7).

Each test names the bug it exists for; each was run against that mutant applied by hand to a
scratch copy of the package (docs/answers.md lists them) and fails there. References are
independent of the code under test: roots written out by hand, the thesis grid from its
definition, mpmath at 60 digits, the exact rationals' own squares, per-plant proofs.
"""

from __future__ import annotations

import math
from fractions import Fraction

import mpmath
import numpy as np
import pytest

import espijax as ej
from espijax.proof._bounds import BandThreshold

NOMINAL = ej.ExactProblem.of((1.0, 0.598, 374.0), (200.0, 0.7), (150.0, 100.0), 6.0)


# ---- proof: Routh, Sturm ----


@pytest.mark.parametrize(
    ("poly", "why"),
    [
        ((0, 1, 1), "s(s+1): a root at 0"),
        ((1, 1, 1, 1), "(s+1)(s²+1): roots ±j, a zero row"),
        ((1, 0, 1), "s²+1: roots ±j"),
        ((0, 0, 1, 1), "s²(s+1)"),
    ],
)
def test_a_zero_in_routh_s_first_column_is_never_stable(poly, why):
    """Mutant: a zero first-column entry accepted (s(s+1) was "proven stable")."""
    assert ej.is_hurwitz_exact(poly) is False, why
    assert ej.prove_stability(poly).stable is False, why


def test_a_hurwitz_polynomial_is_stable():
    assert ej.is_hurwitz_exact((6, 11, 6, 1))  # (s+1)(s+2)(s+3)


@pytest.mark.parametrize(
    ("a", "b", "count"),
    [
        (-math.inf, 0, 1),
        (-math.inf, -2, 1),  # (a, b]: the root at b counts
        (-math.inf, Fraction(-5, 2), 0),
        (-math.inf, 1, 2),
        (-math.inf, math.inf, 3),
        (1, 3, 1),  # the root at a does not
        (0, math.inf, 2),
    ],
)
def test_count_roots_on_half_lines(a, b, count):
    """Mutant: `count_roots` wrong on (−∞, b]. p = (x+2)(x-1)(x-3), roots by hand."""
    p = (6, -5, -2, 1)
    assert ej.count_roots(p, a, b) == count


# ---- proof: the band ----


def _db_ratio(num, den, x) -> float:
    return float(10 * mpmath.log10(mpmath.mpf(num(x)) / mpmath.mpf(den(x))))


@pytest.mark.parametrize(
    ("n", "d", "where"),
    [
        # r² = 4 x / 10⁶ (x = ω²): 6.02 dB at ω = 1000, above 6 dB only for ω > 997.6 rad/s
        ((0, 4), (10**6,), "upper end"),
        # r² = 4 / (100 x): 6.02 dB at ω = 0.1, above 6 dB only for ω < 0.10024 rad/s
        ((4,), (0, 100), "lower end"),
    ],
)
def test_a_violation_that_reaches_an_end_of_the_interval_is_outside(n, d, where):
    """Mutant: a band violation at an end of [0.1, 1000] rad/s proven inside."""
    end = 1000.0 if where == "upper end" else 0.1
    level = _db_ratio(
        lambda x: sum(c * x**k for k, c in enumerate(n)),
        lambda x: sum(c * x**k for k, c in enumerate(d)),
        mpmath.mpf(end) ** 2,
    )
    assert 6.0 < level < 6.05  # the reference: outside at the end only
    proof = ej.prove_continuous_band(n, d, 6.0)
    assert proof.inside is False and proof.side == "upper", where
    lo, hi = proof.outside_on
    assert (hi > 997.0) if where == "upper end" else (lo < 0.1003)


@pytest.mark.parametrize("offset", [1e-13, -1e-13, 5e-13, -5e-13])
def test_a_grid_point_a_hair_from_the_band_is_decided_exactly(offset):
    """Mutant: points within ~4e-12 dB of the band decided without the exact power test.

    r² = 10^0.6 (1 + offset) as an exact rational (mpmath, 60 digits), constant over ω: inside the
    threshold's bracket, so only the exact test can say which side it is on."""
    mpmath.mp.dps = 60
    c = mpmath.mpf(10) ** mpmath.mpf("0.6")
    r2 = Fraction(mpmath.nstr(c * (1 + mpmath.mpf(offset)), 50))
    t = BandThreshold.of(6.0)
    assert t.lo < r2 < t.hi  # the bracket cannot decide it
    proof = ej.prove_grid_band((r2.numerator,), (r2.denominator,), 6.0)
    assert proof.inside is (offset < 0), offset


def test_the_enclosure_holds_the_exact_squares_and_is_tight():
    """Mutant: the enclosure's upper bound rounded one ulp inward. The enclosure is of sqrt of the exact
    rational bounds: hi² ≥ hi_sq > (hi⁻)² and lo² ≤ lo_sq < (lo⁺)², checked in rationals."""
    for v in (1, 2, 3, 4):
        c = ej.from_thesis(v, ej.thesis_vector(v, ej.TABLE_4_1[v]))
        enc = ej.prove_point(v, ej.physical_dict(v, c), NOMINAL).hinf
        assert enc.proven
        hi, lo = enc.hi, enc.lo
        assert Fraction(hi) ** 2 >= enc.hi_squared > Fraction(math.nextafter(hi, 0)) ** 2
        assert Fraction(lo) ** 2 <= enc.lo_squared < Fraction(math.nextafter(lo, math.inf)) ** 2


def _plant_set(*ks):
    return ej.ExactProblem.of(None, (200.0, 0.7), (150.0, 100.0), 6.0, plants=[(1.0, 0.598, k) for k in ks])


def test_a_plant_set_s_enclosure_is_the_worst_plant_s():
    """Mutant: the plant-set enclosure built from the best plant instead of the worst."""
    c = ej.from_thesis(2, ej.thesis_vector(2, ej.TABLE_4_1[2]))
    params = ej.physical_dict(2, c)
    single = [ej.prove_point(2, params, _plant_set(k)).hinf for k in (350.0, 400.0)]
    both = ej.prove_point(2, params, _plant_set(350.0, 400.0)).hinf
    worst = max(single, key=lambda e: e.lo)
    assert single[0].lo != single[1].lo
    assert both.lo == worst.lo and both.hi == max(e.hi for e in single)


def test_a_plant_set_is_certified_only_when_every_plant_passes():
    """Mutant: a plant set certified when any plant passes. Table 4.1's ESπ2 point is inside the band
    on the thesis plant and outside it at K = 400 (proven per plant), so the set is not certified."""
    c = ej.from_thesis(2, ej.thesis_vector(2, ej.TABLE_4_1[2]))
    params = ej.physical_dict(2, c)
    alone = [ej.prove_point(2, params, _plant_set(k)) for k in (374.0, 400.0)]
    assert alone[0].certified and not alone[1].certified
    assert not ej.prove_point(2, params, _plant_set(374.0, 400.0)).certified
    plants = ej.Plant(M=np.ones(2), B=np.full(2, 0.598), K=np.array([374.0, 400.0]))
    assert ej.certify_controller(2, c).certified
    assert not ej.certify_controller(2, c, plants=plants).certified


def test_the_grid_margin_sees_a_violation_on_the_lower_side():
    """Mutant: ``max |20 log10 r|`` without the abs (only the upper side). ESπ3 with K_m = 10 leaves the
    band on the lower side at 33 rad/s (proven): the float margin must equal the proof's excess there."""
    c = ej.from_thesis(3, ej.thesis_vector(3, {"Km": 10.0}))
    worst = ej.prove_point(3, ej.physical_dict(3, c), NOMINAL).loops[0].grid_band.worst_outside
    assert worst[2] == "lower"
    assert float(ej.impedance_margin_grid(3, c)) == pytest.approx(worst[1], abs=1e-9)


def test_a_point_a_hair_outside_the_band_is_not_certified():
    """Mutant: the certificate's margin test loosened (margin ≤ 1e-3 dB taken as inside). Table 4.1's
    ESπ1 X·(1 - 1e-4) is 3e-4 dB outside the band on the grid (proven)."""
    named = {"X": ej.TABLE_4_1[1]["X"] * (1 - 1e-4)}
    c = ej.from_thesis(1, ej.thesis_vector(1, named))
    assert ej.prove_point(1, ej.physical_dict(1, c), NOMINAL).grid_band_inside is False
    ct = ej.certify_controller(1, c)
    assert 0 < ct.margin_db < 1e-3 and not ct.certified


def test_a_zero_sensor_setting_is_refused(capsys):
    """Mutant: `--observer-gain 0` accepted (the positive check reading ≥ 0)."""
    from espijax.cli import main

    code = main(["evaluate", "--variant", "2", "--noise-model", "miso", "--observer-gain", "0"])
    err = capsys.readouterr().err
    assert code == 2 and "--observer-gain" in err


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["evaluate", "--variant", "2", "--param", "X=0"], "--param X must be a positive finite number, got 0.0"),
        (["evaluate", "--variant", "2", "--band", "0"], "--band must be a positive finite number, got 0.0"),
        (
            ["identify", "experiments/data/plant_test.csv", "--segment-seconds", "0"],
            "--segment-seconds must be a positive finite number, got 0.0",
        ),
    ],
    ids=["param", "band", "segment-seconds"],
)
def test_a_zero_where_a_positive_number_is_due_is_refused_naming_the_flag(capsys, argv, message):
    """Mutant `cli-positive-zero` (the CLI's positive check reading ≥ 0): a later check then refused --param X=0
    and --band 0 without naming the flag, and `identify --segment-seconds 0` ran (exit 0)."""
    from espijax.cli import main

    code = main(argv)
    assert code == 2 and capsys.readouterr().err == f"espijax: error: {message}\n"


# ---- the grid ----


def test_the_thesis_grid_is_the_proof_s_exact_grid_by_definition():
    """Mutant: the grid losing 1000 rad/s. Both grids against the thesis's definition
    ω = 0.1:0.1:10 ∪ 11:1:1000 rad/s, written out here (1090 points)."""
    defined = [Fraction(k, 10) for k in range(1, 101)] + [Fraction(k) for k in range(11, 1001)]
    assert len(defined) == 1090 and defined[-1] == 1000
    assert list(ej.EXACT_GRID) == defined
    assert ej.THESIS_GRID.shape == (1090,)
    assert [Fraction(x).limit_denominator(10) for x in ej.THESIS_GRID] == defined
    # k · 0.1 (as the grid is built) is within an ulp of the decimal k/10
    np.testing.assert_allclose(ej.THESIS_GRID, [float(x) for x in defined], rtol=2.3e-16, atol=0)


# ---- tuning ----


def test_the_local_check_is_not_verified_where_probes_descend():
    """Mutant: the local check "verified" unless every probe improves. At ESπ2's start point
    (X = 10, m/M = 0.1: inside the band, ‖·‖∞ = 6.39 against the optimum's 3.79) half the probes descend."""
    problem = ej.select(ej.make_problems([2]), 0)
    z = np.log(np.array([10.0, 0.1]))
    check = ej.local_check(problem, z, False, np.array([0, 0], dtype=np.uint32))  # a threefry key
    assert check.feasible_probes > 0 and check.best_relative_improvement > 1e-6
    assert check.verified is False


def test_the_kkt_multipliers_of_the_vertex_optimum_are_positive():
    """Mutant: the KKT multipliers' sign. At a minimum of log J subject to r_i ≤ 0 every active
    multiplier is ≥ 0 (the objective would fall by leaving the band otherwise); and ∇ log J + Aᵀλ = 0,
    checked by central differences of the exact objective and the grid constraints."""
    z0 = np.array([1.000394069066709, -0.9392691255318311])  # the certified ESπ2 optimum
    s = ej.optimum_sensitivity(2, z0)
    assert len(s["lambda"]) == 2 and np.all(s["lambda"] > 0)
    h = 1e-6

    def log_j(z):
        c = ej.from_thesis(2, np.exp(z))
        return math.log(float(ej.objective(2, c).value))

    def r(z):
        c = ej.from_thesis(2, np.exp(z))
        db = np.asarray(ej.impedance_ratio_db(2, c, ej.Plant(), ej.Reference(), np.asarray(s["active_frequencies"])))
        return np.abs(db) - 6.0

    eye = np.eye(2)
    grad = np.array([(log_j(z0 + h * e) - log_j(z0 - h * e)) / (2 * h) for e in eye])
    A = np.array([(r(z0 + h * e) - r(z0 - h * e)) / (2 * h) for e in eye]).T
    np.testing.assert_allclose(grad + A.T @ s["lambda"], 0.0, atol=1e-4)


# ---- export ----


def test_the_export_json_carries_b_not_its_transpose():
    """Mutant: the export JSON carrying Bᵀ (checked by shape only; ESπ2's B is not square, but a
    transposed, reshaped copy would pass a shape test)."""
    c = ej.from_thesis(2, ej.thesis_vector(2, ej.TABLE_4_1[2]))
    ex = ej.export_controller(2, c, ej.Plant(), ej.TESTBED_SENSORS, 3000.0)
    doc = ex.to_json()
    for key in ("A", "B", "C", "D"):
        assert np.array_equal(np.array(doc[key]), np.atleast_2d(getattr(ex, key))), key
    # the exported B drives the states from the four inputs: its columns are the inputs
    assert np.array(doc["B"]).shape == (ex.A.shape[0], 4)
