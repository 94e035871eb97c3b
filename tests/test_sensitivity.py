"""`optimum_sensitivity` and `reoptimised` (issue 33, item 3): unknown keys refused, the peak located.

With w_N = 150/(s+20)³ the ESπ2 optimum's objective peaks at 73.835 rad/s, not at ω → ∞ as the
sensitivity used to assume (it returned d log J*/d log K_N = +0.736). The references here do not come
from the code under test: by the envelope theorem of the constrained problem,
d log J*/dp = ∂ log J/∂p + λ·∂r/∂p, and the band constraints r do not depend on the weight, so
d log J*/d log K_N and d log J*/d log ω_c are the partial derivatives of the exact objective at the
fixed controller: central differences of `ej.objective`. The slow test re-optimises the whole problem.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import espijax as ej

# the certified ESπ2 optimum of w_N = 150/(s+20)³ whose local check is verified (`ej.optimize(variants=[2],
# weight=ej.Weight(150.0, 20.0), starts=16)`: ‖·‖∞ = 5.45372540967), an input here, not an expectation
Z20 = np.array([1.528387521283503, -2.9888962545834827])
# the default problem's optimum (ESπ2, ‖·‖∞ = 3.79025107; its peak is the limit ω → ∞)
Z0 = np.array([1.000394069066709, -0.9392691255318311])


def _log_objective(z, weight):
    c = ej.from_thesis(2, np.exp(z))
    return math.log(float(ej.objective(2, c, ej.Plant(), weight).value))


@pytest.mark.parametrize(
    "call",
    [
        lambda: ej.reoptimised(2, Z0, [{"zeta": 0.9}]),
        lambda: ej.reoptimised(2, Z0, [{"K": 374.0}], base={"zeta": 0.9}),
        lambda: ej.optimum_sensitivity(2, Z0, {"zeta": 0.9}),
    ],
    ids=["change", "reoptimised-base", "sensitivity-base"],
)
def test_an_unknown_key_is_refused_by_name(call):
    """`reoptimised(2, z, [{"zeta": 0.9}])` ignored the key and returned the unchanged optimum."""
    with pytest.raises(ej.InputError, match="unknown key 'zeta'"):
        call()


@pytest.mark.parametrize("bad", [-1.0, math.nan, "374", [374.0]])
def test_a_bad_value_is_refused_by_name(bad):
    with pytest.raises(ej.InputError, match=r"changes\[0\]\['K'\] must be"):
        ej.reoptimised(2, Z0, [{"K": bad}])


def test_a_finite_frequency_peak_takes_the_envelope_term():
    """The peak of w_N = 150/(s+20)³ is at 73.8 rad/s: the elasticities to K_N and ω_c hold the envelope term
    ∂ log|G(jω*)|/∂ log p, against central differences of the exact objective at the optimum (the mutation audit's
    envelope-dropped, the ω → ∞ formula, is 0.17 off; this is the one default test of a finite-frequency peak)."""
    weight = ej.Weight(150.0, 20.0)
    s = ej.optimum_sensitivity(2, Z20, {"wc": 20.0})
    peak = ej.objective(2, ej.from_thesis(2, np.exp(Z20)), ej.Plant(), weight)
    assert s["peak_frequency"] == pytest.approx(float(peak.frequency), rel=1e-6)  # 73.835 rad/s
    h = 1e-4
    names = list(ej.SENSITIVITY_PARAMS)
    for key in ("KN", "wc"):
        up = weight._replace(**{key: getattr(weight, key) * math.exp(h)})
        down = weight._replace(**{key: getattr(weight, key) * math.exp(-h)})
        fd = (_log_objective(Z20, up) - _log_objective(Z20, down)) / (2 * h)
        # 2e-4 apart: z is certified, not exactly stationary (the ω → ∞ formula was 0.17 off)
        assert s["dlogJ"][names.index(key)] == pytest.approx(fd, abs=1e-3), key


def test_the_peak_at_infinity_keeps_its_limit():
    """The default problem: the limit ω → ∞ is the one peak; d log J*/d log K_N there is ∂ log J/∂ log K_N."""
    s = ej.optimum_sensitivity(2, Z0)
    assert math.isinf(s["peak_frequency"])
    h = 1e-4
    w = ej.Weight()
    fd = _log_objective(Z0, w._replace(KN=w.KN * math.exp(h))) - _log_objective(Z0, w._replace(KN=w.KN * math.exp(-h)))
    assert s["dlogJ"][list(ej.SENSITIVITY_PARAMS).index("KN")] == pytest.approx(fd / (2 * h), abs=1e-5)


def test_two_peaks_of_one_height_are_refused_with_their_frequencies():
    from espijax.tuning._sensitivity import _the_peak

    with pytest.raises(ej.InputError, match=r"2 active peaks \(ω = 50, ∞ rad/s"):
        _the_peak(2.0, math.inf, 2.0, np.array([50.0]), np.array([2.0 * (1 - 1e-9)]))
    with pytest.raises(ej.InputError, match=r"2 active peaks \(ω = 10, 50 rad/s"):
        _the_peak(2.0, 50.0, 1.0, np.array([10.0, 50.0]), np.array([2.0, 2.0]))
    assert _the_peak(2.0, 50.0, 1.0, np.array([10.0, 50.0]), np.array([1.5, 2.0])) == 50.0


@pytest.mark.slow
def test_the_elasticity_to_k_matches_exact_reoptimisation():
    """Central differences of four full optimisations (K·e^(±0.01)): -0.68768 (the ω → ∞ formula: -0.533)."""
    h = 1e-2
    J = []
    for sign in (1, -1):
        plant = ej.Plant(K=ej.Plant().K * math.exp(sign * h))
        r = ej.optimize(variants=[2], plant=plant, weight=ej.Weight(150.0, 20.0), check_local=False)[0]
        J.append(r.best.hinf)
    fd = (math.log(J[0]) - math.log(J[1])) / (2 * h)
    s = ej.optimum_sensitivity(2, Z20, {"wc": 20.0})
    assert s["dlogJ"][list(ej.SENSITIVITY_PARAMS).index("K")] == pytest.approx(fd, abs=5e-3)


@pytest.mark.slow  # two re-optimisations, their local checks and the KKT solve (about 30 s)
def test_reoptimisation_reaches_the_optimum_along_the_curved_constraint():
    """The check's re-optimisation gave d log J*/d log K = -0.5160 with a finite-frequency peak, where four full
    optimisations at K·e^(±0.01) give -0.6877 (`test_the_elasticity_to_k_...`) and the KKT system -0.6879: it
    re-optimised the default weight (each change undid ``base``), and its polish stopped 1.5e-8 short of the
    optimum (local check not verified). Each re-optimum is now of the changed problem, certified and verified."""
    h, base, K = 1e-3, {"KN": 150.0, "wc": 20.0}, ej.Plant().K
    res = ej.reoptimise(2, Z20, [{"K": K * math.exp(h)}, {"K": K * math.exp(-h)}], base)
    assert all(r.verified and r.reason is None for r in res), [r.reason for r in res]
    fd = (math.log(res[0].hinf) - math.log(res[1].hinf)) / (2 * h)
    assert fd == pytest.approx(-0.6877, abs=2e-3)  # the full optimisations' difference, independent of both
    s = ej.optimum_sensitivity(2, Z20, base)
    k = list(ej.SENSITIVITY_PARAMS).index("K")
    assert s["dlogJ"][k] == pytest.approx(fd, abs=1e-4)
    dz = (res[0].z - res[1].z) / (2 * h)  # the optimum's own move, d z*/d log K
    np.testing.assert_allclose(s["dz"][:, k], dz, atol=1e-3)


# the certified free-set ESπ2 optimum (`ej.optimize(variants=[2], config=ej.OptimizeConfig(free=True),
# starts=16)`: ‖·‖∞ = 2.22090836, local check verified), an input here: a vertex of the grid constraints at
# 11, 23, 33, 46 and 47 rad/s (five for five parameters)
Z_FREE = np.array([6.230245473976264, 6.143641122058264, 2.1891315260564683, 1.6519007229754992, -0.6154452602998277])


def _free_vertex(change: dict) -> float:
    """log J at the vertex of the five active grid constraints of the changed problem, solved by scipy alone
    (`fsolve` on |20 log10|Z/Z_V|(ω_i)| = band; no KKT system), J the exact objective there."""
    from scipy.optimize import fsolve

    from espijax.tuning._sensitivity import checked_data, sensitivity_problem

    prob = sensitivity_problem(2, checked_data("change", change))
    w = np.array([11.0, 23.0, 33.0, 46.0, 47.0])

    def r(z):
        return np.abs(np.asarray(ej.impedance_db(prob, ej.controller_from_z(prob, z, True), w))) - float(prob.band)

    z = fsolve(r, Z_FREE, xtol=1e-13)
    assert np.abs(r(z)).max() < 1e-9
    c = ej.controller_from_z(prob, z, True)
    return math.log(float(ej.objective(2, c, prob.plant, prob.weight).value))


@pytest.mark.slow  # the free set's grid state and KKT programs, and 4 vertex solves (about 30 s)
def test_the_free_set_elasticities_match_the_vertex_of_its_active_constraints():
    s = ej.optimum_sensitivity(2, Z_FREE, free=True)
    np.testing.assert_array_equal(s["active_frequencies"], [11.0, 23.0, 33.0, 46.0, 47.0])
    assert np.all(s["lambda"] > 0)
    h = 1e-4
    for key in ("K", "band"):
        v = ej.SENSITIVITY_BASE[key]
        fd = (_free_vertex({key: v * math.exp(h)}) - _free_vertex({key: v * math.exp(-h)})) / (2 * h)
        assert s["dlogJ"][list(ej.SENSITIVITY_PARAMS).index(key)] == pytest.approx(fd, abs=1e-5), key


@pytest.mark.parametrize(("kw", "match"), [({"sensors": ej.Sensors()}, "MISO"), ({"plants": ej.Plant()}, "plant set")])
def test_the_miso_loop_and_plant_sets_are_refused_with_the_way_to_pose_them(kw, match):
    with pytest.raises(ej.InputError, match=match):
        ej.optimum_sensitivity(2, Z0, **kw)
