"""The sampled noise model from the command line: refusals before any work, a verified evaluation and a
tampered file refuted (slow)."""

from __future__ import annotations

import json

import pytest

from espijax.cli import main


def _cli(capsys, *args):
    code = main(list(args))
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.mark.parametrize(
    ("args", "flag"),
    [
        (("--rate", "1000"), "--rate"),
        (("--delay", "1"), "--delay"),
        (("--noise-model", "miso", "--discretisation", "tustin"), "--discretisation"),
        (("--noise-model", "sampled", "--rate", "300"), "--rate"),
        (("--noise-model", "sampled", "--rate", "inf"), "--rate"),
        (("--noise-model", "sampled", "--delay", "9"), "--delay"),
        (("--noise-model", "sampled", "--delay", "-1"), "--delay"),
        (("--noise-model", "sampled", "--delay", "nan"), "--delay"),
        (("--noise-model", "sampled", "--delay", "8.5"), "--delay"),
        (("--noise-model", "sampled", "--discretisation", "euler"), "--discretisation"),
    ],
)
def test_bad_sampling_is_refused_naming_the_flag(capsys, args, flag):
    code, out, err = _cli(capsys, "evaluate", "--variant", "2", *args)
    assert code == 2 and out == ""
    assert err.startswith("espijax: error:") and flag in err and err.count("\n") == 1, err


def test_sampling_flags_beside_a_problem_file_are_refused(capsys):
    code, _, err = _cli(capsys, "evaluate", "--problem", "experiments/problems/pid_joint.toml", "--rate", "1000")
    assert code == 2 and "--rate" in err, err


@pytest.mark.slow
def test_an_unstable_sampled_loop_is_proven_so_and_a_tampered_claim_refuted(capsys, tmp_path):
    # the controller of test_sampled's destabilising delay: evaluate says unstable, verify proves it, and
    # the same file claiming stability is refuted (exit 1)
    out = tmp_path / "unstable"  # --out names a folder: the result is out/result.json
    params = ["--param", "Kq=273.3", "--param", "Km=745.5", "--param", "Dq=23.1", "--param", "Deta=600"]
    code, _, err = _cli(
        capsys,
        *("evaluate", "--variant", "2", "--params", "free", *params, "--param", "m=0.39"),
        *("--noise-model", "sampled", "--rate", "1000", "--delay", "1"),
        *("--velocity-corner", "2000", "--derivative-corner", "2000", "--out", str(out), "--json"),
    )
    assert code == 0, err
    doc = json.loads((out / "result.json").read_text())
    assert doc["problem"]["noise_model"] == "sampled"
    assert doc["sampled"]["sampling"] == {"rate": 1000.0, "delay": 1, "discretisation": "tustin"}
    assert doc["sampled"]["stable"] is False and doc["sampled"]["certified"] is False
    assert doc["sampled"]["proof"]["stable"] is False
    assert doc["stable"] is True  # the continuous SISO loop of the same controller
    doc["sampled"]["stable"] = True  # every other claim of the file stays proven (verify re-proves them)
    tampered = tmp_path / "tampered.json"
    tampered.write_text(json.dumps(doc))
    code, stdout, _ = _cli(capsys, "verify", str(tampered))
    assert code == 1
    refuted = [ln for ln in stdout.splitlines() if ln.startswith("REFUTED")]
    assert refuted == [ln for ln in refuted if "(sampled): stable" in ln] and len(refuted) == 1, stdout


@pytest.mark.parametrize(
    "args",
    [
        ("export", "--variant", "2", "--discretisation", "euler"),
        ("testbed", "--signal", "plant", "--discretisation", "zoh"),
    ],
)
def test_a_discretisation_where_it_cannot_be_is_refused_naming_the_flag(capsys, args):
    code, out, err = _cli(capsys, *args)
    assert code == 2 and out == "" and "--discretisation" in err and err.count("\n") == 1, err
