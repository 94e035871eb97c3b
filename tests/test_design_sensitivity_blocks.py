"""Sensitivities of a design optimum to a block's constants (issue 30 `sensitivity`: any data of the problem).

An ESπ block's model of the joint (``controller.0.model = [M, B, K]``), the 3-DoF law's K_V (``controller.0.Kv``)
and a fixed parameter's value are data of the problem file: the KKT method differentiates in them (the constant
enters the float law as a traced number, `problem_numbers`' ``blocks``), exact re-optimisation checks it. References,
independent of the KKT code: central differences of exact re-optimisations (`method="reoptimise"`: each changed
problem rebuilt from its file, polished and certified), and the thesis pipeline's own KKT sensitivity
(`espijax.optimum_sensitivity`, the tuning stage's loop), whose K_V moves the law's rules and the reference
Z_V = (M s² + D_V s + K_V)/s together: the design problem's elasticities to the block's K_V and the reference's
K_V and D_V = 2ζ√(K_V M) (so ∂log D_V/∂log K_V = 1/2) must add up to it.
"""

from __future__ import annotations

import copy
import json
from pathlib import Path

import jax
import numpy as np
import pytest
from conftest import HAND_LOOP_TOML

import espijax as ej
from espijax.design._kkt import NotSmooth, problem_numbers
from espijax.design._sensitivity import _number_derivative

PROBLEMS = Path(__file__).resolve().parents[1] / "experiments" / "problems"
#: `espijax optimize --variant 2`'s ESπ2 optimum (the README's first block): certified on the design problem too
ESPI2 = {"X": 2.7193532303315426, "m": 0.3909134396276584}


@pytest.fixture(scope="module")
def espi2():
    return ej.read_problem(str(PROBLEMS / "thesis_table41_espi2.toml"))


def test_a_blocks_constant_is_a_number_the_kkt_method_differentiates(espi2):
    """d numbers/d log K_V (the problem rebuilt at K_V e^(±1e-5)) is K_V on the block's K_V and 0 on every other
    number: the constant is carried by `problem_numbers` (before, the path was refused by the KKT method). The
    3-DoF law's model M is refused there with the reason: a model other than the plant's leaves the law's ideal
    derivatives uncancelled, J* = ∞."""
    problem, tables = espi2
    n0 = problem_numbers(problem)
    assert set(n0["blocks"][0]) == {"model", "Kv"}
    d = _number_derivative(tables, "controller.0.Kv", n0)
    # rtol 1e-9: central differences of a number linear in K_V, steps e^(±1e-5) (rounding ~1e-16/1e-5)
    np.testing.assert_allclose(d["blocks"][0]["Kv"], 200.0, rtol=1e-9)
    d["blocks"][0]["Kv"] = 0.0
    assert all(not np.any(np.asarray(x)) for x in jax.tree.leaves(d))
    with pytest.raises(NotSmooth, match=r"controller\.0\.model\.0·e\^\(±1e-05\) is refused.*improper"):
        _number_derivative(tables, "controller.0.model.0", n0)


def test_a_band_grid_frequency_is_not_differentiated_by_kkt(espi2):
    """A band's grid frequency moves its active points, which `problem_numbers` does not carry: KKT refuses it
    (before, its d numbers were all 0 and the elasticity came out 0), `auto` re-optimises; the number of points
    is structure, refused as a path."""
    tables = espi2[1]
    listed = copy.deepcopy(tables)
    listed["goal"][1]["grid"] = [10.0, 20.0, 40.0]
    with pytest.raises(NotSmooth, match=r"goal\.impedance_band\.grid\.1: a band's grid frequencies are not"):
        _number_derivative(listed, "goal.impedance_band.grid.1", problem_numbers(ej.problem_from_dict(listed)))
    spaced = copy.deepcopy(tables)
    spaced["goal"][1]["grid"] = {"from": 0.1, "to": 1000.0, "points": 400}
    with pytest.raises(ej.InputError, match=r"goal\.impedance_band\.grid\.points: a grid's number of points is "
                                            r"structure, not data"):  # fmt: skip
        ej.design_sensitivity(spaced, {"X": 1.0, "m": 1.0}, ["goal.impedance_band.grid.points"])


@pytest.mark.parametrize(
    ("path", "match"),
    [
        ("controller.0.variant", r"controller\.0\.variant: 'variant' is the structure of the espi block, not data "
                                 r"\(its data are model, Kv, velocity_corner, derivative_corner, observer_gain\)"),
        ("controller.0.model.3", r"controller\.0\.model\.3: no element '3' in controller\.0\.model"),
        ("controller.0.corner", r"controller\.0\.corner: no key 'corner' in controller\.0"),
        ("controller.1.Kv", r"controller\.1\.Kv: no element '1' in controller"),
        ("tune.starts", r"tune\.starts: the \[tune\] options are how the optimum is searched for, not data"),
        ("params.X.box.0", r"params\.X\.box\.0: a start box is where the starts are drawn, not data"),
    ],
)  # fmt: skip
def test_a_path_that_is_not_data_is_refused_naming_it(espi2, path, match):
    """Refused before any work (no certificate: the point given is not even certified)."""
    with pytest.raises(ej.InputError, match=match):
        ej.design_sensitivity(espi2[1], {"X": 1.0, "m": 1.0}, [path])


