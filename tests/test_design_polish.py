"""The design problem's exact polish, local check and parameter bounds, on a loop solved by hand.

Plant P = 1/(s + a), controller u = k (r − y). Closed form (no espijax code involved):
  d_u → y:  P/(1 + kP) = 1/(s + a + k),          ‖·‖∞ = 1/(a + k)   (at ω = 0), falls with k;
  n_y → u:  −k/(1 + kP) = −k (s + a)/(s + a + k), ‖·‖∞ = k           (as ω → ∞).
Minimising the first under ‖n_y → u‖∞ ≤ k_max, or under the bound k ≤ k_max, has the optimum
k* = k_max, J* = 1/(a + k_max): the constraint is active, as at most tuned optima.
"""

import numpy as np
import pytest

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


_FILE = {
    "plant": {"kind": "transfer_function", "num": [1.0], "den": [1.0, A]},
    "controller": [{"block": "gain", "measure": "y"}],
    "params": {"k": {"box": [0.5, 3.0]}},
    "goal": [
        {"kind": "peak", "name": "disturbance", "channels": [["d_u", "y"]]},
        {"kind": "peak", "name": "noise", "channels": [["n_y", "u"]], "bound": K_MAX},
    ],
}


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
