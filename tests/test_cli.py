"""The command line: in-process through `main` (sharing the session's compilations), and
from the shell as a subprocess where exit codes and stderr are the point."""

from __future__ import annotations

import json
import subprocess
import sys

import jax
import numpy as np
import pytest

KEYS = {
    "schema_version",
    "verb",
    "problem",
    "variant",
    "params",
    "hinf",
    "peak_frequency",
    "impedance_margin_db",
    "impedance_margin_continuous_db",
    "impedance_margin_frequency",
    "feasible",
    "stable",
    "float64",
    "certified",
    "max_pole_real",
    "min_pole_damping",
    "ms_db",
    "ms_frequency",
    "mt_db",
    "mt_frequency",
    "proof",
}
PROBLEM_KEYS = {"plant", "reference", "weight", "band_db", "param_set", "noise_model", "sensors", "plant_set_size"}


def run(*args):
    return subprocess.run([sys.executable, "-m", "espijax", *args], capture_output=True, text=True, timeout=300)


def cli(capsys, *args):
    """``espijax ARGS`` in this process: (exit code, stdout, stderr)."""
    from espijax.cli import main

    code = main(list(args))
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_a_verb_called_in_process_keeps_the_host_s_compilation_cache(capsys):
    """conftest set the session's cache and a 0.2 s threshold before any verb ran: `main` keeps both
    (it sets ESPIJAX_CACHE and 0 s only in a process without a compilation cache)."""
    before = (jax.config.jax_compilation_cache_dir, jax.config.jax_persistent_cache_min_compile_time_secs)
    assert before[1] == 0.2
    code, _, stderr = cli(capsys, "evaluate", "--variant", "2", "--json")
    assert code == 0, stderr
    assert (jax.config.jax_compilation_cache_dir, jax.config.jax_persistent_cache_min_compile_time_secs) == before


def test_evaluate_json_at_the_espi2_start_point(capsys):
    code, stdout, stderr = cli(capsys, "evaluate", "--variant", "2", "--json")
    assert code == 0, stderr
    data = json.loads(stdout)
    assert set(data) == KEYS
    assert data["schema_version"] == 2 and data["verb"] == "evaluate"
    assert set(data["problem"]) == PROBLEM_KEYS
    assert (
        data["problem"]["plant"] == {"M": 1.0, "B": 0.598, "K": 374.0, "dK": 0.0, "dtheta": 0.0, "dq": 0.0}
        and data["problem"]["band_db"] == 6.0
    )
    assert data["problem"]["param_set"] == "thesis" and data["problem"]["noise_model"] == "siso"
    assert data["variant"] == 2
    assert data["params"]["X"] == 10.0 and data["params"]["m/M"] == 0.1
    assert data["params"]["Kq"] == pytest.approx(220.0) and data["params"]["Km"] == pytest.approx(2200.0)
    assert data["stable"] is True
    assert data["peak_frequency"] == pytest.approx(178.3, rel=1e-3)  # python-control misses this peak
    assert data["impedance_margin_db"] < 0


def test_evaluate_espi0_reports_infinite_objective_and_free_set(capsys):
    data = json.loads(cli(capsys, "evaluate", "--variant", "0", "--json")[1])
    assert data["hinf"] == "inf" and data["params"]["m"] is None
    code, stdout, stderr = cli(
        capsys, "evaluate", "--variant", "4", "--params", "free", "--param", "Kq=250", "--param", "m=0.2", "--json"
    )
    assert code == 0, stderr
    p = json.loads(stdout)["params"]
    assert p["Kq"] == 250.0 and p["m"] == 0.2 and p["Km"] == 2000.0


def test_evaluate_table(capsys):
    code, stdout, _ = cli(capsys, "evaluate", "--variant", "3", "--param", "Km=1154.6", "--plant", "M=1.0,K=374")
    assert code == 0
    assert "‖[w_N N, D]‖∞" in stdout and "M_S" in stdout