def test_the_cli_refuses_a_blocks_structure_as_a_datum(tmp_path, capsys):
    from espijax.cli import main

    extra = '[[controller]]\nblock = "transfer_function"\norder = 1\nmeasure = "y"\n'
    extra += "".join(f"[params.{k}]\nbox = [0.1, 1.0]\n" for k in ("b0", "b1", "a0"))
    path = tmp_path / "hand.toml"
    path.write_text(HAND_LOOP_TOML + extra)
    code = main(["sensitivity", "--problem", str(path), "--of", "controller.1.order", "--param", "k=5"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1, err
    assert err.startswith("espijax: error: --of: sensitivity: controller.1.order: 'order' is the structure of the "
                          "transfer_function block, not data (it has none)")  # fmt: skip


# ---- slow: the KKT elasticities against exact re-optimisation (each changed problem compiles its own programs) ----

#: the certified point `ej.tune` of thesis_miso_espi2.toml returned (objective 1.05888739, local check verified), an
#: input here. Free, its five parameters lie in a flat valley (the KKT method finds no KKT point of the 4 active
#: constraints, and says so); with m and Deta fixed at their values it is a vertex of 4 constraints in 3 parameters
MISO_POINT = {"Kq": 121.580747474599, "Km": 567.7509197580796, "Dq": 20.984249597975317, "Deta": 28.281885493434544,
              "m": 0.12237752792091883}  # fmt: skip


@pytest.mark.slow  # the CLI's tuning skipped (--param); KKT, then two re-optimised problems (about 90 s)
def test_the_cli_checks_the_kkt_elasticity_to_the_laws_kv_by_re_optimisation(capsys):
    """`espijax sensitivity --problem thesis_table41_espi2.toml --param X=...,m=... --of controller.0.Kv --check`:
    K_V of the 3-DoF law (the thesis rules (3.26)–(3.31) read it; the band's reference keeps its own K_V).
    abs 1e-6 on ε_J, 1e-5 on ε_θ: central differences at h = 1e-3 (truncation h²/6 |∂³ log J*/∂ log p³|) of
    points polished to steps of 1e-10 (their error divided by 2h); measured 3e-8 and 9e-8."""
    from espijax.cli import main

    values = ",".join(f"{k}={v!r}" for k, v in ESPI2.items())
    code = main(["sensitivity", "--problem", str(PROBLEMS / "thesis_table41_espi2.toml"), "--param", values,
                 "--of", "controller.0.Kv", "--check", "--json"])  # fmt: skip
    out = capsys.readouterr()
    assert code == 0, out.err
    doc = json.loads(out.out)
    kkt, fd = doc["elasticities"]["controller.0.Kv"], doc["check"]["controller.0.Kv"]
    assert kkt["method"] == "kkt" and fd["method"] == "reoptimise", (kkt, fd)
    assert len(kkt["active"]) == 3 and all(m > 0 for m in kkt["multipliers"])  # J at ω → ∞, the band at 40, 41 rad/s
    assert kkt["objective"] == pytest.approx(fd["objective"], abs=1e-6)
    for name in ("X", "m"):
        assert kkt["params"][name] == pytest.approx(fd["params"][name], abs=1e-5), name
    assert abs(kkt["objective"]) > 0.05  # not a vanishing elasticity: the constant does move J*


@pytest.mark.slow  # KKT, then four re-optimised problems (about 120 s)
def test_the_kkt_elasticities_to_the_laws_model_mass_and_a_fixed_value_are_the_re_optimisations():
    """thesis_miso_espi2.toml (ESπ2 as implemented) with m and Deta fixed: the elasticity to the law's model mass
    M (``controller.0.model.0``; the plant's M stays) and to the fixed m/M's value, by KKT and by exact
    re-optimisation. Tolerances and their reason as above; measured 1e-7 and 4e-9."""
    _, tables = ej.read_problem(str(PROBLEMS / "thesis_miso_espi2.toml"))
    for k in ("m", "Deta"):
        tables["params"][k]["fixed"] = MISO_POINT[k]
    paths = ["controller.0.model.0", "params.m.fixed"]
    kkt = ej.design_sensitivity(tables, MISO_POINT, paths, method="kkt")
    fd = ej.design_sensitivity(tables, MISO_POINT, paths, method="reoptimise")
    for p in paths:
        assert kkt[p]["method"] == "kkt" and kkt[p]["objective"] is not None, kkt[p]
        assert len(kkt[p]["active"]) == 4 and all(m > 0 for m in kkt[p]["multipliers"])
        assert kkt[p]["objective"] == pytest.approx(fd[p]["objective"], abs=1e-6), p
        for name in ("Kq", "Km", "Dq"):
            assert kkt[p]["params"][name] == pytest.approx(fd[p]["params"][name], abs=1e-5), (p, name)
    # not vanishing: ε_Km to the model's M (measured +0.8421) and to m/M (−0.1104)
    assert abs(kkt["controller.0.model.0"]["params"]["Km"]) > 0.5 and abs(kkt["params.m.fixed"]["params"]["Km"]) > 0.05
