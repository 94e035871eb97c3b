"""The design problem file through the command line: evaluate, optimize, verify (in process).

The worked examples (experiments/design_*.py, each with its problem file) run end to end in the
slow set.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import espijax as ej
from espijax.cli import main

ROOT = Path(__file__).resolve().parents[1]
PID = ROOT / "experiments" / "problems" / "pid_joint.toml"
POINT = "kp=147.371,ki=3.68447,kd=25.416,tf=0.00290182"


def cli(capsys, *args):
    code = main(list(args))
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.fixture(scope="module")
def evaluated(tmp_path_factory):
    """``evaluate --problem pid_joint.toml --param ... --out`` once for the module."""
    folder = tmp_path_factory.mktemp("design")
    assert main(["evaluate", "--problem", str(PID), "--param", POINT, "--json", "--out", str(folder)]) == 0
    return folder / "result.json"


def test_evaluate_echoes_the_problem_and_its_proof(evaluated):
    doc = json.loads(evaluated.read_text())
    assert doc["verb"] == "evaluate" and doc["kind"] == "design"
    assert doc["problem"]["tables"] == ej.read_problem(str(PID))[1]  # the file's tables, echoed whole
    assert doc["result"]["certified"] and doc["proof"]["proven"]
    assert doc["result"]["values"] == {"kp": 147.371, "ki": 3.68447, "kd": 25.416, "tf": 0.00290182}
    lo, hi = next(g["enclosure"] for g in doc["proof"]["goals"] if g["name"] == "noise_disturbance")
    # the float figure is the peak search's float64 value: a few ulps either side of the exact enclosure
    assert lo * (1 - 1e-12) <= doc["result"]["objective"] <= hi * (1 + 1e-12)


def test_verify_proves_the_document_and_refutes_a_tampered_one(evaluated, tmp_path, capsys):
    code, out, _ = cli(capsys, "verify", str(evaluated))
    assert code == 0 and "claims proven" in out and "REFUTED" not in out
    doc = json.loads(evaluated.read_text())
    # a claimed objective 1 % below the proven enclosure
    bad = dict(doc, result=dict(doc["result"], objective=doc["result"]["objective"] * 0.99))
    path = tmp_path / "tampered.json"
    path.write_text(json.dumps(bad))
    code, out, _ = cli(capsys, "verify", str(path))
    assert code == 1 and "REFUTED   objective" in out
    # a band claimed met on a problem whose band the point misses: the file's band tightened to ±0.1 dB
    tables = json.loads(json.dumps(doc["problem"]["tables"]))
    band = next(g for g in tables["goal"] if g["kind"] == "band")
    band["lower"], band["upper"] = -0.1, 0.1
    path.write_text(json.dumps(dict(doc, problem=dict(doc["problem"], tables=tables))))
    code, out, _ = cli(capsys, "verify", str(path))
    assert code == 1 and "REFUTED   impedance_band met" in out and "REFUTED   certified" in out


@pytest.mark.parametrize(
    "mutate, match",
    [
        (lambda d: d["result"].update(stable="yes"), "result.stable: true or false"),
        (lambda d: d["result"]["values"].update(kp="147"), "result.values.kp: a number"),
        (lambda d: d["result"]["values"].update(zeta=0.7), "unknown parameter"),
        (lambda d: d["problem"]["tables"]["plant"].update(kind="chain"), "plant.kind"),
        (lambda d: d["problem"].pop("tables"), "problem.tables"),
    ],
)
def test_verify_refuses_a_document_it_cannot_read(evaluated, tmp_path, capsys, mutate, match):
    doc = json.loads(evaluated.read_text())
    mutate(doc)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(doc))
    code, _, err = cli(capsys, "verify", str(path))
    assert code == 2 and match in err and err.count("\n") == 1


@pytest.mark.parametrize(
    "args, match",
    [
        (["optimize", "--problem", str(PID), "--variant", "2"], "--variant does not apply"),
        (["optimize", "--problem", str(PID), "--band", "3"], "--band does not apply"),
        (["evaluate", "--problem", str(PID), "--param", "kp=1,ki=1,kd=1"], "tf is missing"),
        (["evaluate", "--problem", str(PID), "--param", "kp=1,kp=2"], "kp given twice"),
        (["evaluate", "--problem", str(PID), "--param", "kq=1"], "unknown parameter"),
        (["optimize", "--problem", "/nonexistent.toml"], "/nonexistent.toml"),
        (["optimize"], "--variant is required"),
    ],
)
def test_bad_problem_input_is_one_line_exit_2(capsys, args, match):
    code, _, err = cli(capsys, *args)
    assert code == 2 and match in err and err.count("\n") == 1


@pytest.mark.parametrize(
    "text, match",
    [
        ("[plant]\nkind = 'flexible_joint'\nM = -1\n", "plant.M"),
        ("[plant]\nkind = 'flexible_joint'\n[[controller]]\nblock = 'pidd'\n[[goal]]\nkind = 'peak'\n", "block"),
        (
            "[plant]\nkind = 'rigid_joint'\n[[controller]]\nblock = 'rational'\nparams = ['w']\nnum = ['__import__']\n"
            "den = ['1']\nmeasure = 'q'\n[params.w]\n[[goal]]\nkind = 'peak'\nchannels = [['r', 'u']]\n",
            "only numbers",
        ),
        (
            "[plant]\nkind = 'rigid_joint'\n[[controller]]\nblock = 'gain'\nmeasure = 'q'\n[params.k]\n"
            "[[goal]]\nkind = 'band'\nchannel = ['tau_ext', 'q']\nreference = {num = [1], den = [1, 1]}\n"
            "lower = {steps = [[1.0, -3.0]]}\n",
            "steps",
        ),
    ],
)
def test_bad_problem_files_name_the_key(tmp_path, capsys, text, match):
    path = tmp_path / "p.toml"
    path.write_text(text)
    code, _, err = cli(capsys, "optimize", "--problem", str(path))
    assert code == 2 and match in err and str(path) in err and err.count("\n") == 1


@pytest.mark.slow
@pytest.mark.parametrize("script", ["design_pid_joint.py", "design_espi2.py", "design_chain.py"])
def test_worked_examples_run_end_to_end(script):
    proc = subprocess.run(
        [sys.executable, str(ROOT / "experiments" / script)], capture_output=True, text=True, timeout=900
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "True" in proc.stdout or "yes" in proc.stdout


@pytest.mark.slow
def test_optimize_problem_file_then_verify(tmp_path, capsys):
    out = tmp_path / "pid"
    code, text, _ = cli(capsys, "optimize", "--problem", str(PID), "--starts", "4", "--out", str(out))
    assert code == 0 and "certified point" in text
    code, text, _ = cli(capsys, "verify", str(out / "result.json"))
    assert code == 0


@pytest.mark.slow
def test_the_readme_python_example_runs_and_prints_what_the_readme_says():
    readme = (ROOT / "README.md").read_text()
    block = readme.split("## Python API\n", 1)[1].split("```python\n", 1)[1].split("```", 1)[0]
    proc = subprocess.run([sys.executable, "-c", block], capture_output=True, text=True, timeout=900, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    first, second = proc.stdout.strip().splitlines()
    numbers = lambda text: [float(x) for x in re.findall(r"\d+\.\d+(?:e[-+]?\d+)?", text)]  # noqa: E731
    # the thesis optimum as the README prints it (to its shown digits: the last bits move with XLA's flags)
    np.testing.assert_allclose(numbers(first), [2.71935323033152, 0.39091343962765, 3.790251072523], rtol=1e-12)
    assert first.endswith("True")
    # the design result as the README prints it: certified, its values and objective, proven. The suite's
    # XLA flags (optimisation level 0) move the descent's last bits: the values to 1e-6, not to the digit
    printed = readme.split("`True {'kp': ", 1)[1].split("`", 1)[0]
    assert second.startswith("True {") and second.endswith(" True")
    np.testing.assert_allclose(numbers(second), numbers(printed), rtol=1e-6)


@pytest.mark.slow
def test_the_thesis_miso_problem_file_is_the_thesis_miso_problem():
    """experiments/problems/thesis_miso_espi2.toml poses `optimize --variant 2 --noise-model miso
    --velocity-corner 500 --derivative-corner 500 --params free` from the design parts: at random points
    of its boxes its exact objective and band excess are the thesis pipeline's (`certify_controller`).
    rtol 1e-10: the two build the same loop from different polynomial algebra (3e-15 measured on χ)."""
    problem, _ = ej.read_problem(str(ROOT / "experiments" / "problems" / "thesis_miso_espi2.toml"))
    rng = np.random.default_rng(7)
    sensors = ej.Sensors(velocity_corner=500.0, derivative_corner=500.0)
    compared = 0
    for _ in range(4):
        values = {p.name: float(np.exp(rng.uniform(*np.log(p.box)))) for p in problem.params}
        design = ej.certify_design(problem, values)
        thesis = ej.certify_controller(2, ej.Controller(**values), sensors=sensors)
        assert design["stable"] == thesis.stable
        if not thesis.stable:
            continue
        compared += 1
        np.testing.assert_allclose(design["objective"], thesis.hinf, rtol=1e-10)
        # the grid band's excess in dB: the same ratio, inverted (q/τ_ext against 1/(s Z_V) is 1/(Z/Z_V))
        np.testing.assert_allclose(design["goals"]["impedance_band"]["grid_excess_db"], thesis.margin_db, atol=1e-9)
    assert compared >= 2


def test_a_point_outside_its_bounds_says_so_not_unstable(capsys):
    """`tf = 1e-4` lies below the file's bound 5e-4: the point is stable and meets every goal, and the headline
    said "NOT certified: unstable or a hard goal missed"; it names the reason."""
    code, out, err = cli(capsys, "evaluate", "--problem", str(PID), "--param", "kp=147,ki=3,kd=25,tf=1e-4")
    assert code == 0, err
    head = next(line for line in out.splitlines() if "certified" in line.lower())
    assert head == "NOT certified: tf outside its bounds", out
