"""The design problem's exact polish, local check and parameter bounds, on a loop solved by hand.

Plant P = 1/(s + a), controller u = k (r − y). Closed form (no espijax code involved):
  d_u → y:  P/(1 + kP) = 1/(s + a + k),          ‖·‖∞ = 1/(a + k)   (at ω = 0), falls with k;
  n_y → u:  −k/(1 + kP) = −k (s + a)/(s + a + k), ‖·‖∞ = k           (as ω → ∞).
Minimising the first under ‖n_y → u‖∞ ≤ k_max, or under the bound k ≤ k_max, has the optimum
k* = k_max, J* = 1/(a + k_max): the constraint is active, as at most tuned optima.
"""

import numpy as np
import pytest
from conftest import HAND_LOOP_TABLES

import espijax as ej

A, K_MAX = 2.0, 5.0


def _problem(hard_goal: bool, bounds=None) -> ej.DesignProblem:
    goals = [ej.PeakGain((("d_u", "y"),), name="disturbance")]
    if hard_goal:
        goals.append(ej.PeakGain((("n_y", "u"),), bound=K_MAX, name="noise"))
    return ej.DesignProblem(
        ej.transfer_function([1.0], [1.0, A]),
        (ej.Feedback(ej.Gain("k"), measure="y"),),
        (ej.Param("k", (0.5, 3.0), bounds=bounds),),
        tuple(goals),
    )


@pytest.fixture(scope="module")
def constrained():
    return _problem(hard_goal=True)


def test_polish_reaches_the_active_constraint(constrained):
    z0 = np.log([2.0])
    c0 = ej.certify_design(constrained, z0)
    assert c0["certified"]
    np.testing.assert_allclose(c0["objective"], 1 / (A + 2.0), rtol=1e-12)  # the exact peak search, by hand
    z, cert, polls = ej.polish_design(constrained, z0, c0)
    assert cert["certified"] and polls > 0
    # rtol 1e-6: the polish stops at a step of 1e-7 in log k
    np.testing.assert_allclose(cert["values"]["k"], K_MAX, rtol=1e-6)
    np.testing.assert_allclose(cert["objective"], 1 / (A + K_MAX), rtol=1e-6)
    assert cert["goals"]["noise"]["value"] <= K_MAX  # certified: the constraint holds exactly, not nearly


def test_local_check_tells_an_optimum_from_a_non_optimum(constrained):
    z0 = np.log([2.0])
    c0 = ej.certify_design(constrained, z0)
    before = ej.local_check_design(constrained, z0, c0)
    assert not before.verified
    # a step of 1e-3 in log k lowers J by about (k/(a + k))·1e-3 = 2.9e-4 (relative)
    assert before.best_relative_improvement == pytest.approx(2 / (A + 2) * 1e-3, rel=1e-2)
    z, cert, _ = ej.polish_design(constrained, z0, c0)
    after = ej.local_check_design(constrained, z, cert)
    assert after.verified and after.certified_probes < after.probes  # probes past k_max are not certified


def test_bounds_are_hard_limits_certified_and_proven():
    problem = _problem(hard_goal=False, bounds=(0.1, K_MAX))
    inside, outside = ej.certify_design(problem, {"k": K_MAX}), ej.certify_design(problem, {"k": K_MAX * 1.001})
    assert inside["certified"] and inside["outside_bounds"] == []
    assert not outside["certified"] and outside["outside_bounds"] == ["k"]
    desc = problem.description()
    proven = {g.name: g.met for g in ej.prove_design(desc, {"k": K_MAX}).goals}
    refuted = {g.name: g.met for g in ej.prove_design(desc, {"k": K_MAX * (1 + 1e-15)}).goals}
    assert proven["parameter_bounds"] is True and refuted["parameter_bounds"] is False


@pytest.mark.slow  # the bounded problem's batched certificate: its own compiled program
def test_the_polish_is_projected_onto_an_active_bound():
    problem = _problem(hard_goal=False, bounds=(0.1, K_MAX))
    z, cert, _ = ej.polish_design(problem, np.log([2.0]), ej.certify_design(problem, np.log([2.0])))
    np.testing.assert_allclose(cert["values"]["k"], K_MAX, rtol=1e-12)  # projected onto the bound exactly
    assert ej.local_check_design(problem, z, cert).verified


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"bounds": (5.0, 1.0)}, "lo < hi"),
        ({"bounds": (10.0, 20.0)}, "overlap"),
        ({"bounds": (-1.0, 2.0)}, "≥ 0"),
        ({"fixed": 9.0, "bounds": (0.1, 5.0)}, "outside the bounds"),
    ],
)
def test_bad_bounds_are_refused(kwargs, match):
    with pytest.raises(ej.InputError, match=match):
        ej.Param("k", (0.5, 3.0), **kwargs)


def test_problem_file_bounds(tmp_path):
    text = """
[plant]
kind = "transfer_function"
num = [1.0]
den = [1.0, 2.0]
[[controller]]
block = "gain"
measure = "y"
[params.k]
box = [0.5, 3.0]
bounds = [0.1, "inf"]
[[goal]]
kind = "peak"
channels = [["d_u", "y"]]
"""
    path = tmp_path / "p.toml"
    path.write_text(text)
    problem, _ = ej.read_problem(str(path))
    assert problem.params[0].bounds == (0.1, float("inf"))
    path.write_text(text.replace('[0.1, "inf"]', '[0.1, "big"]'))
    with pytest.raises(ej.InputError, match=r"params\.k\.bounds"):
        ej.read_problem(str(path))