@pytest.mark.parametrize(
    "args",
    [
        ("evaluate", "--variant", "7"),
        ("evaluate", "--variant", "two"),
        ("evaluate", "--variant", "2", "--param", "Q=1"),
        ("evaluate", "--variant", "1", "--param", "m=0.2"),
        ("evaluate", "--variant", "2", "--param", "X=-1"),
        ("evaluate", "--variant", "2", "--param", "X=nan"),
        ("evaluate", "--variant", "2", "--param", "X"),
        ("evaluate", "--variant", "2", "--plant", "M=0"),
        ("evaluate", "--variant", "2", "--plant", "M=inf"),
        ("evaluate", "--variant", "2", "--plant", "L=3"),
        ("evaluate", "--variant", "2", "--reference", "zeta=abc"),
        ("evaluate", "--variant", "2", "--weight", "KN"),
        ("evaluate", "--variant", "2", "--band", "-6"),
        ("evaluate", "--variant", "2", "--params", "free", "--param", "Deta=0"),
        ("evaluate", "--variant", "2", "--bogus"),
        ("evaluate", "--variant", "2", "--observer-gain", "100"),
        ("evaluate", "--variant", "2", "--noise-model", "miso", "--velocity-corner", "-5"),
        ("evaluate", "--variant", "2", "--noise-model", "mimo"),
        ("optimize", "--variant", "2", "--derivative-corner", "300"),
        ("optimize", "--variant", "2", "--noise-model", "miso", "--observer-gain", "nan"),
        ("testbed", "--variant", "2"),
        ("testbed", "--variant", "2", "--signal", "chirp"),
        ("testbed", "--variant", "9", "--signal", "noise"),
        ("testbed", "--variant", "2", "--signal", "noise", "--velocity-corner", "0"),
        ("testbed", "--variant", "2", "--signal", "noise", "--rate", "inf"),
        ("testbed", "--variant", "2", "--signal", "noise", "--seconds", "0.5"),
        ("testbed", "--variant", "2", "--signal", "impact", "--impact-peak", "-3"),
        # found by a new user's trial (issue 13): each refused before any work
        ("evaluate", "--variant", "2", "--param", "X=3", "--param", "X=4"),
        ("evaluate", "--variant", "2", "--plant", "M=1,M=2"),
        ("evaluate", "--variant", "2", "--plant", ",,"),
        ("evaluate", "--variant", "2", "--plant", ""),
        ("evaluate", "--variant", "2", "--band", "1e6"),
        ("optimize", "--variant", "2", "--plant-range", "K=350"),
        ("optimize", "--variant", "2", "--plant-range", "K=350:400", "--plant-range", "K=300:380"),
        ("optimize", "--variant", "2", "--seed", "99999999999999999999"),
        ("optimize", "--variant", "2", "--seed", "-1"),
        ("optimize", "--variant", "2", "--starts", "1000000000"),
        ("optimize", "--variant", "2", "--out", "/proc/x"),
        ("optimize", "--variant", "2", "--out", "/nonexistent-folder/x.json"),  # --out is a folder, never a file
        ("evaluate", "--variant", "2", "--out", "result.json"),
        ("optimize", "--variant", "0"),  # ESπ0: its D is improper
        ("testbed", "--variant", "2", "--signal", "noise", "--seconds", "1e9"),
        ("testbed", "--variant", "2", "--signal", "noise", "--rate", "1e12"),
        ("testbed", "--variant", "2", "--signal", "noise", "--seed", "-1"),
        ("testbed", "--variant", "2", "--signal", "impact", "--seconds", "4"),
        ("testbed", "--variant", "2", "--signal", "noise", "--out", "/proc/x"),
        ("reproduce", "--out", "/proc/x"),
        ("evaluate",),
        (),
    ],
)
def test_bad_input_gets_one_line_and_exit_2(args, capsys):
    from espijax.cli import main

    code = main(list(args))
    err = capsys.readouterr().err
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("espijax: error:"), err


def test_bad_input_from_the_shell_has_no_traceback():
    out = run("evaluate", "--variant", "2", "--param", "X=-1")
    assert out.returncode == 2
    assert out.stderr.strip().splitlines() == ["espijax: error: --param X must be a positive finite number, got -1.0"]


def test_evaluate_miso_reports_the_implementation_loop(capsys):
    code, stdout, stderr = cli(capsys, "evaluate", "--variant", "2", "--noise-model", "miso", "--json")
    assert code == 0, stderr
    data = json.loads(stdout)
    assert set(data) == KEYS | {"miso"}
    m = data["miso"]
    assert m["stable"] is True and m["sensors"]["observer_gain"] is None
    # the SISO objective at the start point is its ω → ∞ limit; the MISO one is finite and lower
    assert 0 < m["hinf"] < data["hinf"]


