"""Fig 4.1–4.3 machinery against the 50-digit mechanical substitution model:
forced states, closed-loop modes, stationary points of |Z|, the motor anti-resonance."""

from __future__ import annotations

import math

import mpmath as mp
import numpy as np
import pytest
import reference as ref
from conftest import CASES, assert_rel, case_params

import espijax as ej

FORCED = [c for c in CASES if c[1] != 0 and ("start" in c[0] or "fig41" in c[0] or "random0" in c[0])]
BY_NAME = {name: params for name, _, params in CASES}
FIG41 = BY_NAME["espi4-fig41"]


def _controller(p):
    return ej.Controller(**{k: np.float64(v) for k, v in p.items()})


@case_params(FORCED)
def test_substitution_states_match_the_mechanical_model(name, variant, params):
    omega = np.array([0.3, 6.7, 22.5, 44.4, 300.0])
    got = ej.substitution_states(variant, _controller(params), omega)
    for k, w in enumerate(omega):
        q, eta, qm = ref.mechanical_states(variant, params, mp.mpc(0, w))
        # 3-DoF loop vs an independent linear solve; 1e-12 evaluation + cancellation in 1/(sZ)
        assert_rel([got["q"][k], got["eta"][k], got["qm"][k]], [complex(q), complex(eta), complex(qm)], 1e-9, "float64")


def test_fig41_modes_are_singularities_of_the_mechanical_model():
    modes = ej.resonance_modes(4, _controller(FIG41))
    assert len(modes) == 3  # link, virtual mass and motor couple into three oscillatory pairs
    for md in modes:
        lam = mp.mpc(-md["zeta"] * md["omega_n"], md["omega_d"])
        # the admittance q/τ has a pole at λ: |q(λ(1+ε))| ∝ 1/ε
        a = abs(ref.mechanical_states(4, FIG41, lam * (1 + mp.mpf("1e-4")))[0])
        b = abs(ref.mechanical_states(4, FIG41, lam * (1 + mp.mpf("1e-2")))[0])
        assert 50 < a / b < 200, md  # 100 for a simple pole; float64 roots of P ~1e-12 relative


def test_fig41_oscillation_phases_follow_the_thesis_description():
    # Section 4.1.1: at the resonances M and m oscillate either in or out of phase
    modes = ej.resonance_modes(4, _controller(FIG41))
    phases = [math.degrees(np.angle(md["qm"] / md["q"])) for md in modes]
    assert abs(phases[0]) < 10 and abs(abs(phases[2]) - 180) < 10, phases


def _abs_z(variant, p, w, plant=ref.PLANT):
    return abs(ref.mechanical(variant, p, mp.mpc(0, w), plant)["Z"])


@pytest.mark.parametrize(
    "variant,params",
    [(4, FIG41), (2, BY_NAME["espi2-start"]), (3, BY_NAME["espi3-start"])],
    ids=["fig41", "espi2", "espi3"],
)
def test_impedance_extrema_are_stationary_points_of_the_mechanical_impedance(variant, params):
    ext = ej.impedance_extrema(variant, _controller(params))
    assert ext or variant != 4
    for e in ext:
        w = mp.mpf(e["omega"])
        f = lambda x: mp.log(_abs_z(variant, params, x))  # noqa: E731
        d1 = mp.diff(f, w) * w  # d log|Z| / d log ω
        d2 = mp.diff(f, w, 2) * w * w + d1
        assert abs(d1) < 1e-7, e  # Newton-polished to |φ_u| < 1e-6 on log|Z|², i.e. 5e-7 on log|Z|
        assert (d2 < 0) == (e["kind"] == "peak"), e
        assert_rel(e["Z_db"], float(20 * mp.log10(_abs_z(variant, params, w))), 1e-10, "float64 evaluation")


def test_fig41_extrema_brute_force():
    # every local extremum of the 50-digit |Z| on a dense grid is found (no missed dips or peaks)
    n = 1500
    ws = [mp.mpf(10) ** (-1 + 4 * k / (n - 1)) for k in range(n)]
    vals = [_abs_z(4, FIG41, w) for w in ws]
    found = [ws[k] for k in range(1, n - 1) if (vals[k] - vals[k - 1]) * (vals[k + 1] - vals[k]) < 0]
    ext = ej.impedance_extrema(4, _controller(FIG41))
    assert len(ext) == len(found)
    for e, w in zip(ext, found, strict=True):
        assert abs(math.log(e["omega"] / float(w))) < 4 * math.log(10) / (n - 1)  # one grid step


def test_motor_antiresonance_is_near_sqrt_k_over_b_and_opposes_the_force(quick_report):
    a = quick_report[1]["resonances"]
    # Section 4.1.1: B acts as an absorber at its resonance, √(K/B) = 8.65 rad/s for B = 5
    assert abs(a.data["motor_peak"] / math.sqrt(374 / 5.0) - 1) < 0.01
    assert abs(abs(a.data["motor_phase"]) - 180) < 20  # "180° out of phase" (ζ = 0.1 shifts it)
    heavy = {"M": 1.0, "B": 5.0, "K": 374.0}
    p = {"Kq": 200.0, "Km": 2000.0, "Dq": 0.7 * 2 * math.sqrt(200.0), "Deta": 0.1 * 2 * math.sqrt(374 * 5.0), "m": 0.1}
    w = mp.mpf(a.data["motor_peak"])
    d1 = mp.diff(lambda x: mp.log(_abs_z(4, p, x, heavy)), w)
    assert abs(d1 * w) < 1e-7
