"""`espijax export`: the testbed's discrete controller as JSON and C99, checked against the testbed
itself (the same matrices; the compiled step reproduces a recorded run's u_k), Table 3.3's K1 (the
set point's static gain) and the C compiler."""

from __future__ import annotations

import json
import shutil
import subprocess

import numpy as np
import pytest
from conftest import CASES, case_params

import espijax as ej
from espijax.testbed import (
    TESTBED_SENSORS,
    c_header,
    c_source,
    closed_loop_matrices,
    export_controller,
    make_testbed,
    simulate,
)

SOME = [c for c in CASES if c[0] in ("espi0-thesis", "espi1-table41", "espi2-table41", "espi3-table41", "espi4-fig41")]
CC = shutil.which("cc")

DRIVER = r"""
#include <stdio.h>
#include "espi_controller.h"
int main(void)
{
    espi_controller_state s;
    double qd, q, th, tau;
    espi_controller_init(&s);
    while (scanf("%lf %lf %lf %lf", &qd, &q, &th, &tau) == 4) {
        printf("%.17g\n", espi_controller_step(&s, qd, q, th, tau));
    }
    return 0;
}
"""


def controller(p):
    return ej.Controller(**{k: float(v) for k, v in p.items()})


def k1_at_dc(variant, p):
    """K1(0) of Table 3.3, written out: the static gain from q_d to ū1 (and to u: (3.19) at s = 0)."""
    if variant in (1, 2):
        return p["Km"] * p["Kq"] / (p["Km"] + p["Kq"])
    return p["Kq"]


