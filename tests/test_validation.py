"""The Python API refuses bad concrete input at its public entry points with an `InputError`
(a `ValueError`) that names the argument; traced values inside jit are not checked."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import espijax as ej

C2 = ej.from_thesis(2, ej.thesis_vector(2, {}))
W = np.logspace(0, 2, 5)

BAD_CALLS = {
    "evaluate, negative link inertia": (lambda: ej.evaluate(2, C2, plant=ej.Plant(M=-1.0)), "plant.M"),
    "evaluate, NaN stiffness": (lambda: ej.evaluate(2, C2, plant=ej.Plant(K=math.nan)), "plant.K"),
    "evaluate, negative band": (lambda: ej.evaluate(2, C2, band=-1.0), "band"),
    "evaluate, zero weight corner": (lambda: ej.evaluate(2, C2, weight=ej.Weight(wc=0.0)), "weight.wc"),
    "evaluate, unknown variant": (lambda: ej.evaluate(7, C2), "variant"),
    "evaluate, negative virtual mass": (lambda: ej.evaluate(2, C2._replace(m=-0.1)), "controller.m"),
    "frequency_responses, negative M": (
        lambda: ej.frequency_responses(2, C2, W, plant=ej.Plant(M=-1.0)),
        "plant.M",
    ),
    "frequency_responses, infinite Dq": (lambda: ej.frequency_responses(2, C2._replace(Dq=math.inf), W), "Dq"),
    "from_thesis, negative X": (lambda: ej.from_thesis(2, [-1.0, 0.1]), "theta[0]"),
    "from_thesis, zero reference damping": (
        lambda: ej.from_thesis(2, [3.0, 0.1], ref=ej.Reference(zeta=0.0)),
        "ref.zeta",
    ),
    "thesis_vector, negative X": (lambda: ej.thesis_vector(2, {"X": -1.0}), "X"),
    "free_controller, negative Kq": (lambda: ej.free_controller(2, {"Kq": -5.0}), "Kq"),
    "optimize, no starts": (lambda: ej.optimize((2,), starts=0), "starts"),
    "optimize, a 20-digit seed": (lambda: ej.optimize((2,), starts=1, seed=10**20), "seed"),
    "optimize, ESπ0": (lambda: ej.optimize((0,), starts=1), "ESπ0"),
    "optimize, negative band": (lambda: ej.optimize((2,), starts=1, band=-1.0), "band"),
    "certify_controller, NaN damping": (lambda: ej.certify_controller(2, C2._replace(Dq=math.nan)), "controller.Dq"),
    "make_testbed, negative rate": (lambda: ej.make_testbed(2, C2, rate=-1.0), "rate"),
    "run_experiment, a run too long to hold": (lambda: ej.run_experiment(2, C2, seconds=1e9), "seconds"),
    "run_experiment, one impact": (lambda: ej.run_experiment(2, C2, signal="impact", seconds=4.0), "impacts"),
    "run_experiment, one noise segment": (lambda: ej.run_experiment(2, C2, seconds=2.0), "segments"),
}


@pytest.mark.parametrize("call,names", BAD_CALLS.values(), ids=list(BAD_CALLS))
def test_bad_concrete_input_is_an_input_error_naming_it(call, names):
    with pytest.raises(ej.InputError, match=names.replace("[", r"\[").replace("]", r"\]")):
        call()


def test_input_error_is_a_value_error():
    assert issubclass(ej.InputError, ValueError) and issubclass(ej.ConfigError, ej.InputError)


def test_traced_values_are_not_checked():
    # inside jit the plant is traced: no check, the kernel runs (and its result is the caller's business)
    z = jax.jit(lambda M: ej.frequency_responses(2, C2, jnp.asarray(W), ej.Plant(M=M))["Z"])(-1.0)
    assert z.shape == W.shape


def test_valid_input_passes_unchanged():
    ev = ej.evaluate(2, C2)
    assert ev.stable and math.isfinite(ev.hinf)


def test_an_overflow_is_a_numerical_failure_not_instability(capsys):
    # X = 1e300 makes K_m = K_V (X + 1) ~ 2e302, and the closed-loop products overflow float64
    c = ej.from_thesis(2, ej.thesis_vector(2, {"X": 1e300}))
    with pytest.raises(ej.NumericalError, match="overflow"):
        ej.evaluate(2, c)
    from espijax.cli import main

    assert main(["evaluate", "--variant", "2", "--param", "X=1e300"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("espijax: numerical failure:")


def test_an_overflowing_testbed_is_a_numerical_failure(capsys, tmp_path):
    from espijax.cli import main

    code = main(
        [
            "testbed",
            "--variant",
            "2",
            "--param",
            "X=1e300",
            "--signal",
            "noise",
            "--seconds",
            "4",
            "--out",
            str(tmp_path),
        ]
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 1 and len(err) == 1 and err[0].startswith("espijax: numerical failure:"), err
