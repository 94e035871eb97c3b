"""One table of ranges (`espijax._limits.RANGES`), the same on the command line, in plant files, sweep
configs and `verify`: issue 31's extreme finite values are refused in one `espijax: error:` line
before any compiled work (a kernel called or prefetched fails the test), with no warning before it
(warnings are errors here)."""

from __future__ import annotations

import contextlib
import io
import json

import pytest

from espijax import InputError
from espijax._limits import RANGES, check_range
from espijax.cli import main

POINT = ["--variant", "4", "--param", "Km=1000.6", "--param", "m=0.0754"]


@pytest.fixture
def no_kernels(monkeypatch):
    """Any kernel call or prefetch is compiled work: it raises (exit 3 in the CLI, so the test fails)."""
    from espijax import _aot

    def refuse(*args, **kwargs):
        raise AssertionError("compiled work before the refusal")

    monkeypatch.setattr(_aot.Kernel, "__call__", refuse)
    monkeypatch.setattr(_aot.Kernel, "prefetch", refuse)


def refused(capsys, argv, *words):
    code = main([str(a) for a in argv])
    lines = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and lines[0].startswith("espijax: error:"), (argv, code, lines)
    for w in words:
        assert w in lines[0], (w, lines[0])
    return lines[0]


def _plant_file(tmp_path, **values):
    path = tmp_path / "plant.json"
    path.write_text(json.dumps({"M": 1.0, "B": 0.598, "K": 374.0} | values))
    return path


def _plant_set(tmp_path):
    path = tmp_path / "set.toml"
    path.write_text("grid = {M = {min = 1e-30, max = 2.0, count = 2}}\n")
    return path


def _frf(tmp_path, mag="-40", freq="10"):
    path = tmp_path / "frf.csv"
    rows = [f"{w},{m},-90" for w, m in (("1", "-20"), (freq, mag), ("100", "-60"), ("1000", "-80"))]
    path.write_text("frequency_rad_s,q_mag_db,q_phase_deg\n" + "\n".join(rows) + "\n")
    return path


CLI_CASES = {
    "identify a 1e308 dB magnitude": (lambda t: ["identify", _frf(t, mag="1e308")], ["row 3", "q_mag_db", "400"]),
    "identify a 1e308 rad/s frequency": (lambda t: ["identify", _frf(t, freq="1e308")], ["row 3", "frequency_rad_s"]),
    "identify --fix K=1e308": (lambda t: ["identify", _frf(t), "--fix", "K=1e308"], ["--fix K", "N m/rad"]),
    "plant file M = 1e308": (
        lambda t: ["evaluate", *POINT, "--plant-file", _plant_file(t, M=1e308)],
        ["plant.json: M", "kg m²"],
    ),
    "plant file K = 1e-320": (lambda t: ["evaluate", *POINT, "--plant-file", _plant_file(t, K=1e-320)], [": K"]),
    "plant file a stderr of 1e308": (
        lambda t: ["evaluate", *POINT, "--plant-file", _plant_file(t, K_stderr=1e308)],
        ["K_stderr"],
    ),
    "export --velocity-corner 1e300": (
        lambda t: ["export", *POINT, "--velocity-corner", "1e300", "--out", t / "x"],
        ["--velocity-corner", "rad/s"],
    ),
    "export --rate 1e12": (lambda t: ["export", *POINT, "--rate", "1e12", "--out", t / "x"], ["--rate", "1e+06] Hz"]),
    "export --rate 1e300": (lambda t: ["export", *POINT, "--rate", "1e300", "--out", t / "x"], ["outside the range"]),
    "evaluate --reference zeta=1e9": (lambda t: ["evaluate", *POINT, "--reference", "zeta=1e9"], ["--reference zeta"]),
    "testbed --psd 1e308": (
        lambda t: ["testbed", *POINT, "--signal", "noise", "--psd", "1e308", "--out", t / "x"],
        ["--psd", "W/Hz"],
    ),
    "testbed --impact-peak 1e308": (
        lambda t: ["testbed", *POINT, "--signal", "impact", "--impact-peak", "1e308", "--out", t / "x"],
        ["--impact-peak", "N m"],
    ),
    "testbed --signal plant --seconds 1e-300": (
        lambda t: ["testbed", "--signal", "plant", "--seconds", "1e-300", "--out", t / "x"],
        ["--seconds"],
    ),
    "--plant-range K=1e-300:400": (
        lambda t: ["optimize", "--variant", "1", "--plant-range", "K=1e-300:400:2"],
        ["--plant-range: plant 1 K"],
    ),
    "--plant-set with M = 1e-30": (
        lambda t: ["optimize", "--variant", "1", "--plant-set", _plant_set(t)],
        ["--plant-set: plant 1 M"],
    ),
    "--robust-sigma 1e308": (
        lambda t: [
            "optimize",
            "--variant",
            "1",
            "--plant-file",
            _plant_file(t, dK=0.8, dK_stderr=0.1),  # the damper's box is clipped at 0: no plant is refused
            "--robust-sigma",
            "1e308",
        ],
        ["--robust-sigma"],
    ),
}


