"""The MISO loop (q and θ measured, q̈ and the jerk from the link model): its reduction to the SISO loop."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest
from conftest import CASES, case_params

import espijax as ej
from espijax._miso import Sensors, miso_responses

OMEGA = np.logspace(-2, 5, 300)


def siso(variant, c, name):
    return np.asarray(ej.freqresp(ej.transfer_functions(variant, c)[name], jnp.asarray(OMEGA)))


@case_params(CASES)
def test_ideal_sensors_reduce_the_miso_loop_to_the_siso_loop(name, variant, params):
    # exact signals, τ̂ = τ_ext and an ideal derivative make (3.14), (3.15) exact, so the
    # numpy linear solve must equal the polynomial SISO functions D = u/τ_ext and Z
    c = ej.Controller(**params)
    r = miso_responses(variant, c, ej.Plant(), OMEGA)
    for key, ref in (("u_tau", "D"), ("Z", "Z")):
        expected = siso(variant, c, ref)
        err = np.max(np.abs(r[key] - expected) / np.abs(expected))
        assert err < 1e-9, (key, err)  # two float64 paths; measured <= 3e-15 at the Table 4.1 points


def test_a_fast_observer_tends_to_the_torque_sensor():
    c = ej.from_thesis(2, ej.thesis_vector(2, ej.TABLE_4_1[2]))
    D = siso(2, c, "D")
    errs = []
    for KO in (1e7, 1e9):
        r = miso_responses(2, c, ej.Plant(), OMEGA, Sensors(observer_gain=KO))
        errs.append(np.max(np.abs(r["u_tau"] - D) / np.abs(D)))
    # τ̂ = K_O/(s + K_O) τ_ext for exact signals: the error is ~ ω_max/K_O = 1e5/K_O
    assert errs[0] == pytest.approx(1e5 / 1e7, rel=0.05) and errs[1] == pytest.approx(1e5 / 1e9, rel=0.05)


def test_the_jerk_filter_makes_espi0_disturbance_response_proper():
    # ESπ0 needs the jerk (3.15) and so τ̇_ext: with an ideal derivative u/τ_ext grows like s
    # (its D is improper), with a first-order filter it levels off (Fig 4.18)
    c = ej.from_thesis(0, ej.thesis_vector(0, {}))
    w = np.array([1e4, 1e5, 1e6])
    ideal = np.abs(miso_responses(0, c, ej.Plant(), w)["u_tau"])
    filtered = np.abs(miso_responses(0, c, ej.Plant(), w, Sensors(derivative_corner=100.0))["u_tau"])
    assert ideal[2] / ideal[1] == pytest.approx(10.0, rel=1e-3)
    assert filtered[2] / filtered[1] == pytest.approx(1.0, rel=1e-3)
