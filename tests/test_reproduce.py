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

import espijax as ej

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def report_folder(cli_reproduce) -> Path:
    """The folder of this session's `espijax reproduce --quick` (conftest's `cli_reproduce`), which has
    exited 0, printed the report's path and nothing on stderr (``--progress never``)."""
    code, out, err, folder = cli_reproduce
    assert (code, err, out.strip()) == (0, "", str(Path(folder) / "report.md"))
    return Path(folder)


def embedded_figures(report: Path) -> list[str]:
    """The file names of the figures ``report.md`` embeds, in order."""
    return re.findall(r"^!\[[^\]]*\]\(([^)]+)\)$", report.read_text(), flags=re.MULTILINE)


def test_every_study_writes_non_empty_pngs_and_finite_tables(report_folder, quick_report):
    """From the CLI every figure is a real rendered PNG, each embedded in the report; here (no
    figures: `quick_study`) every study writes its table, finite, and no figure file."""
    embedded = embedded_figures(report_folder / "report.md")
    assert len(embedded) == 15 and sorted(embedded) == sorted(p.name for p in report_folder.glob("*.png"))
    for name in embedded:
        assert (report_folder / name).stat().st_size > 10_000, name  # a real rendered figure, not a blank
    out, artifacts = quick_report
    assert not list(out.glob("*.png"))
    for name, a in artifacts.items():
        assert a.figures == [], name
        numbers = re.findall(r"-?\d+\.?\d*(?:e[-+]?\d+)?|nan|inf", a.table)
        assert numbers, name
        assert not re.search(r"\bnan\b", a.table), name
        assert (out / f"{name}.md").exists()


def test_report_embeds_figures_and_tables(report_folder, quick_report, quick_study, tmp_path):
    text = (report_folder / "report.md").read_text()
    assert "![fig3_1_plant_bode](fig3_1_plant_bode.png)" in text
    assert "| resonance of G, G_d [rad/s] |" in text
    # the report writer in this process, on the session's optima: the same table, no figure
    report = ej.reproduce(tmp_path, True, names=["table41"], context=quick_study).read_text()
    assert quick_report[1]["table41"].table in report and "![" not in report


def test_reproduce_quick_from_the_cli_writes_the_same_report(report_folder, quick_report):
    """The CLI's `espijax reproduce --quick` writes the same tables as the studies run here."""
    out, artifacts = quick_report
    for name in artifacts:
        assert (report_folder / f"{name}.md").read_text() == (out / f"{name}.md").read_text(), name


def test_table_4_1_side_by_side_has_all_variants(quick_report):
    table = quick_report[1]["table41"].table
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


def test_sensitivity_matches_finite_differences_of_reoptimisation(quick_report):
    data = quick_report[1]["sensitivity"].data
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


def test_report_opens_with_version_date_and_command_and_captions_every_figure_and_table(report_folder):
    """The CLI's report.md: espijax's version, a UTC date and the command that wrote it first; below
    every embedded figure a numbered caption of its own (not the section title), below every table a
    numbered one; every PNG at ≥ 150 dpi by its header."""
    from test_figures import png_dpi

    lines = (report_folder / "report.md").read_text().splitlines()
    header = "\n".join(lines[:4])
    assert f"espijax {ej.__version__}," in header
    assert re.search(r"\d{4}-\d\d-\d\d \d\d:\d\d UTC", header)
    assert f"`espijax reproduce --quick --out {report_folder}`" in header
    body = [ln for ln in lines if ln.strip()]
    titles = {ln[3:] for ln in body if ln.startswith("## ")}
    figures = tables = 0
    for k, ln in enumerate(body):
        if ln.startswith("!["):
            figures += 1
            caption = re.fullmatch(rf"\*Figure {figures}\. (.+)\*", body[k + 1])
            assert caption and caption[1] not in titles and len(caption[1]) > 40, ln
        elif ln.startswith("|") and not body[k + 1].startswith("|"):  # a table's last row
            tables += 1
            assert re.fullmatch(rf"\*Table {tables}\. .{{30,}}\*", body[k + 1]), (ln, body[k + 1])
    assert figures == 15 and tables >= 11
    for png in report_folder.glob("*.png"):
        assert png_dpi(png) >= 150 - 0.5, png.name