_FILE = HAND_LOOP_TABLES  # the problem of `_problem(hard_goal=True)` as a file's tables


@pytest.mark.slow  # five problems, each its own compiled certificate (about 20 s)
def test_sensitivity_by_re_optimisation_is_the_closed_form():
    """J* = 1/(a + k_max), k* = k_max: ∂log J*/∂log k_max = −k_max/(a + k_max), ∂log J*/∂log a = −a/(a + k_max),
    ∂log k*/∂log k_max = 1, ∂log k*/∂log a = 0. The tightened problem starts infeasible (k = k_max > k_max e^−h):
    the polish restores it first."""
    s = ej.design_sensitivity(_FILE, {"k": K_MAX}, ["goal.noise.bound", "plant.den.1"], method="reoptimise")
    # rtol 1e-5: central differences at h = 1e-3 of a smooth J* (error O(h²) ≈ 1e-7) and polish steps to 1e-10
    np.testing.assert_allclose(s["goal.noise.bound"]["objective"], -K_MAX / (A + K_MAX), rtol=1e-5)
    np.testing.assert_allclose(s["goal.noise.bound"]["params"]["k"], 1.0, rtol=1e-5)
    np.testing.assert_allclose(s["plant.den.1"]["objective"], -A / (A + K_MAX), rtol=1e-5)
    assert abs(s["plant.den.1"]["params"]["k"]) < 1e-4


@pytest.mark.parametrize(
    "path, match",
    [
        ("plant.mass", "no key 'mass'"),
        ("goal.nothing.bound", "no element 'nothing'"),
        ("plant.kind", "positive finite"),
    ],
)
def test_sensitivity_refuses_a_bad_path_before_any_work(path, match):
    with pytest.raises(ej.InputError, match=match):
        ej.design_sensitivity(_FILE, {"k": K_MAX}, [path])


def test_a_plant_set_is_judged_by_its_worst_plant():
    """Plants P_b = b/(s + a), b ∈ {1, 2, 0.5}: d_u → y is b/(s + a + k b), ‖·‖∞ = b/(a + k b) (at ω = 0), and
    n_y → u is −k(s + a)/(s + a + k b), ‖·‖∞ = max(k a/(a + k b), k) = k. At k = 1 the hard bound 0.4 on d_u → y
    holds on b = 1 (1/3) and b = 0.5 (0.2) and fails on b = 2 (0.5): the set is judged by its worst plant, so
    the goal is missed and the point not certified; each plant's value is reported beside it."""
    gains = (1.0, 2.0, 0.5)
    plants = [ej.transfer_function([b], [1.0, A]) for b in gains]
    problem = ej.DesignProblem(
        plants[0],
        (ej.Feedback(ej.Gain("k"), measure="y"),),
        (ej.Param("k", (0.5, 3.0)),),
        (ej.PeakGain((("n_y", "u"),), name="noise"), ej.PeakGain((("d_u", "y"),), bound=0.4, name="disturbance")),
        plants=tuple(plants[1:]),
    )
    cert = ej.certify_design(problem, {"k": 1.0})
    expected = [b / (A + b) for b in gains]
    disturbance = cert["goals"]["disturbance"]
    # rtol 1e-12: the exact peak search of a first-order loop, against the closed form
    np.testing.assert_allclose(disturbance["per_plant"], expected, rtol=1e-12)
    np.testing.assert_allclose(disturbance["value"], max(expected), rtol=1e-12)
    np.testing.assert_allclose(cert["objective"], 1.0, rtol=1e-12)
    assert disturbance["met"] is False and not cert["certified"]


@pytest.mark.slow  # three programs exported into a fresh cache folder: ~5 s
def test_problems_built_alike_share_their_programs_and_a_changed_number_does_not(tmp_path):
    """Programs are keyed by the problem's content: a second problem built alike loads the first one's
    artefact (no new file), a changed plant number gets its own (its objective is the new plant's, never
    a stale program's), and a block that is an opaque function writes none (a later process could not
    tell whether its function is the same)."""
    before = ej.kernel_cache_dir()
    ej.set_kernel_cache_dir(tmp_path)
    artefacts = lambda: sorted(p.name for p in (tmp_path / "aot").glob("*.jaxexport"))  # noqa: E731
    try:
        a, b = _problem(hard_goal=True), _problem(hard_goal=True)
        assert a is not b and a.content_key == b.content_key is not None
        assert ej.certify_design(a, {"k": 2.0})["objective"] == pytest.approx(1 / (A + 2.0), rel=1e-12)
        first = artefacts()
        assert first and ej.certify_design(b, {"k": 2.0})["objective"] == pytest.approx(1 / (A + 2.0), rel=1e-12)
        assert artefacts() == first
        moved = ej.DesignProblem(ej.transfer_function([1.0], [1.0, 3.0]), a.controller, a.params, a.goals)
        assert moved.content_key != a.content_key
        assert ej.certify_design(moved, {"k": 2.0})["objective"] == pytest.approx(1 / (3.0 + 2.0), rel=1e-12)
        assert len(artefacts()) == len(first) + 1
        opaque = ej.DesignProblem(
            a.plant,
            (ej.Feedback(ej.RationalBlock(("k",), 0, lambda p: ([p["k"]], [1.0])), measure="y"),),
            a.params,
            a.goals,
        )
        assert opaque.content_key is None
        assert ej.certify_design(opaque, {"k": 2.0})["objective"] == pytest.approx(1 / (A + 2.0), rel=1e-12)
        assert len(artefacts()) == len(first) + 1
    finally:
        ej.set_kernel_cache_dir(None if before is None else before.parent)
