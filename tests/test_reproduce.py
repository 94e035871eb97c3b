"""`espijax reproduce --quick`: every study writes figures and finite tables; the
step response and the sensitivity study are checked against independent numbers."""

from __future__ import annotations

import math
import re
import runpy
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import shell_run

import espijax as ej

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def report(tmp_path_factory, quick_study):
    out = tmp_path_factory.mktemp("report")
    artifacts = {}
    for name, study in ej.STUDIES.items():
        artifacts[name] = study(quick_study, out)
        ej.write_artifact(artifacts[name], out)
    # the report writer itself
    return out, artifacts, ej.reproduce(out, True, names=["plant"], context=quick_study)


def test_every_study_writes_non_empty_pngs_and_finite_tables(report):
    out, artifacts, _ = report
    for name, a in artifacts.items():
        for f in a.figures:
            assert f.exists() and f.stat().st_size > 10_000, f  # a real rendered figure, not a blank
        numbers = re.findall(r"-?\d+\.?\d*(?:e[-+]?\d+)?|nan|inf", a.table)
        assert numbers, name
        assert not re.search(r"\bnan\b", a.table), name
        assert (out / f"{name}.md").exists()
    assert len(list(out.glob("*.png"))) == sum(len(a.figures) for a in artifacts.values()) == 15


def test_report_embeds_figures_and_tables(report):
    out, _, report_path = report
    text = report_path.read_text()
    assert "![fig3_1_plant_bode](fig3_1_plant_bode.png)" in text
    assert "| resonance of G, G_d [rad/s] |" in text


def test_reproduce_quick_from_the_shell_writes_the_same_report(report):
    """The background `espijax reproduce --quick` of this session (conftest) exits 0, says nothing on
    stderr with ``--progress never``, and writes every figure and the same tables as the studies run here."""
    code, _, err, shell_out = shell_run("reproduce")
    assert (code, err) == (0, "")
    out, artifacts, _ = report
    assert (Path(shell_out) / "report.md").exists()
    for name in artifacts:
        assert (Path(shell_out) / f"{name}.md").read_text() == (out / f"{name}.md").read_text(), name
    assert sorted(p.name for p in Path(shell_out).glob("*.png")) == sorted(p.name for p in out.glob("*.png"))


def test_table_4_1_side_by_side_has_all_variants(report):
    table = report[1]["table41"].table
    for v in ("ESπ1", "ESπ2", "ESπ3", "ESπ4"):
        assert v in table


def test_step_response_is_exact_for_the_reference_model():
    # ESπV: q/q_d = K_V/(M s² + D_V s + K_V): closed-form underdamped step response
    tfs = ej.transfer_functions(2, ej.controller(2))
    t = np.linspace(0, 1.0, 501)
    y = ej.step_response(tfs["R_V"], t)
    wn, z = math.sqrt(200.0), 0.7
    wd = wn * math.sqrt(1 - z * z)
    exact = 1 - np.exp(-z * wn * t) * (np.cos(wd * t) + z / math.sqrt(1 - z * z) * np.sin(wd * t))
    # zero-order-hold discretisation of a step input is exact; expm to ~1e-13
    np.testing.assert_allclose(y, exact, atol=1e-11)


def test_sensitivity_matches_finite_differences_of_reoptimisation(report):
    data = report[1]["sensitivity"].data
    assert set(data["fd"]) == {"M", "Kv"}
    for k, fd in data["fd"].items():
        # central differences (h = 1e-3 in log p) of exact re-optimisations: O(h²) = 1e-6
        # truncation, plus the polish's 1e-8 dB restoration target over 2h
        np.testing.assert_allclose(data["implicit"][k], fd, rtol=2e-3, atol=2e-4, err_msg=k)


def test_a_script_runs_as_a_command(tmp_path, monkeypatch):
    # `python experiments/pole_zero.py --quick --out DIR`, run as __main__ in this process
    # (sharing its compilations; the installed console script is run from the shell in test_cli)
    script = ROOT / "experiments" / "pole_zero.py"
    monkeypatch.setattr(sys, "argv", [str(script), "--quick", "--out", str(tmp_path)])
    with pytest.raises(SystemExit) as done:
        runpy.run_path(str(script), run_name="__main__")
    assert done.value.code == 0
    assert (tmp_path / "fig4_4_pole_zero.png").stat().st_size > 10_000
    assert (tmp_path / "pole_zero.md").read_text().startswith("## Pole-zero")
