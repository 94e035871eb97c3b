"""KKT elasticities of a design problem's optimum (issue 30 `sensitivity`, issue 33 item 3).

References independent of the code under test: the hand-solved loop of tests/test_design_polish.py
(P = 1/(s + a), u = k(r − y): J* = 1/(a + k_max), so ∂log J*/∂log k_max = −k_max/(a + k_max) = −5/7,
∂log J*/∂log a = −a/(a + k_max) = −2/7, k* = k_max), and a PD loop on a resonant plant whose optimum is a
vertex of two noise peaks of equal height (at 2.29 rad/s and ω → ∞), solved again here with numpy and
scipy alone (a dense grid, a bracketed maximisation, `fsolve` on the two peaks). The refusals are
checked on the KKT system itself (no compilation)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from conftest import HAND_LOOP_TABLES, HAND_LOOP_TOML

import espijax as ej
from espijax.design._kkt import NotSmooth, kkt_solve

A, K_MAX = 2.0, 5.0
HAND = HAND_LOOP_TABLES  # P = 1/(s + A), u = k (r - y), ‖n_y → u‖∞ ≤ K_MAX
RESONANT = {
    "plant": {"kind": "transfer_function", "num": [1.0], "den": [1.0, 0.4, 1.0]},
    "controller": [{"block": "pd", "measure": "y"}],
    "params": {"kp": {"box": [0.5, 5.0]}, "kd": {"box": [0.05, 2.0]}, "tf": {"box": [0.01, 0.1], "fixed": 0.05}},
    "goal": [
        {"kind": "peak", "name": "disturbance", "channels": [["d_u", "y"]]},
        {"kind": "peak", "name": "noise", "channels": [["n_y", "u"]], "bound": 10.0},
    ],
}
# the certified point `ej.tune(problem_from_dict(RESONANT), starts=16)` returned (objective 0.65152985), an input
# here: 1.4e-4 short of the vertex (its finite noise peak 9.99857), which the KKT method's Newton step reaches
RESONANT_POINT = {"kp": 3.727382409481013, "kd": 0.3136308783039764, "tf": 0.05}


@pytest.mark.slow  # the problem's certificate, its KKT programs and the polish of --check (about 35 s)
def test_the_hand_solved_loop_has_its_closed_forms(tmp_path, capsys):
    """`espijax sensitivity --problem FILE --of ... --param k=5 --check --json`: KKT, and re-optimisation beside."""
    from espijax.cli import main

    path = tmp_path / "hand.toml"
    path.write_text(HAND_LOOP_TOML)
    code = main(["sensitivity", "--problem", str(path), "--of", "goal.noise.bound,plant.den.1", "--param", "k=5",
                 "--check", "--json"])  # fmt: skip
    out = capsys.readouterr()
    assert code == 0, out.err
    doc = json.loads(out.out)
    bound, pole = doc["elasticities"]["goal.noise.bound"], doc["elasticities"]["plant.den.1"]
    assert bound["method"] == pole["method"] == "kkt"
    assert bound["objective"] == pytest.approx(-K_MAX / (A + K_MAX), abs=1e-9)
    assert pole["objective"] == pytest.approx(-A / (A + K_MAX), abs=1e-9)
    assert bound["params"]["k"] == pytest.approx(1.0, abs=1e-9) and abs(pole["params"]["k"]) < 1e-9
    # ν = k/(a + k) of the hard goal: ∇ log J + ν ∇ log(k/k_max) = 0 (by hand)
    assert bound["multipliers"] == pytest.approx([1.0, K_MAX / (A + K_MAX)], abs=1e-9)
    for p in ("goal.noise.bound", "plant.den.1"):  # the check: exact re-optimisation by central differences
        fd = doc["check"][p]
        assert fd["method"] == "reoptimise"
        assert fd["objective"] == pytest.approx(doc["elasticities"][p]["objective"], abs=1e-5)


def _vertex(B=10.0, c=0.4, a0=1.0, tf=0.05, x0=None):
    """The optimum of RESONANT by numpy/scipy alone: (kp, kd) where both noise peaks equal B, and J there."""
    from scipy.optimize import fsolve, minimize_scalar

    def peak(f, lo, hi):
        w = np.geomspace(lo, hi, 4001)
        k = int(np.argmax(np.abs(f(w))))
        br = tuple(np.log(w[[max(k - 1, 0), k, min(k + 1, w.size - 1)]]))
        return -minimize_scalar(lambda lw: -abs(f(np.exp(lw))), bracket=br, tol=1e-14).fun

    def loop(x, w):
        kp, kd = np.exp(x)
        s = 1j * w
        C, P = kp + kd * s / (tf * s + 1), 1 / (s * s + c * s + a0)
        return C / (1 + C * P), P / (1 + C * P)

    def eqs(x):  # the finite noise peak and its limit kp + kd/tf at ω → ∞, both at the bound
        return [
            math.log(peak(lambda w: loop(x, w)[0], 0.5, 20) / B),
            math.log((math.exp(x[0]) + math.exp(x[1]) / tf) / B),
        ]

    x = fsolve(eqs, x0, xtol=1e-13)
    return math.log(peak(lambda w: loop(x, w)[1], 0.1, 20)), x


@pytest.mark.slow  # the problem's certificate and its KKT programs (about 30 s)
def test_a_vertex_of_two_equal_noise_peaks_matches_an_independent_solution():
    paths = {"goal.noise.bound": "B", "plant.den.1": "c", "params.tf.fixed": "tf"}
    s = ej.design_sensitivity(RESONANT, RESONANT_POINT, list(paths), method="kkt")
    x0 = np.log([RESONANT_POINT["kp"], RESONANT_POINT["kd"]])
    h, base = 1e-4, {"B": 10.0, "c": 0.4, "tf": 0.05}
    for path, key in paths.items():
        e = s[path]
        assert e["method"] == "kkt" and len(e["active"]) == 3, e  # the disturbance peak, two noise peaks
        assert all(m > 0 for m in e["multipliers"])
        (jp, xp), (jm, xm) = (_vertex(**{key: base[key] * math.exp(sg * h)}, x0=x0) for sg in (1, -1))
        assert e["objective"] == pytest.approx((jp - jm) / (2 * h), abs=1e-6), path
        np.testing.assert_allclose([e["params"]["kp"], e["params"]["kd"]], (xp - xm) / (2 * h), atol=1e-5)


def _system(hard_sign=1.0, dependent=False, curvature=-1.0):
    """A KKT system of d = 2: a soft peak at ω = 0 (row 0) and a hard peak at a finite ω* (row 1, its u
    the third variable, eliminated), its multiplier of sign ``hard_sign``; ``dependent`` adds a hard row
    parallel to row 1."""
    g_soft = np.array([-1.0, -0.5])
    rows = [g_soft, -g_soft / hard_sign] + ([-2 * g_soft / hard_sign] if dependent else [])
    m = len(rows)
    jac = np.zeros((m, 3))
    jac[:, :2] = rows
    hess = np.zeros((m, 3, 3))
    hess[:, :2, :2] = np.eye(2)
    hess[1, 2, 2] = curvature
    specs = (("dc", 0, 0, 0, 0), ("peak", 1, 0, 0, 0)) + ((("limit", 1, 0, 0, 0),) if dependent else ())
    soft = np.array([1.0] + [0.0] * (m - 1))
    return jac, hess, np.arange(1, m + 1) / 10, np.zeros((m, 3)), specs, soft, [f"row {i}" for i in range(m)], 2


def test_the_kkt_system_solves_where_regular():
    dlogj, dz, lam = kkt_solve(*_system())
    assert lam == pytest.approx([1.0, 1.0]) and dlogj == pytest.approx(0.1 + 0.2)


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"hard_sign": -1.0}, "negative multiplier"),
        ({"dependent": True}, "dependent"),
        ({"curvature": 0.0}, "double root"),
    ],
)
def test_the_kkt_system_is_refused_with_the_reason(kw, match):
    with pytest.raises(NotSmooth, match=match):
        kkt_solve(*_system(**kw))


def test_a_bad_method_is_refused_before_any_work():
    with pytest.raises(ej.InputError, match="method must be one of auto, kkt, reoptimise"):
        ej.design_sensitivity(HAND, {"k": K_MAX}, ["plant.den.1"], method="newton")


def test_a_band_bound_is_re_optimised_at_its_nearest_3_decimal_neighbours():
    """A band's bound has at most 3 decimals (`Band`): 6·e^(±1e-3) is not one, so the re-optimisation's
    changed problem was refused; it now takes 6.006 and 5.994 (and divides by their log ratios)."""
    from espijax.design._sensitivity import _new_value

    tables = {"goal": [{"kind": "band", "name": "b", "upper": 6.0}], "plant": {"K": 374.0}}
    assert _new_value(tables, "goal.b.upper", math.exp(1e-3)) == (6.0, 6.006)
    assert _new_value(tables, "goal.b.upper", math.exp(-1e-3)) == (6.0, 5.994)
    assert (
        _new_value({"goal": [{"kind": "band", "name": "b", "upper": 0.001}]}, "goal.b.upper", math.exp(1e-3))[1] is None
    )
    assert _new_value(tables, "plant.K", 2.0) == (374.0, 748.0)
