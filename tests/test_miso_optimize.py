"""Optimisation under the MISO noise model: the surrogate's gradient and limit (default suite);
end to end, certificates, an independent scan and the CLI path (slow: `pytest -m slow`)."""

from __future__ import annotations

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import central_differences

import espijax as ej
from espijax import certify_controller

SENSOR = ej.Sensors()  # torque sensor, ideal derivatives


def miso_problem(variant, sensors):
    from espijax import sensor_arrays

    return ej.Problem(
        variant=jnp.asarray(variant),
        plant=ej.Plant(*map(jnp.float64, ej.Plant())),
        ref=ej.Reference(*map(jnp.float64, ej.Reference())),
        weight=ej.Weight(*map(jnp.float64, ej.Weight())),
        band=jnp.float64(6.0),
        sensors=sensor_arrays(sensors),
    )


_CFG = ej.SurrogateConfig()
# one compiled kernel for values and gradients
_surrogate = jax.jit(jax.value_and_grad(lambda prob, z: ej.surrogate(prob, z, False, _CFG), argnums=1))


def test_miso_surrogate_gradient_matches_finite_differences():
    # the differentiable path of the MISO model (row of 3, χ barrier, MISO Z in the penalty);
    # observer and velocity filter on, off the start point so the penalty is active
    prob = miso_problem(2, ej.Sensors(observer_gain=100.0, velocity_corner=2000.0))
    z0 = jnp.log(ej.thesis_vector(2, {"X": 3.0, "m": 0.3})) + 0.05
    g = np.asarray(_surrogate(prob, z0)[1])
    h = 1e-6
    f = lambda z: float(_surrogate(prob, z)[0])  # noqa: E731
    fd = central_differences(f, z0, h)
    # central differences, h = 1e-6 in log space: truncation ~h² and rounding ~eps/h
    np.testing.assert_allclose(g, fd, rtol=2e-6, atol=1e-8)
    assert np.all(np.isfinite(g))


def test_miso_soft_objective_tends_to_the_exact_objective():
    # J_τ >= log of the grid max, and for τ -> 0 it approaches log ‖·‖∞ from the exact peak
    # search (the surrogate grid 1..1e4 rad/s contains the MISO peak at 54 rad/s)
    prob = miso_problem(2, SENSOR)
    named = {"X": 2.71935, "m": 0.390913}
    z = jnp.log(ej.thesis_vector(2, named))
    exact = certify_controller(2, ej.from_thesis(2, ej.thesis_vector(2, named)), sensors=SENSOR).hinf
    soft_at = jax.jit(lambda tau: ej.soft_objective(prob, ej.controller_from_z(prob, z, False), tau))
    soft = [float(jnp.exp(soft_at(jnp.float64(t)))) for t in (0.05, 0.01, 1e-4)]
    assert soft[0] > soft[1] > soft[2]
    assert soft[2] == pytest.approx(exact, rel=2e-3)  # the 160-point grid's distance to the peak


@pytest.fixture(scope="module")
def espi2():
    (r,) = ej.optimize([2], starts=8, sensors=SENSOR)
    return r


@pytest.mark.slow  # the MISO optimize pipeline compiles for 60 s on 2 cores
def test_the_miso_optimum_is_certified_by_the_per_controller_path(espi2):
    b = espi2.best
    assert b is not None and b.stable and b.margin_db <= 0
    ct = certify_controller(2, b.controller, sensors=SENSOR)  # physical parameters, one point
    assert ct.certified
    assert ct.hinf == pytest.approx(b.hinf, rel=1e-9)  # same exact machinery, another entry point
    # the SISO certificate of the same controller is a different number: the model matters
    assert certify_controller(2, b.controller).hinf > 1.5 * b.hinf


@pytest.mark.slow  # the MISO optimize pipeline compiles for 60 s on 2 cores
def test_no_point_of_an_independent_scan_beats_the_miso_optimum(espi2):
    # a 21 × 21 log grid of (X, m/M) around the optimum, each point certified on its own:
    # a feasible grid point better than the optimum would mean the optimiser missed it
    b = espi2.best
    X0, m0 = b.named["X"], b.named["m"]
    best_grid = np.inf
    for X in X0 * np.logspace(-0.3, 0.3, 21):
        for m in m0 * np.logspace(-0.5, 0.5, 21):
            ct = certify_controller(2, ej.from_thesis(2, ej.thesis_vector(2, {"X": X, "m": m})), sensors=SENSOR)
            if ct.certified:
                best_grid = min(best_grid, ct.hinf)
    assert np.isfinite(best_grid)
    assert b.hinf <= best_grid * (1 + 1e-9)


@pytest.mark.slow  # the MISO optimize pipeline compiles for 60 s on 2 cores
def test_cli_optimize_miso_json_matches_the_api(espi2, capsys):
    from espijax.cli import main

    ideal = ["--velocity-corner", "ideal", "--derivative-corner", "ideal"]  # SENSOR's; the CLI's default is 500 rad/s
    code = main(["optimize", "--variant", "2", "--starts", "8", "--noise-model", "miso", *ideal, "--json"])
    out = capsys.readouterr()
    assert code == 0, out.err
    (data,) = json.loads(out.out)["variants"]
    assert data["noise_model"] == "miso" and data["sensors"]["observer_gain"] is None
    assert data["hinf"] == pytest.approx(espi2.best.hinf, rel=1e-12)  # same seed, same kernels
    assert "table_4_1" not in data  # the SISO comparison is not printed for the MISO model
    # the MISO optimum is proven on the MISO loop (χ with observer and filters rebuilt exactly)
    proof = data["proof"]
    assert proof["certified"] and proof["grid_band"] == "inside"
    assert proof["hinf_enclosure"][0] * (1 - 1e-12) <= data["hinf"] <= proof["hinf_enclosure"][1]
