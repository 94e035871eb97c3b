"""The damped plant (spring damping dK, motor and link friction dtheta, dq) against the 50-digit
references of `reference.py` extended with the dampers: SISO chain, MISO linear solve, the exact
loops of the proof stage, the testbed's plant, the command line."""

from __future__ import annotations

import json
import math
from fractions import Fraction

import jax.numpy as jnp
import mpmath as mp
import numpy as np
import pytest
from conftest import CASES, case_params
from reference import miso_linear_solve, three_dof

import espijax as ej
from espijax.testbed import plant_matrices

OMEGA = np.array([0.2, 3.0, 25.0, 40.0, 180.0, 3e3, 1e5])
#: damped plants: a light and a heavy set of dampers, one with a damper 0
PLANTS = {
    "light": {"M": 1.0, "B": 0.598, "K": 374.0, "dK": 0.8, "dtheta": 0.3, "dq": 0.05},
    "heavy": {"M": 0.8, "B": 0.5, "K": 420.0, "dK": 6.0, "dtheta": 2.5, "dq": 0.0},
}
SOME = [c for c in CASES if c[0] in ("espi0-thesis", "espi1-table41", "espi2-table41", "espi3-random1", "espi4-fig41")]


def controller(p):
    return ej.Controller(**{k: jnp.float64(v) for k, v in p.items()})


def plant_of(d):
    return ej.Plant(**d)


@pytest.mark.parametrize("plant", PLANTS, ids=list(PLANTS))
@case_params(SOME)
def test_siso_loop_of_a_damped_plant_matches_the_50_digit_chain(name, variant, params, plant):
    pl = PLANTS[plant]
    tfs = ej.transfer_functions(variant, controller(params), plant_of(pl))
    ref = [three_dof(variant, params, mp.mpc(0, w), pl) for w in OMEGA]
    for key in ("S", "T", "N", "D", "R", "Z", "G", "Gd"):
        got = np.asarray(ej.freqresp(tfs[key], jnp.asarray(OMEGA)))
        want = np.array([complex(r[key]) for r in ref])
        # the closed-loop polynomials are exact up to float64 rounding: 1e-10 relative (as undamped)
        np.testing.assert_allclose(got, want, rtol=1e-10, err_msg=key)


@pytest.mark.parametrize("plant", PLANTS, ids=list(PLANTS))
@case_params(SOME[1:3])
def test_miso_loop_of_a_damped_plant_matches_the_50_digit_linear_solve(name, variant, params, plant):
    pl = PLANTS[plant]
    sensors = ej.Sensors(observer_gain=80.0, velocity_corner=1500.0)
    tfs = ej.miso_transfer_functions(variant, controller(params), plant_of(pl), ej.Reference(), sensors)
    ref = miso_linear_solve(variant, params, OMEGA, plant=pl, **sensors._asdict())
    for key, ref_key in (("u_nq", "u_nq"), ("u_ntheta", "u_ntheta"), ("D", "u_tau"), ("Z", "Z")):
        got = np.asarray(ej.freqresp(tfs[key], jnp.asarray(OMEGA)))
        np.testing.assert_allclose(got, np.asarray(ref[ref_key]), rtol=1e-9, err_msg=key)


def test_undamped_plant_is_the_dampers_at_zero():
    c = controller(CASES[6][2])
    a = ej.transfer_functions(2, c, ej.Plant(1.0, 0.598, 374.0))
    b = ej.transfer_functions(2, c, ej.Plant(1.0, 0.598, 374.0, 0.0, 0.0, 0.0))
    for key in a:
        assert np.array_equal(np.asarray(a[key].num), np.asarray(b[key].num)), key
        assert np.array_equal(np.asarray(a[key].den), np.asarray(b[key].den)), key