@case_params(SOME)
def test_export_is_the_testbed_controller_with_the_set_point_first(name, variant, params):
    c = controller(params)
    ex = export_controller(variant, c, ej.Plant(), TESTBED_SENSORS, 3000.0)
    tb = make_testbed(variant, c, ej.Plant(), TESTBED_SENSORS, 3000.0)
    # the measurement columns are the testbed's (the same Jacobians, the same Tustin map)
    np.testing.assert_allclose(ex.A, tb.controller.A, rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(ex.B[:, 1:], tb.controller.B, rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(ex.C, tb.controller.C, rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(ex.D[:, 1:], tb.controller.D, rtol=1e-14, atol=1e-14)
    # the set point's static gain is K1(0) (its derivatives omitted, as the implementation does)
    n = ex.states
    dc = (ex.C @ np.linalg.solve(np.eye(n) - ex.A, ex.B[:, :1]) + ex.D[:, :1]).item()
    assert dc == pytest.approx(k1_at_dc(variant, params), rel=1e-9)
    radius = np.max(np.abs(np.linalg.eigvals(closed_loop_matrices(tb)[0])))
    assert ex.spectral_radius == radius < 1


@pytest.mark.skipif(CC is None, reason="no C compiler on this machine")
@pytest.mark.parametrize("observer", [None, 120.0], ids=["torque-sensor", "observer"])
def test_compiled_c_step_reproduces_the_testbed_run(tmp_path, observer):
    name, variant, params = next(c for c in CASES if c[0] == "espi2-table41")
    c = controller(params)
    sensors = TESTBED_SENSORS._replace(observer_gain=observer)
    ex = export_controller(variant, c, ej.Plant(), sensors, 3000.0)
    (tmp_path / "espi_controller.h").write_text(c_header(ex))
    (tmp_path / "espi_controller.c").write_text(c_source(ex))
    (tmp_path / "driver.c").write_text(DRIVER)
    flags = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic"]
    build = subprocess.run(
        [
            CC,
            *flags,
            "-O0",
            "-o",
            str(tmp_path / "run"),
            str(tmp_path / "driver.c"),
            str(tmp_path / "espi_controller.c"),
        ],
        capture_output=True,
        text=True,
    )
    assert build.returncode == 0, build.stderr
    # a recorded testbed run: 1 s of noise on q and θ and an impact at the link
    tb = make_testbed(variant, c, ej.Plant(), sensors, 3000.0)
    rng = np.random.default_rng(4)
    n = 3000
    nq, nth = rng.standard_normal(n) * 1e-4, rng.standard_normal(n) * 1e-4
    tau = np.where((np.arange(n) > 300) & (np.arange(n) < 330), 5.0, 0.0)
    run = simulate(tb, nq, nth, tau)
    y = np.column_stack([np.zeros(n), run.q + nq, run.theta + nth, tau])
    feed = "\n".join(" ".join(f"{v:.17g}" for v in row) for row in y)
    out = subprocess.run([str(tmp_path / "run")], input=feed, capture_output=True, text=True, check=True)
    u = np.array([float(v) for v in out.stdout.split()])
    assert u.shape == run.u.shape
    # the same recursion in another order of summation: rounding only, 1e-12 of the run's scale
    assert np.max(np.abs(u - run.u)) <= 1e-12 * np.max(np.abs(run.u))


def compile_c(tmp_path, ex):
    """The exported controller and DRIVER built with the strict C99 flags: the program's path."""
    (tmp_path / "espi_controller.h").write_text(c_header(ex))
    (tmp_path / "espi_controller.c").write_text(c_source(ex))
    (tmp_path / "driver.c").write_text(DRIVER)
    flags = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O0"]
    sources = [str(tmp_path / "driver.c"), str(tmp_path / "espi_controller.c")]
    build = subprocess.run([CC, *flags, "-o", str(tmp_path / "run"), *sources], capture_output=True, text=True)
    assert build.returncode == 0, build.stderr
    return str(tmp_path / "run")


@pytest.mark.skipif(CC is None, reason="no C compiler on this machine")
def test_saturating_c_export_reproduces_the_saturating_testbed(tmp_path):
    # the testbed with its ±100 N m limit and a set-point step limiter, driven past the limit
    # by a violent impact; the C step clamps u and keeps its state: the same run, sample by sample
    name, variant, params = next(c for c in CASES if c[0] == "espi2-table41")
    c = controller(params)
    sensors = TESTBED_SENSORS._replace(observer_gain=120.0)
    step = 1.0 / 3000  # 1 rad/s
    ex = export_controller(variant, c, ej.Plant(), sensors, 3000.0, torque_limit=100.0, setpoint_step=step)
    assert "clamping" in ex.metadata()["saturation"] and ex.metadata()["setpoint_step_rad"] == step
    program = compile_c(tmp_path, ex)
    tb = make_testbed(variant, c, ej.Plant(), sensors, 3000.0, saturation=100.0)
    n = 3000
    k = np.arange(n)
    rng = np.random.default_rng(5)
    nq, nth = rng.standard_normal(n) * 1e-5, rng.standard_normal(n) * 1e-5
    tau = np.where((k > 1500) & (k < 1530), 400.0, 0.0)
    q_d = np.where(k >= 20, 0.3, 0.0)  # a 0.3 rad step: 250 N m at once without the limiter
    run = simulate(tb, nq, nth, tau, q_d=q_d, setpoint_step=step)
    assert np.sum(np.abs(run.u) > 100.0) >= 10  # the impact saturates the motor for a while
    assert np.max(np.abs(run.u[:1500])) < 100.0 and run.q_d[1499] == pytest.approx(0.3)  # the limited step did not
    y = np.column_stack([q_d, run.q_read, run.theta_read, run.tau_read])
    feed = "\n".join(" ".join(f"{v:.17g}" for v in row) for row in y)
    out = subprocess.run([program], input=feed, capture_output=True, text=True, check=True)
    u = np.array([float(v) for v in out.stdout.split()])
    assert np.max(np.abs(u - run.u_applied)) <= 1e-12 * np.max(np.abs(run.u_applied))
    assert np.max(np.abs(u)) == 100.0


def test_cli_export_writes_json_and_c_and_refuses_an_unstable_rate(tmp_path, capsys):
    from espijax.cli import main

    args = ["export", "--variant", "2", "--param", "X=2.7273", "--param", "m=0.3898", "--out", str(tmp_path)]
    assert main([*args, "--format", "c", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert (
        doc["verb"] == "export" and doc["rate_hz"] == 3000.0 and doc["inputs"] == ["q_d", "q_n", "theta_n", "tau_meas"]
    )
    saved = json.loads((tmp_path / "controller.json").read_text())
    A = np.array(saved["A"])
    n = saved["states"]
    assert A.shape == (n, n) and np.array(saved["B"]).shape == (n, 4) and np.array(saved["C"]).shape == (1, n)
    # the C literals read back as the JSON's numbers, bit for bit
    src = (tmp_path / "espi_controller.c").read_text()
    body = src[src.index("A[") : src.index("};")]
    literals = [float(t) for t in body.replace("{", " ").replace("}", " ").split("=")[1].replace(",", " ").split()]
    assert literals == [v for row in saved["A"] for v in row]
    assert main([*args, "--rate", "10"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--rate 10" in err and "unstable" in err
