"""The testbed's computational delay, torque limit, quantised sensors and set-point limiter (issue 32).

References: the delayed loop closed by hand in the frequency domain (plant and controller
responses apart, the delay as z^-d), the simulated impulse response, numpy's rounding, and
hand-counted samples past the limit.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import espijax as ej
from espijax.testbed import (
    TESTBED_SENSORS,
    Quantisation,
    Run,
    band_limited_noise,
    make_testbed,
    quantisation_noise,
    sampled_response,
    simulate,
    time_at_limit,
)

ESPI2 = ej.from_thesis(2, ej.thesis_vector(2, ej.TABLE_4_1[2]))
N = 2**14  # one length for every run here: one compiled program per delay


def loop_by_hand(tb, omega, d):
    """u/n_q, u/n_θ, u/τ_ext of the loop u = K(z) (P(z) z^-d u + n + τ-terms), K and P apart."""
    A, Bc, C, D = tb.controller
    Cm = np.array([[1.0, 0, 0, 0], [0, 0, 1.0, 0], [0, 0, 0, 0]])
    out = []
    for z in np.exp(1j * omega / tb.rate):
        K = C @ np.linalg.solve(z * np.eye(A.shape[0]) - A, Bc) + D  # (1, 3): y -> u
        G = Cm @ np.linalg.solve(z * np.eye(4) - tb.phi, tb.gamma)  # (3, 2): (u, τ_ext) -> y
        loop = 1.0 - z ** (-d) * (K @ G[:, :1]).item()
        tau_path = K @ (G[:, 1] + np.array([0, 0, 1.0]))  # τ_ext at the link and on the sensor
        out.append([K[0, 0] / loop, K[0, 1] / loop, tau_path.item() / loop])
    return np.array(out)


@pytest.mark.parametrize("d", [0, 1, 3])
def test_delayed_response_equals_the_loop_closed_by_hand(d):
    tb = make_testbed(2, ESPI2, delay=d)
    # from 1 rad/s: below it the reference cancels digits in 1 - K G (the rigid-body mode makes
    # |G| ~ 1/(ωT)², 2e-10 at 0.1 rad/s), not the closed-loop solve
    w = np.logspace(0, math.log10(0.99 * math.pi * tb.rate), 40)
    got = sampled_response(tb, w)
    ref = loop_by_hand(tb, w, d)
    for j, key in enumerate(("u_nq", "u_ntheta", "u_tau")):
        err = np.max(np.abs(got[key] - ref[:, j]) / np.abs(ref[:, j]))
        assert err <= 1e-10, (key, d, err)  # measured ≤ 3e-11
    if d:  # the delay changes the loop: not the undelayed response under another name
        assert np.max(np.abs(got["u_nq"] / sampled_response(make_testbed(2, ESPI2), w)["u_nq"] - 1)) > 1e-2


@pytest.fixture(scope="module")
def delayed_impulse():
    tb = make_testbed(2, ESPI2, delay=1)
    pulse = np.zeros(N)
    pulse[0] = 1e-6
    return tb, simulate(tb, pulse)


def test_delayed_simulation_is_the_delayed_response(delayed_impulse):
    tb, run = delayed_impulse
    # the torque applied over sample k is the command of sample k - 1, clipped
    assert run.u_applied[0] == 0.0 and np.array_equal(run.u_applied[1:], np.clip(run.u[:-1], -100, 100))
    assert np.max(np.abs(run.u[-50:])) < 1e-9 * np.max(np.abs(run.u))  # decayed within the window
    H = np.fft.rfft(run.u) / 1e-6
    w = 2 * np.pi * np.fft.rfftfreq(N, 1 / tb.rate)
    pick = slice(1, None, 173)
    ref = sampled_response(tb, w[pick])["u_nq"]
    assert np.max(np.abs(H[pick] / ref - 1)) <= 1e-8


def test_white_noise_energy_is_the_impulse_response_energy(delayed_impulse):
    # Σ h_k² of the simulated impulse response against the Lyapunov sum of `quantisation_noise`
    tb, run = delayed_impulse
    delta = 2 * math.pi / 2**20
    predicted = quantisation_noise(tb._replace(quantisation=Quantisation(q_counts=2**20)))
    by_sum = math.sqrt(delta**2 / 12 * np.sum((run.u / 1e-6) ** 2))
    assert predicted["q"] == pytest.approx(by_sum, rel=1e-9)
    assert predicted["theta"] == predicted["tau"] == 0.0 and predicted["total"] == predicted["q"]


def test_quantised_sensors_read_the_nearest_level(delayed_impulse):
    tb, _ = delayed_impulse
    quant = Quantisation(q_counts=2**14, theta_counts=2**16, torque_resolution=0.05)
    tau = np.where((np.arange(N) > 100) & (np.arange(N) < 130), 7.3, 0.0)
    run = simulate(tb._replace(quantisation=quant), np.zeros(N), tau_ext=tau)
    dq, dth, dtau = quant.levels()
    assert dq == 2 * math.pi / 2**14 and dth == 2 * math.pi / 2**16 and dtau == 0.05
    assert np.array_equal(run.q_read, dq * np.round(run.q / dq))  # rounded to the nearest count
    assert np.array_equal(run.theta_read, dth * np.round(run.theta / dth))
    assert np.array_equal(run.tau_read, dtau * np.round(tau / dtau))
    assert np.unique(np.round(run.q_read / dq)).size > 3  # the link moved over several counts


@pytest.fixture(scope="module")
def noise_runs():
    tb = make_testbed(2, ESPI2)
    noise = band_limited_noise(np.random.default_rng(1), N, tb.rate)
    return tb, noise, simulate(tb, noise)


@pytest.mark.parametrize(("counts", "lo", "hi"), [(2**22, -0.3, 0.3), (2**16, -12.0, -4.0)])
def test_white_noise_model_against_the_quantised_run(noise_runs, counts, lo, hi):
    # stated tolerance: 0.3 dB where a count (1.5e-6 rad) is far below q's motion (std 8e-5 rad;
    # measured -0.07 dB at 30000 samples); where a count (9.6e-5 rad) is q's whole motion the
    # quantiser's error is q itself, not white noise, and the model over-predicts (measured -9 dB)
    tb, noise, exact = noise_runs
    tbq = tb._replace(quantisation=Quantisation(q_counts=counts, theta_counts=counts))
    run = simulate(tbq, noise)
    measured = np.sqrt(np.mean((run.u - exact.u) ** 2))
    assert lo <= 20 * math.log10(measured / quantisation_noise(tbq)["total"]) <= hi


def test_time_at_limit_counts_the_samples_past_the_limit(noise_runs):
    tb, _, _ = noise_runs
    u = np.array([0.0, 150.0, -150.0, 100.0, -100.0, 100.5, 99.9, -101.0])  # 4 past ±100 (±100 itself is not)
    run = Run(u, np.clip(u, -100, 100), *([np.zeros(8)] * 6))
    assert time_at_limit(run, tb) == {"samples": 4, "fraction": 0.5, "seconds": 4 / 3000.0}
    assert time_at_limit(run, tb._replace(saturation=120.0))["samples"] == 2


def test_a_limited_set_point_step_does_not_saturate(noise_runs):
    tb, _, _ = noise_runs
    step = np.where(np.arange(N) >= 10, 0.2, 0.0)  # over 0.116 rad: the feedthrough alone passes 100 N m
    whole = simulate(tb, np.zeros(N), q_d=step)
    d_sp = tb.setpoint[1]
    assert whole.u[10] == pytest.approx(0.2 * d_sp, rel=1e-12) and abs(whole.u[10]) > 100
    assert np.array_equal(whole.u_applied, np.clip(whole.u, -100, 100))
    assert time_at_limit(whole, tb)["samples"] >= 1
    ramp = simulate(tb, np.zeros(N), q_d=step, setpoint_step=1.0 / tb.rate)  # 1 rad/s
    assert np.max(np.abs(ramp.u)) < 100 and time_at_limit(ramp, tb)["samples"] == 0
    k = np.arange(N)
    # a ramp of 1/3000 rad a sample from sample 10 on (rounding of 600 sums: 1e-13), then exactly 0.2
    assert np.allclose(ramp.q_d, np.clip((k - 9) / tb.rate, 0, 0.2), rtol=0, atol=1e-13)
    assert ramp.q_d[9] == 0.0 and ramp.q_d[-1] == 0.2
    assert abs(ramp.q[-1] - 0.2) < 1e-3  # it still gets there (static gain K1 / K_V = 1)


def test_the_sampled_loop_refuses_bad_settings():
    for kwargs, word in (
        ({"delay": -1}, "delay"),
        ({"delay": 1.5}, "delay"),
        ({"saturation": 0.0}, "saturation"),
        ({"quantisation": Quantisation(q_counts=0)}, "q_counts"),
        ({"quantisation": Quantisation(torque_resolution=-1.0)}, "torque_resolution"),
    ):
        with pytest.raises(ej.InputError, match=word):
            make_testbed(2, ESPI2, sensors=TESTBED_SENSORS, **kwargs)
    tb = make_testbed(2, ESPI2)
    with pytest.raises(ej.InputError, match="q_d must be a 1-D array"):
        simulate(tb, np.zeros(10), q_d=np.zeros(9))
    with pytest.raises(ej.InputError, match="setpoint_step"):
        simulate(tb, np.zeros(10), setpoint_step=0.0)


@pytest.mark.parametrize(
    ("argv", "flag"),
    [
        (["testbed", "--variant", "2", "--signal", "noise", "--delay", "-1"], "--delay"),
        (["testbed", "--variant", "2", "--signal", "noise", "--delay", "1001"], "--delay"),
        (["testbed", "--variant", "2", "--signal", "noise", "--torque-limit", "0"], "--torque-limit"),
        (["testbed", "--variant", "2", "--signal", "noise", "--encoder-counts", "0"], "--encoder-counts"),
        (["testbed", "--variant", "2", "--signal", "noise", "--torque-resolution", "-1"], "--torque-resolution"),
        (["testbed", "--signal", "plant", "--torque-limit", "50"], "--torque-limit"),
        (["export", "--variant", "2", "--torque-limit", "-5"], "--torque-limit"),
        (["export", "--variant", "2", "--setpoint-rate", "0"], "--setpoint-rate"),
    ],
)
def test_the_new_flags_are_refused_in_one_line(tmp_path, capsys, argv, flag):
    from espijax.cli import main

    assert main([*argv, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("espijax: error: ") and flag in err
    assert not (tmp_path / "o").exists()  # refused before any work


def test_cli_export_emits_the_limits(tmp_path, capsys):
    import json

    from espijax.cli import main

    argv = ["export", "--variant", "2", "--format", "c", "--out", str(tmp_path), "--json"]
    assert main([*argv, "--torque-limit", "80", "--setpoint-rate", "1.5"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["torque_limit_nm"] == 80.0 and doc["setpoint_step_rad"] == 1.5 / 3000.0
    assert doc["saturation"].startswith("clamping") and doc["output"].endswith("clamped to ±80 N m")
    header = (tmp_path / "espi_controller.h").read_text()
    assert "#define ESPI_CONTROLLER_TORQUE_LIMIT 80.0" in header and "double q_d;" in header


@pytest.mark.slow
def test_cli_testbed_reports_the_time_at_the_limit_and_the_quantisation(tmp_path, capsys):
    import json

    from espijax.cli import main

    argv = ["testbed", "--variant", "2", "--param", "X=2.7273", "--param", "m=0.3898", "--signal", "noise"]
    argv += ["--seconds", "4", "--delay", "1", "--encoder-counts", str(2**22), "--torque-limit", "30"]
    assert main([*argv, "--out", str(tmp_path), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["delay_samples"] == 1 and doc["torque_limit_nm"] == 30.0
    n = 4 * 3000
    assert 0 < doc["saturated_samples"] < n  # 30 N m crops this noise test
    assert doc["time_at_limit_fraction"] == doc["saturated_samples"] / n
    assert doc["time_at_limit_s"] == doc["saturated_samples"] / 3000.0
    q = doc["quantisation"]
    assert q["measured_vs_predicted_db"] == pytest.approx(20 * math.log10(q["measured_rms_nm"] / q["predicted_rms_nm"]))