@pytest.mark.parametrize("plant", PLANTS, ids=list(PLANTS))
def test_exact_loops_of_a_damped_plant_match_the_50_digit_models(plant):
    pl = PLANTS[plant]
    name, variant, params = CASES[6]  # ESπ2, Table 4.1
    exact_plant = tuple(Fraction(pl[k]) for k in ej.PLANT_KEYS)
    c = ej.exact_controller(variant, params)
    lp = ej.exact_siso_loop(
        variant, c, exact_plant, (Fraction(200.0), Fraction(0.7)), (Fraction(150.0), Fraction(100.0))
    )
    for w in OMEGA[:5]:
        x = Fraction(float(w)) ** 2
        f, g = lp.objective
        sigma2 = sum(Fraction(a) * x**k for k, a in enumerate(f)) / sum(Fraction(a) * x**k for k, a in enumerate(g))
        s = mp.mpc(0, float(w))
        r = three_dof(variant, params, s, pl)
        ref = abs(150.0 / (s + 100) ** 3 * r["N"]) ** 2 + abs(r["D"]) ** 2
        assert abs(mp.mpf(sigma2.numerator) / sigma2.denominator / ref - 1) < mp.mpf(10) ** -35


@pytest.mark.parametrize("plant", PLANTS, ids=list(PLANTS))
def test_testbed_plant_has_the_damped_transfer_functions(plant):
    pl = PLANTS[plant]
    A, B = plant_matrices(plant_of(pl))
    tfs = ej.transfer_functions(1, controller(CASES[5][2]), plant_of(pl))
    for w in OMEGA:
        x = np.linalg.solve(1j * w * np.eye(4) - A, B)  # state response to (u, τ_ext)
        g, gd = (complex(ej.freqresp(tfs[k], jnp.asarray([w]))[0]) for k in ("G", "Gd"))
        assert x[0, 0] == pytest.approx(g, rel=1e-9) and x[0, 1] == pytest.approx(gd, rel=1e-9)


def test_cli_takes_the_dampers_and_proves_the_damped_point(capsys, tmp_path):
    from espijax.cli import main

    code = main(["evaluate", "--variant", "2", "--plant", "dK=0.8,dtheta=0.3,dq=0.05", "--json"])
    out = capsys.readouterr()
    assert code == 0, out.err
    doc = json.loads(out.out)
    assert doc["problem"]["plant"] == {"M": 1.0, "B": 0.598, "K": 374.0, "dK": 0.8, "dtheta": 0.3, "dq": 0.05}
    pl = PLANTS["light"]
    params = {k: doc["params"][k] for k in ("Kq", "Km", "Dq", "Deta", "m")}
    ref = [
        math.sqrt(abs(150.0 / (1j * w + 100) ** 3 * complex(r["N"])) ** 2 + abs(complex(r["D"])) ** 2)
        for w in np.logspace(0, 4, 200)
        for r in [three_dof(2, params, mp.mpc(0, w), pl)]
    ]
    assert doc["hinf"] >= max(ref) * (1 - 1e-12)  # the exact peak is never below a dense grid
    path = tmp_path / "damped.json"
    path.write_text(out.out)
    assert main(["verify", str(path)]) == 0  # the proof rebuilds the damped loop from the echo
    capsys.readouterr()
    for bad in ("dK=-1", "dq=nan", "dtheta=1e400"):
        assert main(["evaluate", "--variant", "2", "--plant", bad]) == 2
        assert "--plant" in capsys.readouterr().err


def test_exact_miso_loop_of_a_damped_plant_matches_the_50_digit_linear_solve():
    pl = PLANTS["heavy"]
    name, variant, params = CASES[8]  # ESπ4, Table 4.1
    sensors = {"observer_gain": 80.0, "velocity_corner": 1500.0}
    exact_plant = tuple(Fraction(pl[k]) for k in ej.PLANT_KEYS)
    c = ej.exact_controller(variant, params)
    lp = ej.exact_miso_loop(
        variant, c, exact_plant, (Fraction(200.0), Fraction(0.7)), (Fraction(150.0), Fraction(100.0)), sensors
    )
    ref = miso_linear_solve(variant, params, OMEGA, plant=pl, **sensors)
    for k, w in enumerate(OMEGA):
        x = Fraction(float(w)) ** 2
        f, g = lp.objective
        sigma2 = float(
            sum(Fraction(a) * x**i for i, a in enumerate(f)) / sum(Fraction(a) * x**i for i, a in enumerate(g))
        )
        wn2 = 150.0**2 / abs(1j * w + 100.0) ** 6
        want = wn2 * (abs(ref["u_nq"][k]) ** 2 + abs(ref["u_ntheta"][k]) ** 2) + abs(ref["u_tau"][k]) ** 2
        assert sigma2 == pytest.approx(want, rel=1e-10)  # the reference is rounded to complex128