@pytest.mark.slow  # an 8 s noise test simulated and estimated end to end (~9 s); test_testbed.py checks the experiment
def test_testbed_writes_csv_plot_and_summary(capsys, tmp_path):
    code, stdout, stderr = cli(
        capsys,
        *("testbed", "--variant", "2", "--param", "X=2.71935", "--param", "m=0.390913", "--signal", "noise"),
        *("--seconds", "8", "--out", str(tmp_path), "--json"),
    )
    assert code == 0, stderr
    summary = json.loads(stdout)
    assert summary["out"] == str(tmp_path) and summary["verb"] == "testbed"
    files = summary.pop("files")
    assert sorted(files) == sorted(str(tmp_path / f) for f in ("frf.csv", "frf.png", "summary.json"))
    assert json.loads((tmp_path / "summary.json").read_text()) == summary
    # 2 s Hann segments, 50 % overlap; at the ESπ2 optimum 1e-9 W/Hz does not saturate u (at the
    # Table 3.4 start point, X = 10, it does)
    assert summary["segments"] == 7 and summary["saturated_samples"] == 0
    assert summary["max_deviation_from_miso_db"] < 1.5  # fewer segments than the 32 s test: more leakage noise
    header = (tmp_path / "frf.csv").read_text().splitlines()[0].split(",")
    # identify's vocabulary (frequency_rad_s, <signal>_mag_db, _phase_deg, _coherence), one for every CSV
    assert header == [
        *("frequency_rad_s", "h1_mag_db", "h1_phase_deg", "h1_coherence"),
        *("sampled_mag_db", "miso_mag_db", "siso_mag_db"),
    ]
    phase = np.loadtxt(tmp_path / "frf.csv", delimiter=",", skiprows=1)[:, 2]
    assert np.all(np.abs(phase) <= 180.0) and np.max(np.abs(phase)) > np.pi  # degrees, not radians
    assert (tmp_path / "frf.png").stat().st_size > 10_000


def test_an_internal_error_exits_3_with_one_line_and_a_traceback_only_with_debug(capsys, monkeypatch):
    from espijax.cli import _evaluate  # the verb's module: its `evaluate` is made to fail

    def broken(*args, **kwargs):
        raise RuntimeError("simulated bug")

    monkeypatch.setattr(_evaluate, "evaluate", broken)
    code, stdout, stderr = cli(capsys, "evaluate", "--variant", "2")
    assert code == 3 and stdout == ""
    assert stderr.count("\n") == 1 and "internal error: RuntimeError: simulated bug" in stderr
    code, _, stderr = cli(capsys, "--debug", "evaluate", "--variant", "2")
    assert code == 3 and "Traceback" in stderr and "simulated bug" in stderr


def test_version_flag(capsys):
    import espijax as ej

    with pytest.raises(SystemExit) as done:
        cli(capsys, "--version")
    assert done.value.code == 0
    assert capsys.readouterr().out.strip() == f"espijax {ej.__version__}"


def test_the_default_testbed_folder_is_never_an_existing_one(tmp_path):
    from espijax.cli._options import new_folder  # the chooser of the default --out

    base = tmp_path / "out" / "testbed"
    assert new_folder(str(base)) == base and not base.exists()  # chosen, not created: the writer creates it
    base.mkdir(parents=True)
    (tmp_path / "out" / "testbed-2").mkdir()
    assert new_folder(str(base)) == tmp_path / "out" / "testbed-3"


def test_evaluate_text_lists_each_parameter_once_in_full_precision(capsys):
    code, stdout, _ = cli(capsys, "evaluate", "--variant", "4", "--param", "Km=801.653962353394")
    assert code == 0
    names = [line.split()[0] for line in stdout.splitlines()]
    assert names.count("Km") == 1 and names.count("m/M") == 1 and names.count("m") == 1  # m/M and m [kg m²]
    assert any(line.split() == ["Km", "801.653962353394"] for line in stdout.splitlines())
    assert stdout.startswith("problem ")
