"""The README's tour, run as written on the sample data of ``experiments/data/``.

Each case is a ``$ espijax ...`` line of the README (checked to be there, word for word, so the
README and this test cannot drift apart). It runs from the shell in a scratch folder that sees
the repository's ``experiments/`` folder, as a reader in the repository root would, and must
exit 0 and print the README's key line. Where the key figures could move in their last digits
with the CPU, the check is against the physics instead (the identified plant against the plant
that made the data). The cheap cases run in the default suite; the optimisations, fits and
long simulations are marked slow.
"""

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "experiments" / "data"
TRUE_PLANT = {"M": 1.0, "B": 0.598, "K": 374.0, "dK": 0.8, "dtheta": 0.3, "dq": 0.05}


def readme_commands() -> list[str]:
    """Every ``$ ...`` command of the README's code blocks (continuation lines joined) and every inline
    ```espijax ...``` span of its prose."""
    lines = (ROOT / "README.md").read_text(encoding="utf-8").splitlines()
    commands, i = [], 0
    while i < len(lines):
        if lines[i].startswith("$ "):
            cmd = lines[i][2:]
            while cmd.endswith("\\") and i + 1 < len(lines):
                i += 1
                cmd = cmd[:-1].rstrip() + " " + lines[i].strip()
            commands.append(" ".join(cmd.split()))
        i += 1
    # and the commands the prose shows inline, as `espijax ...` (a span may wrap over a line end)
    text = " ".join(lines)
    commands += [" ".join(c.split()) for c in re.findall(r"`(espijax [^`]+)`", text)]
    return commands


def sh(command: str, cwd: Path) -> subprocess.CompletedProcess:
    """``command`` as the README gives it, with ``espijax`` run by this interpreter (so the tree
    under test is the one run), from ``cwd``; asserts that the README holds it."""
    assert command in readme_commands(), f"not a command of README.md: {command}"
    line = re.sub(r"(^|&& |; )espijax ", rf"\1{sys.executable} -m espijax ", command)
    return subprocess.run(
        ["bash", "-c", line], cwd=cwd, capture_output=True, text=True, timeout=600, env=os.environ.copy()
    )


def ok(proc: subprocess.CompletedProcess, *lines: str) -> None:
    assert proc.returncode == 0, proc.stderr[-2000:]
    for line in lines:
        assert line in proc.stdout, f"missing {line!r} in:\n{proc.stdout}"


@pytest.fixture
def repo_dir(tmp_path):
    """A scratch folder that looks like the repository root: ``experiments`` links to the real one."""
    (tmp_path / "experiments").symlink_to(ROOT / "experiments")
    return tmp_path


def test_readme_commands_are_found():
    cmds = readme_commands()
    assert "espijax evaluate --variant 2" in cmds
    assert any(c.startswith("espijax export ") and "--format c" in c for c in cmds)


def test_evaluate(repo_dir):
    ok(
        sh("espijax evaluate --variant 2", repo_dir),
        "‖[w_N N, D]‖∞                    6.3932",
        "proof                            stable, ‖·‖∞ ∈ [6.39319678022, 6.39319678084], grid band inside",
    )


def test_evaluate_then_verify(repo_dir):
    ok(sh("espijax evaluate --variant 4 --param Km=1000.6 --param m=0.0754 --json > t41.json", repo_dir))
    ok(sh("espijax verify t41.json", repo_dir), "t41.json: 9 of 9 claims proven on 1 point(s)")


def test_plant_test_writes_the_sample_series(repo_dir):
    """The README's testbed command makes ``experiments/data/plant_test.csv`` again."""
    cmd = "espijax testbed --signal plant --plant dK=0.8,dtheta=0.3,dq=0.05 --seconds 8 --rate 500 --out lab"
    ok(sh(cmd, repo_dir), "plant test: 8 s at 500 Hz")
    new = np.loadtxt(repo_dir / "lab" / "plant_test.csv", delimiter=",", skiprows=1)
    sample = np.loadtxt(DATA / "plant_test.csv", delimiter=",", skiprows=1)
    assert new.shape == sample.shape == (4000, 4)
    assert (repo_dir / "lab" / "plant_test.csv").read_text().splitlines()[0] == "time_s,u,q,theta"
    assert np.all(np.abs(new - sample) <= 1e-9 * (np.abs(sample) + np.abs(sample).max(axis=0)))


def _fitted(path: Path) -> dict:
    return json.loads(path.read_text())


@pytest.mark.slow
def test_identify_frequency_response(repo_dir):
    cmd = "espijax identify experiments/data/frf.csv --out lab/frf-fit"
    # without --rate the continuous plant is fitted to a sampled record's H1: the whiteness test says so
    ok(sh(cmd, repo_dir), "identify: frequency-response CSV experiments/data/frf.csv; fit: H1; 936 complex points",
       "MODEL INADEQUATE")  # fmt: skip
    fit = _fitted(repo_dir / "lab" / "frf-fit" / "plant.json")
    assert fit["M"] == pytest.approx(1.0, rel=0.02)
    assert fit["B"] == pytest.approx(0.598, rel=0.01)
    assert fit["K"] == pytest.approx(374.0, rel=0.01)


