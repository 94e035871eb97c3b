"""The virtual testbed: discretisations, convergence to the continuous loop, estimates, saturation."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import assert_rel
from scipy.signal import cont2discrete

import espijax as ej
from espijax import (
    Sensors,
    controller_matrices,
    make_testbed,
    miso_responses,
    plant_matrices,
    run_experiment,
    sampled_response,
    simulate,
    summarise_experiment,
    tustin,
    zoh,
)

ESPI2 = ej.from_thesis(2, ej.thesis_vector(2, {"X": 2.71935, "m": 0.390913}))  # the certified ESπ2 optimum
FILTERED = Sensors(velocity_corner=500.0, derivative_corner=500.0)
OBSERVER = Sensors(observer_gain=100.0, velocity_corner=500.0)


def test_zoh_and_tustin_equal_scipy():
    # scipy's cont2discrete is an independent implementation of both maps
    T = 1 / 3000
    A, B = plant_matrices(ej.Plant())
    phi, gamma = zoh(A, B, T)
    ref = cont2discrete((A, B, np.eye(4), np.zeros((4, 2))), T, method="zoh")
    assert_rel(phi, ref[0], 1e-12, "expm of the same block matrix")
    np.testing.assert_allclose(gamma, ref[1], rtol=1e-11, atol=1e-16)  # atol: structural zeros
    Ac, Bc, Cc, Dc = controller_matrices(2, ESPI2, ej.Plant(), OBSERVER)
    d = tustin(Ac, Bc, Cc, Dc, T)
    ref = cont2discrete((Ac, Bc, Cc, Dc), T, method="bilinear")
    for got, want in zip(d, ref[:4], strict=True):
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12 * np.max(np.abs(want)))  # same formulas


@pytest.mark.parametrize("variant", [0, 1, 2, 3, 4])
def test_time_domain_controller_equals_the_miso_polynomials(variant):
    # the controller written as the implementation computes it (filters, observer, q_m states)
    # is an independent derivation of u = (r_q q_n + r_θ θ_n + c τ)/d: compare through the
    # open-loop map, via the continuous closed loop built from its matrices
    c = ej.from_thesis(variant, ej.thesis_vector(variant, ej.TABLE_4_1.get(variant, {})))
    sensors = Sensors(observer_gain=50.0, derivative_corner=500.0, velocity_corner=2000.0)
    A, B, C, D = controller_matrices(variant, c, ej.Plant(), sensors)
    Ap, Bp = plant_matrices(ej.Plant())
    Cm = np.array([[1.0, 0, 0, 0], [0, 0, 1.0, 0], [0, 0, 0, 0]])
    # continuous closed loop, inputs (n_q, n_θ, τ): u = C x_c + D (Cm x_p + n + e_τ τ)
    Bu, Bt = Bp[:, :1], Bp[:, 1:]
    A_cl = np.block([[Ap + Bu @ D @ Cm, Bu @ C], [B @ Cm, A]])
    inputs = np.array([[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]])
    B_cl = np.vstack([Bu @ D @ inputs + np.hstack([np.zeros((4, 2)), Bt]), B @ inputs])
    C_cl, D_cl = np.hstack([D @ Cm, C]), D @ inputs
    w = np.logspace(-1, 4, 25)
    H = np.stack([C_cl @ np.linalg.solve(1j * wk * np.eye(A_cl.shape[0]) - A_cl, B_cl) + D_cl for wk in w])[:, 0]
    ref = miso_responses(variant, c, ej.Plant(), w, sensors)
    for j, key in enumerate(("u_nq", "u_ntheta", "u_tau")):
        assert_rel(H[:, j], ref[key], 1e-7, f"{key}: dense state-space solve vs scaled polynomials")


def test_the_sampled_loop_converges_to_the_continuous_one():
    w = np.logspace(0, 3.5, 12)
    ref = miso_responses(2, ESPI2, ej.Plant(), w, FILTERED)
    errs = {}
    for rate in (3000.0, 6000.0, 12000.0, 24000.0):
        got = sampled_response(make_testbed(2, ESPI2, sensors=FILTERED, rate=rate), w)
        errs[rate] = {k: float(np.max(np.abs(got[k] / ref[k] - 1))) for k in ("u_nq", "u_tau")}
    for key in ("u_nq", "u_tau"):
        e = [errs[r][key] for r in sorted(errs)]
        assert all(b < a for a, b in zip(e, e[1:], strict=False)), (key, e)
        # Tustin is second order, the hold's half-sample delay in the loop first order, so
        # the error ends first order: a doubling of the rate halves it (measured 2.00 for both)
        assert e[-2] / e[-1] == pytest.approx(2.0, rel=0.2), (key, e)
    assert max(errs[24000.0].values()) < 2e-3  # measured 1.1e-3 and 1.2e-3 up to 3162 rad/s


def test_simulation_equals_the_sampled_transfer_function():
    # a unit pulse on n_q: the simulated u is the closed loop's impulse response, whose DFT
    # over a long window is the sampled frequency response (the loop has decayed by then)
    tb = make_testbed(2, ESPI2, sensors=FILTERED)
    n = 2**16
    pulse = np.zeros(n)
    pulse[0] = 1e-6  # small enough that u stays below the saturation
    run = simulate(tb, pulse)
    assert np.array_equal(run.u, run.u_applied)
    assert np.max(np.abs(run.u[-100:])) < 1e-8 * np.max(np.abs(run.u))  # decayed
    H = np.fft.rfft(run.u) / 1e-6
    w = 2 * np.pi * np.fft.rfftfreq(n, 1 / tb.rate)
    pick = slice(1, None, 97)
    assert_rel(H[pick], sampled_response(tb, w[pick])["u_nq"], 1e-8, "FFT of a decayed impulse response")


def test_noise_estimate_matches_the_analytic_miso_response():
    exp = run_experiment(2, ESPI2, sensors=FILTERED, signal="noise", seconds=32.0)
    s = summarise_experiment(exp)
    assert s["saturated_samples"] == 0  # 1e-9 W/Hz does not crop u here, as on the testbed
    assert s["coherent_bins"] >= 0.99 * s["bins"]  # a noiseless linear loop: γ² ≈ 1
    # stated tolerance: 1 dB wherever γ² >= 0.9 (measured 0.77 dB, at the 28 rad/s notch,
    # where Hann leakage over 3.1 rad/s bins fills the dip), 0.1 dB on 95 % of the bins
    assert s["max_deviation_from_miso_db"] <= 1.0
    assert s["p95_deviation_from_miso_db"] <= 0.1


def test_impact_estimate_matches_the_analytic_miso_response_with_an_observer():
    exp = run_experiment(2, ESPI2, sensors=OBSERVER, signal="impact", seconds=32.0)
    s = summarise_experiment(exp)
    assert s["saturated_samples"] == 0 and s["peak_control_effort_nm"] < 100.0
    est = exp.estimate
    ok = (est.coherence >= 0.9) & (est.omega > 0)
    dev = np.abs(20 * np.log10(np.abs(est.h1[ok]) / np.abs(exp.miso[ok])))
    # stated tolerance: 95 % of the coherent bins within 1.5 dB, all within 4 dB; the exponential
    # window adds damping 1/(0.25·4 s) = 1 1/s, which shallows the notches (measured 1.35 / 2.6 dB)
    assert ok.sum() > 50
    assert np.percentile(dev, 95) <= 1.5 and dev.max() <= 4.0
    # where the pulse has no energy the background noise wins and the coherence drops
    assert est.coherence[est.omega > 3000].mean() < 0.9


def test_saturation_clips_the_applied_torque():
    tb = make_testbed(2, ESPI2, sensors=FILTERED)
    tau = np.zeros(3000)
    tau[100:112] = 2000.0  # a violent impact
    run = simulate(tb, np.zeros(3000), tau_ext=tau)
    assert np.max(np.abs(run.u)) > 100.0
    assert np.max(np.abs(run.u_applied)) == pytest.approx(100.0, abs=0)
    assert np.all(np.abs(run.u_applied) <= 100.0)


def test_the_testbed_refuses_what_cannot_be_sampled():
    with pytest.raises(ValueError, match="velocity filter"):
        make_testbed(2, ESPI2, sensors=Sensors())
    with pytest.raises(ValueError, match="jerk"):
        make_testbed(0, ej.from_thesis(0, ej.thesis_vector(0, {})), sensors=Sensors(velocity_corner=500.0))
    with pytest.raises(ValueError, match="rate"):
        make_testbed(2, ESPI2, sensors=FILTERED, rate=-1.0)
