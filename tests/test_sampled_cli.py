"""The sampled noise model from the command line: refusals before any work, a verified evaluation and a
tampered file refuted (slow)."""

from __future__ import annotations

import json

import numpy as np
import pytest

import espijax as ej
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


def _sampled_result(tmp_path, delay=1, discretisation="zoh"):
    """An evaluate result of the sampled model, written by hand in evaluate's schema (no work done): the
    refusals below read only its problem echo and point."""
    doc = {
        "verb": "evaluate",
        "variant": 2,
        "params": {"X": 2.7273, "m/M": 0.3898},
        "problem": {
            "plant": {"M": 1.0, "B": 0.598, "K": 374.0, "dK": 0.0, "dtheta": 0.0, "dq": 0.0},
            "reference": {"Kv": 200.0, "zeta": 0.7},
            "weight": {"KN": 150.0, "wc": 100.0},
            "band_db": 6.0,
            "param_set": "thesis",
            "noise_model": "sampled",
            "sensors": {"observer_gain": None, "derivative_corner": 500.0, "velocity_corner": 500.0},
            "sampling": {"rate": 3000.0, "delay": delay, "discretisation": discretisation},
        },
    }
    path = tmp_path / f"sampled-{delay}-{discretisation}.json"
    path.write_text(json.dumps(doc))
    return str(path)


@pytest.mark.parametrize(
    ("verb", "flag", "value"),
    [
        ("evaluate", "--discretisation", "tustin"),
        ("evaluate", "--rate", "3000"),
        ("evaluate", "--delay", "1"),
        ("export", "--rate", "1000"),
        ("export", "--discretisation", "zoh"),
        ("testbed", "--delay", "1"),
    ],
)
def test_sampling_flags_beside_a_sampled_result_are_refused(capsys, tmp_path, verb, flag, value):
    """A sampled result fixes its rate, delay and discretisation: a flag beside --from is refused, naming it
    (before, export and testbed took their own defaults and evaluate the continuous MISO loop, silently)."""
    extra = ("--signal", "noise") if verb == "testbed" else ()
    code, out, err = _cli(capsys, verb, "--from", _sampled_result(tmp_path), *extra, flag, value)
    assert code == 2 and out == "" and err.count("\n") == 1, err
    assert err.startswith(f"espijax: error: {flag} conflicts with --from") and "sampling" in err, err


@pytest.mark.parametrize("model", ["siso", "miso"])
def test_another_noise_model_beside_a_sampled_result_is_refused(capsys, tmp_path, model):
    """`evaluate --from SAMPLED --noise-model miso` ran the sampled loop and said nothing (a flag the file fixes
    overridden silently); `--noise-model sampled` beside it was refused as conflicting with "a MISO result"."""
    code, out, err = _cli(capsys, "evaluate", "--from", _sampled_result(tmp_path), "--noise-model", model)
    assert code == 2 and out == "" and err.count("\n") == 1, err
    assert f"--noise-model {model} conflicts with --from" in err and "a sampled result" in err, err


@pytest.mark.parametrize("verb", ["testbed", "export"])
def test_a_fractional_delay_is_refused_by_the_verbs_that_run_whole_samples(capsys, verb):
    code, out, err = _cli(capsys, verb, "--variant", "2", "--delay", "1.5")
    assert code == 2 and out == "" and "--delay" in err and "whole samples only" in err, err


def test_a_fractional_delay_result_is_refused_by_the_testbed(capsys, tmp_path):
    code, out, err = _cli(capsys, "testbed", "--from", _sampled_result(tmp_path, 1.5), "--signal", "noise")
    assert code == 2 and out == "" and "1.5 samples" in err and "whole samples" in err, err


@pytest.mark.slow
def test_a_sampled_result_round_trips_through_evaluate_and_export(capsys, tmp_path):
    """`evaluate --from` a zoh result at delay 1 gives the same document (the sampled loop again, not the
    continuous one), and `export --from` it is the zoh controller `export --discretisation zoh` gives."""
    args = ("--variant", "2", "--param", "X=2.7273", "--param", "m=0.3898")
    code, first, err = _cli(
        capsys, "evaluate", *args, "--noise-model", "sampled", "--delay", "1", "--discretisation", "zoh", "--json"
    )
    assert code == 0, err
    path = tmp_path / "zoh.json"
    path.write_text(first)
    code, again, err = _cli(capsys, "evaluate", "--from", str(path), "--json")
    assert code == 0, err
    assert json.loads(again) == json.loads(first)
    code, carried, err = _cli(capsys, "export", "--from", str(path), "--out", str(tmp_path / "a"), "--json")
    assert code == 0, err
    code, direct, err = _cli(capsys, "export", *args, "--discretisation", "zoh", "--out", str(tmp_path / "b"), "--json")
    assert code == 0, err
    carried, direct = json.loads(carried), json.loads(direct)
    assert carried["discretisation"].startswith("zero-order-hold")
    for key in ("A", "B", "C", "D", "rate_hz"):
        assert carried[key] == direct[key], key
    # the stability check is of the loop that was certified: delay 1 (the export without --from: delay 0)
    assert carried["delay_samples"] == 1 and direct["delay_samples"] == 0
    assert carried["problem"]["sampling"] == {"rate": 3000.0, "delay": 1, "discretisation": "zoh"}
    c = ej.from_thesis(2, ej.thesis_vector(2, {"X": 2.7273, "m": 0.3898}))
    for doc, delay in ((carried, 1), (direct, 0)):
        tb = ej.make_testbed(2, c, ej.Plant(), ej.TESTBED_SENSORS, 3000.0, delay=delay, discretisation="zoh")
        radius = np.max(np.abs(np.linalg.eigvals(ej.closed_loop_matrices(tb)[0])))  # numpy's own eigenvalues
        assert doc["closed_loop_spectral_radius"] == pytest.approx(radius, rel=1e-12), delay
    assert carried["closed_loop_spectral_radius"] != direct["closed_loop_spectral_radius"]