@pytest.mark.slow
def test_robust_plant_set(repo_dir):
    cmd = "espijax optimize --variant 2 --plant-set experiments/data/plants.toml --starts 8"
    ok(
        sh(cmd, repo_dir),
        "robust over 2 plants",
        "‖[w_N N, D]‖∞ = 4.063975 (peak at ∞)",
        "price of robustness: +0.341 % in ‖·‖∞ on the design plant (robust optimum 3.803185 against the nominal "
        "optimum 3.790251)",
    )


@pytest.mark.slow
def test_identify_optimize_export_testbed_verify(repo_dir):
    """Steps 4 and 5 of the tour, chained with no number typed by hand: identify the sample time series,
    tune for the plant.json it wrote, export and testbed the optimum through ``--from``, verify it."""
    cmd = "espijax identify experiments/data/plant_test.csv --segment-seconds 2 --out lab/id"
    ok(sh(cmd, repo_dir), "identify: time series experiments/data/plant_test.csv (H1, 8 periods of a periodic u, unwindowed)",
       "model adequate")  # fmt: skip
    fit = _fitted(repo_dir / "lab" / "id" / "plant.json")
    for name, true in TRUE_PLANT.items():  # the plant that made the data, within 3 standard errors
        assert abs(fit[name] - true) <= 3 * fit[f"{name}_stderr"], (name, fit[name])
    sample = _fitted(DATA / "plant.json")  # the sample plant.json is this command's output
    for name in TRUE_PLANT:
        assert fit[name] == pytest.approx(sample[name], rel=1e-6)
    header = (repo_dir / "lab" / "id" / "frf.csv").read_text().splitlines()[0]
    assert header == (DATA / "frf.csv").read_text().splitlines()[0]  # one CSV vocabulary, read back by identify

    opt = sh("espijax optimize --variant 2 --plant-file lab/id/plant.json --out lab/opt", repo_dir)
    # the objective to the README's 7 digits, the point to its first 4 (the suite's XLA flags move the polish's
    # last steps)
    ok(opt, "‖[w_N N, D]‖∞ = 3.586429 (peak at ∞)", "ESπ2: certified optimum  X = 1.772")
    best = json.loads((repo_dir / "lab" / "opt" / "result.json").read_text())["variants"][0]
    export = sh("espijax export --from lab/opt --format c --out lab/export", repo_dir)
    ok(export, "spectral radius 0.99767", "(< 1: stable)")  # 0.997675861 in the README
    assert {p.name for p in (repo_dir / "lab" / "export").iterdir()} >= {
        "controller.json",
        "espi_controller.h",
        "espi_controller.c",
    }
    exported = json.loads((repo_dir / "lab" / "export" / "controller.json").read_text())
    # the optimum and its plant, bit for bit: what --from took is what optimize wrote
    assert {k: exported["params"][k] for k in ("X", "m/M")} == {k: best["params"][k] for k in ("X", "m/M")}
    assert exported["problem"]["plant"] == {k: fit[k] for k in TRUE_PLANT}
    proc = sh("espijax testbed --from lab/opt --signal noise --out lab/check", repo_dir)
    ok(proc, "ESπ2 noise test at 3000 Hz for 32 s", "saturated samples 0")
    summary = json.loads((repo_dir / "lab" / "check" / "summary.json").read_text())
    assert {k: summary["params"][k] for k in ("X", "m/M")} == {k: best["params"][k] for k in ("X", "m/M")}
    assert summary["p95_deviation_from_miso_db"] < 0.1  # the testbed's stated tolerance
    ok(sh("espijax verify lab/opt", repo_dir), "lab/opt/result.json: 15 of 15 claims proven on 2 point(s)")


@pytest.mark.slow
def test_sweep(repo_dir):
    ok(
        sh("espijax sweep experiments/data/sweep.toml --out runs/demo", repo_dir),
        "sweep: 2 batches of 32 starts × 4 variant(s) (0 found on disk, 2 run now",
        "‖[w_N N, D]‖∞ = 4.139741",
        "‖[w_N N, D]‖∞ = 3.790251",
        "‖[w_N N, D]‖∞ = 4.200334",
        "‖[w_N N, D]‖∞ = 3.939084",
    )


@pytest.mark.slow
def test_design_problem_file(repo_dir):
    """Step 9 of the tour: a point of the PID problem file, certified and proven."""
    cmd = (
        "espijax evaluate --problem experiments/problems/pid_joint.toml "
        "--param kp=147.371,ki=3.68447,kd=25.416,tf=0.00290182"
    )
    ok(
        sh(cmd, repo_dir),
        "    noise_disturbance: ‖·‖∞ = 1.58067 at 12.1952 rad/s (soft)",
        "    M_S: ‖·‖∞ = 1.0924 at 182.595 rad/s (0.7676 dB), bound 2 dB: met",
        "    noise_disturbance: proven, ‖·‖∞ ∈ [1.58067136913, 1.58067136928] (soft goal: enclosure only)",
    )
