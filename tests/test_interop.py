"""Interop: transfer functions in numpy's descending form for scipy.signal and python-control,
and the 3-DoF controller terms K_v, K_y, K_τ, checked through scipy's own evaluation."""

from __future__ import annotations

import sys
import types

import numpy as np
import pytest
from conftest import STABLE_CASES, assert_rel, case_params
from scipy import signal

import espijax as ej

W = np.logspace(-1, 3, 41)


def scipy_response(tf: ej.Rational, w=W) -> np.ndarray:
    """scipy.signal.freqs of the exported coefficients (proper or not: K_v and K_τ are improper)."""
    return signal.freqs(*tf.to_scipy(), worN=w)[1]


@case_params(STABLE_CASES)
def test_scipy_evaluates_the_closed_loop_like_espijax(name, variant, params):
    c = ej.Controller(**params)
    tfs = ej.transfer_functions(variant, c)
    ours = ej.frequency_responses(variant, c, W)
    for key in ("S", "T", "N", "D", "R", "Z"):
        # scipy evaluates the unscaled descending coefficients by Horner: ~1e-10 here
        assert_rel(scipy_response(tfs[key]), ours[key], 1e-8, f"{key}: scipy polyval of the same coefficients")


@case_params(STABLE_CASES)
def test_the_controller_terms_give_the_closed_loop(name, variant, params):
    # u = K_v q_d - K_y q + K_τ τ_ext on q = G u + G_d τ_ext: S = 1/(1 + K_y G),
    # R = K_v G S, D = (K_τ - K_y G_d) S, all evaluated by scipy from the exported coefficients
    c = ej.Controller(**params)
    k = ej.controller_transfer_functions(variant, c)
    tfs = ej.transfer_functions(variant, c)
    Ky, Kv, Kt = (scipy_response(k[n]) for n in ("K_y", "K_v", "K_tau"))
    G, Gd = scipy_response(tfs["G"]), scipy_response(tfs["Gd"])
    S = 1 / (1 + Ky * G)
    ours = ej.frequency_responses(variant, c, W)
    assert_rel(S, ours["S"], 1e-8, "S from K_y and G")
    assert_rel(Kv * G * S, ours["R"], 1e-8, "R from K_v, K_y and G")
    assert_rel((Kt - Ky * Gd) * S, ours["D"], 1e-8, "D from K_τ, K_y, G and G_d")


def test_coefficients_are_descending_and_trimmed():
    r = ej.Rational(np.array([1.0, 2.0, 0.0, 0.0]), np.array([3.0, 0.0, 5.0, 0.0]))
    num, den = r.coefficients()
    np.testing.assert_array_equal(num, [2.0, 1.0])
    np.testing.assert_array_equal(den, [5.0, 0.0, 3.0])
    row = ej.objective_row(2, ej.from_thesis(2, ej.thesis_vector(2, {})))
    nums, _ = row.coefficients()
    assert isinstance(nums, list) and len(nums) == 2
    with pytest.raises(ej.InputError, match="row"):
        row.to_scipy()


def test_to_control_hands_the_coefficients_to_python_control(monkeypatch):
    # python-control is never a dependency: a stand-in module records what to_control passes it
    made = []
    fake = types.SimpleNamespace(TransferFunction=lambda num, den: made.append((num, den)) or "tf")
    monkeypatch.setitem(sys.modules, "control", fake)
    tf = ej.transfer_functions(2, ej.from_thesis(2, ej.thesis_vector(2, {})))["S"]
    assert tf.to_control() == "tf"
    np.testing.assert_array_equal(made[0][0], tf.to_scipy()[0])
    np.testing.assert_array_equal(made[0][1], tf.to_scipy()[1])
    monkeypatch.setitem(sys.modules, "control", None)  # not installed
    with pytest.raises(ej.InputError, match="python-control"):
        tf.to_control()


MISO_SENSORS = {
    "sensor": ej.Sensors(),
    "observer": ej.Sensors(observer_gain=100.0, velocity_corner=500.0),
    "filters": ej.Sensors(velocity_corner=300.0, derivative_corner=400.0),
}


@pytest.mark.parametrize("sensor", list(MISO_SENSORS))
@case_params([c for c in STABLE_CASES if "start" in c[0]])
def test_the_miso_controller_rows_close_to_the_miso_loop(name, variant, params, sensor):
    # u = C_q q_n + C_θ θ_n + C_τ τ_meas on the plant (θ/u = (M s² + K)/d_G, G = K/d_G,
    # θ from the link equation): the loop's u/n_q, u/n_θ, u/τ_ext follow, evaluated by scipy
    c, s_ = ej.Controller(**params), MISO_SENSORS[sensor]
    rows = ej.miso_controller(variant, c, ej.Plant(), s_)
    Cq, Ct, Cs = (scipy_response(rows[k]) for k in ("u_qn", "u_thetan", "u_tau"))
    tfs = ej.transfer_functions(variant, c)
    G, Gd = scipy_response(tfs["G"]), scipy_response(tfs["Gd"])
    M, K = 1.0, 374.0
    link = (M * (1j * W) ** 2 + K) / K  # θ = link q - τ/K
    loop = 1 - Cq * G - Ct * link * G
    ours = ej.miso_responses(variant, c, ej.Plant(), W, s_)
    assert_rel(Cq / loop, ours["u_nq"], 1e-7, "u/n_q from the controller rows")
    assert_rel(Ct / loop, ours["u_ntheta"], 1e-7, "u/n_θ from the controller rows")
    u_tau = (Cq * Gd + Ct * (link * Gd - 1 / K) + Cs) / loop
    assert_rel(u_tau, ours["u_tau"], 1e-7, "u/τ_ext from the controller rows")
