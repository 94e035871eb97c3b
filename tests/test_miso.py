"""The MISO loop (q and θ measured, q̈ and the jerk from the link model) against independent references."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import CASES, assert_rel, case_params
from reference import miso_linear_solve

import espijax as ej
from espijax import MISO_LENGTH, Sensors, certify_controller, miso_loop, miso_objective_row, miso_responses

OMEGA = np.logspace(-2, 5, 300)
KEYS = ("u_nq", "u_ntheta", "u_tau", "Z")
#: sensor registry: torque sensor, observer, τ̇ filter, velocity filter, all at once
SENSORS = {
    "sensor": Sensors(),
    "observer": Sensors(observer_gain=100.0),
    "jerk-filter": Sensors(derivative_corner=300.0),
    "velocity-filter": Sensors(velocity_corner=900.0),
    "all": Sensors(observer_gain=50.0, derivative_corner=300.0, velocity_corner=2000.0),
}
MP_CASES = [c for c in CASES if "table41" in c[0] or c[0] in ("espi0-thesis", "espi2-random1", "espi4-fig41")]


def siso(variant, c, name):
    return np.asarray(ej.freqresp(ej.transfer_functions(variant, c)[name], jnp.asarray(OMEGA)))


@pytest.mark.parametrize("sensor", list(SENSORS))
@case_params(MP_CASES)
def test_miso_polynomials_equal_a_50_digit_linear_solve(name, variant, params, sensor):
    # the reference solves the 5×5 system (q, θ, q_m, τ̂, u) at each s in mpmath, with the
    # filters as rational factors: no clearing of denominators, no elimination
    s = SENSORS[sensor]
    w = np.logspace(-3, 7, 9)
    got = miso_responses(variant, ej.Controller(**params), ej.Plant(), w, s)
    ref = miso_linear_solve(variant, params, w, **s._asdict())
    for key in KEYS:
        # float64 polynomials vs 50 digits from 1e-3 to 1e7 rad/s; measured <= 2e-11 (u/n_θ with an
        # observer at 1e-3 rad/s, where the observer cancels K(θ - q) in (3.14) to O(s))
        assert_rel(got[key], np.asarray(ref[key]), 1e-9, f"{key}: scaled evaluation, 1e-3..1e7 rad/s")


@pytest.mark.parametrize("sensor", ["sensor", "observer", "all"])
def test_chi_is_the_determinant_of_the_cleared_system(sensor):
    # χ = ± det A · L · v_d(observer): the cleared rows are the rational rows times the
    # law's filter denominators and, for the observer row, the velocity filter's
    s_ = SENSORS[sensor]
    name, variant, params = CASES[6]  # ESπ2 at Table 4.1
    w = np.array([0.7, 13.0, 90.0, 2e3])
    chi_poly = miso_loop(variant, ej.Controller(**params), ej.Plant(), s_).chi
    chi = np.polyval(np.asarray(chi_poly)[::-1], 1j * w)  # plain Horner: |s| <= 2e3 keeps it accurate
    det = np.asarray(miso_linear_solve(variant, params, w, **s_._asdict())["det"])
    sw = 1j * w
    L = (1 if s_.velocity_corner is None else sw + s_.velocity_corner) * (
        1 if s_.derivative_corner is None else sw + s_.derivative_corner
    )
    if s_.observer_gain is not None and s_.velocity_corner is not None:
        L = L * (sw + s_.velocity_corner)
    ratio = chi / (det * L)
    assert_rel(np.abs(ratio), np.ones_like(w), 1e-9, "two exact expressions of the same determinant")
    assert np.allclose(ratio, ratio[0], rtol=1e-9)  # one sign for all s


@case_params(CASES)
def test_ideal_sensors_reduce_the_miso_loop_to_the_siso_loop(name, variant, params):
    # exact signals, τ̂ = τ_ext and ideal derivatives make (3.14), (3.15) exact, so the
    # MISO D = u/τ_ext and Z must equal the SISO functions D and Z
    c = ej.Controller(**params)
    r = miso_responses(variant, c, ej.Plant(), OMEGA)
    for key, ref in (("u_tau", "D"), ("Z", "Z")):
        assert_rel(r[key], siso(variant, c, ref), 1e-9, "two float64 derivations; measured <= 3e-15")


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


def test_objective_row_vmapped_over_variants_equals_the_loop():
    s_ = SENSORS["all"]
    cs = [ej.Controller(**p) for _, _, p in CASES[:5]]
    stacked = ej.Controller(*(jnp.asarray([float(c[i]) for c in cs]) for i in range(5)))
    rows = jax.vmap(lambda v, c: miso_objective_row(v, c, ej.Plant(), ej.Weight(), s_))(jnp.arange(5), stacked)
    for v, c in enumerate(cs):
        one = miso_objective_row(v, c, ej.Plant(), ej.Weight(), s_)
        assert rows.num.shape[-1] == MISO_LENGTH
        # the same arithmetic; batched products may round differently in the last bit
        np.testing.assert_allclose(np.asarray(rows.num[v]), np.asarray(one.num), rtol=1e-13, atol=0)
        np.testing.assert_allclose(np.asarray(rows.den[v]), np.asarray(one.den), rtol=1e-13, atol=0)


@pytest.mark.parametrize("sensor", ["sensor", "observer"])
def test_miso_certificate_is_the_peak_of_the_reference_responses(sensor):
    # the exact H∞ of [w_N u/n_q, w_N u/n_θ, D] is at least the largest σ̄ of the 50-digit
    # responses on a grid, and the reference at the reported peak frequency reproduces it
    s_ = SENSORS[sensor]
    name, variant, params = CASES[6]
    cert = certify_controller(variant, ej.Controller(**params), sensors=s_)
    w = np.concatenate([np.logspace(0, 3, 60), [cert.peak_frequency]])
    ref = miso_linear_solve(variant, params, w, **s_._asdict())
    wn = ej.Weight().KN / (1j * w + ej.Weight().wc) ** 3
    sigma = np.sqrt(
        np.abs(wn * np.array(ref["u_nq"])) ** 2
        + np.abs(wn * np.array(ref["u_ntheta"])) ** 2
        + np.abs(np.array(ref["u_tau"])) ** 2
    )
    assert cert.stable and np.isfinite(cert.hinf)
    assert cert.hinf >= sigma[:-1].max() * (1 - 1e-12)  # a grid never exceeds the supremum
    assert cert.hinf == pytest.approx(sigma[-1], rel=1e-9)  # the peak is where it says


def test_espi0_miso_objective_is_infinite_without_the_jerk_filter():
    c = ej.from_thesis(0, ej.thesis_vector(0, {}))
    assert not np.isfinite(certify_controller(0, c, sensors=Sensors()).hinf)  # D grows like s
    assert np.isfinite(certify_controller(0, c, sensors=Sensors(derivative_corner=300.0)).hinf)
