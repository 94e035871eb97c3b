"""`espijax sweep --problem FILE`: a design problem's starts in resumable batches, the best polished,
checked, proven and written as a document `verify` re-proves. The loop is the one solved by hand in
tests/test_design_polish.py: P = 1/(s + 2), u = k (r − y), min ‖y/d_u‖∞ = 1/(2 + k) s.t. ‖u/n_y‖∞ = k ≤ 5."""

import json

import pytest
from conftest import HAND_LOOP_TOML

from espijax.cli import main

PROBLEM = HAND_LOOP_TOML + "[tune]\nstarts = 4\nsteps = 40\n"


def _run(capsys, *args):
    code = main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize(
    "args, match",
    [
        ((), "give a sweep config"),
        (("cfg.toml", "--problem", "p.toml"), "give a sweep config"),
        (("experiments/data/sweep.toml", "--starts", "8"), "--starts applies with --problem only"),
        (("--problem", "{p}", "--batch-starts", "3"), "--batch-starts"),
    ],
)
def test_bad_sweep_arguments_are_refused_before_any_work(capsys, tmp_path, args, match):
    p = tmp_path / "p.toml"
    p.write_text(PROBLEM)
    args = [a.replace("{p}", str(p)) for a in args]
    code, out, err = _run(capsys, "sweep", *args, "--out", str(tmp_path / "o"))
    assert code == 2 and not out and match in err and err.count("\n") == 1, err
    assert not (tmp_path / "o").exists()


@pytest.mark.slow  # two sweeps of a small problem (the descent's program compiled once)
def test_an_interrupted_sweep_resumes_to_the_same_proven_result(capsys, tmp_path):
    p = tmp_path / "p.toml"
    p.write_text(PROBLEM)
    full, cut = tmp_path / "full", tmp_path / "cut"
    assert _run(capsys, "sweep", "--problem", str(p), "--out", str(full), "--batch-starts", "2")[0] == 0
    doc = json.loads((full / "results.json").read_text())
    # the optimum solved by hand: k* = 5, J* = 1/7 (rtol 1e-6: the polish's last step is 1e-7 in log k)
    assert doc["result"]["certified"] and doc["proof"]["proven"]
    assert doc["result"]["values"]["k"] == pytest.approx(5.0, rel=1e-6)
    assert doc["result"]["objective"] == pytest.approx(1 / 7, rel=1e-6)
    # a kill mid-write: the first record whole, the second half written
    first = (full / "records.jsonl").read_text().splitlines()[0]
    cut.mkdir()
    (cut / "manifest.json").write_text((full / "manifest.json").read_text())
    (cut / "records.jsonl").write_text(first + '\n{"batch": 1, "certif')
    code, out, err = _run(capsys, "sweep", "--problem", str(p), "--out", str(cut), "--batch-starts", "2", "--json")
    assert code == 0, err
    again = json.loads(out)
    assert again["sweep"]["batches_resumed"] == 1 and again["sweep"]["batches_run"] == 1
    assert again["result"] == doc["result"] and again["proof"] == doc["proof"]
    code, out, err = _run(capsys, "verify", str(cut / "results.json"))
    assert code == 0, out + err
    # the same folder with other settings: refused, naming it
    code, out, err = _run(capsys, "sweep", "--problem", str(p), "--out", str(cut), "--batch-starts", "1")
    assert code == 2 and "another sweep" in err