@pytest.mark.filterwarnings("error")
@pytest.mark.parametrize("case", sorted(CLI_CASES))
def test_an_extreme_value_is_refused_in_one_line_before_compiled_work(case, tmp_path, capsys, no_kernels):
    argv, words = CLI_CASES[case]
    refused(capsys, argv(tmp_path), *words)
    assert not (tmp_path / "x").exists()


SWEEP_CASES = {
    "optimizer.steps = 1e15": ("optimizer = {steps = 1000000000000000}", "optimizer.steps"),
    "max_clusters = 1e11": ("optimizer = {max_clusters = 100000000000}", "optimizer.max_clusters"),
    "a seed past 2⁶⁴": (f"seed = {2**64 + 1}", "seed"),
    "band = 1000": ("band = 1000.0", "band"),
    "plant M = 1e308": ("plant = {M = 1e308}", "plant.M"),
    "weight wc = 1e-30": ("weight = {wc = 1e-30}", "weight.wc"),
    "a plant set with M = 1e-30": ("[plants]\ngrid = {M = {min = 1e-30, max = 2.0, count = 2}}", "plants"),
}


@pytest.mark.filterwarnings("error")
@pytest.mark.parametrize("case", sorted(SWEEP_CASES))
def test_a_sweep_config_is_held_to_the_same_ranges(case, tmp_path, capsys, no_kernels):
    line, key = SWEEP_CASES[case]
    config = tmp_path / "c.toml"
    config.write_text(f"variants = [1]\nstarts = 8\n{line}\n")
    refused(capsys, ["sweep", config, "--out", tmp_path / "out"], f"{config}: {key}:")
    assert not (tmp_path / "out").exists()


@pytest.fixture(scope="module")
def evaluate_doc():
    text = io.StringIO()
    with contextlib.redirect_stdout(text):
        assert main(["evaluate", *POINT, "--json"]) == 0
    return json.loads(text.getvalue())


VERIFY_CASES = {
    "band 1e308": (("problem", "band_db"), 1e308, "problem.band_db"),
    "M = 1e-320": (("problem", "plant", "M"), 1e-320, "problem.plant.M"),
    "Kq = 1e300": (("params", "Kq"), 1e300, "params.Kq"),
    "Dq = 1e-300": (("params", "Dq"), 1e-300, "params.Dq"),
}


@pytest.mark.filterwarnings("error")
@pytest.mark.parametrize("case", sorted(VERIFY_CASES))
def test_verify_holds_a_documents_problem_and_point_to_the_same_ranges(case, evaluate_doc, tmp_path, capsys):
    keys, value, field = VERIFY_CASES[case]
    doc = json.loads(json.dumps(evaluate_doc))
    d = doc
    for k in keys[:-1]:
        d = d[k]
    d[keys[-1]] = value
    path = tmp_path / "doc.json"
    path.write_text(json.dumps(doc))
    refused(capsys, ["verify", path], f"{path}: {field}:", "outside the range")


def test_the_range_table_is_what_the_entry_points_share():
    from espijax import _limits
    from espijax._robust import MAX_PLANTS
    from espijax.cli._options import MAX_BAND_DB
    from espijax.model import MAX_SEED
    from espijax.proof import MAX_PROOF_PLANTS

    assert MAX_PLANTS == MAX_PROOF_PLANTS == _limits.MAX_PLANTS and MAX_SEED == _limits.MAX_SEED
    assert MAX_BAND_DB == RANGES["band"].hi == 60.0
    # the thesis's problem and the testbed lie inside every range
    thesis = {"M": 1.0, "B": 0.598, "K": 374.0, "dK": 0.0, "Kv": 200.0, "zeta": 0.7, "KN": 150.0, "wc": 100.0}
    for k, v in (thesis | {"band": 6.0, "rate": 3000.0, "velocity_corner": 500.0}).items():
        assert check_range(k, v, k) == v
    with pytest.raises(InputError, match=r"^here: 0 is outside the range of band, \(0, 60\] dB$"):
        check_range("band", 0, "here")
    with pytest.raises(InputError, match="a number is needed"):
        check_range("M", "1", "here")
    with pytest.raises(InputError, match="past float64"):
        check_range("M", 10**400, "here")


@pytest.mark.slow
def test_identify_writes_no_plant_file_outside_the_ranges_it_would_be_read_with(tmp_path, capsys):
    """Data no joint makes (±400 dB, ±1e6 degrees alternating) fits to M = 0: a plant.json every other
    verb would refuse is a failed fit (exit 1, one line), and nothing is written."""
    rows = [f"{10 ** (k / 4)!r},{-400 if k % 2 else 400},{1e6 if k % 3 else -1e6}" for k in range(30)]
    data = tmp_path / "wild.csv"
    data.write_text("frequency_rad_s,q_mag_db,q_phase_deg\n" + "\n".join(rows) + "\n")
    code = main(["identify", str(data), "--out", str(tmp_path / "id")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 1 and len(err) == 1 and "outside the physical ranges" in err[0], err
    assert not (tmp_path / "id").exists()
