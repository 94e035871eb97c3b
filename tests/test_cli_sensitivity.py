"""``espijax sensitivity`` (issue 33, item 3): the elasticities of a certified optimum in one command."""

from __future__ import annotations

import json

import pytest


def cli(capsys, *args):
    from espijax.cli import main

    code = main(list(args))
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.mark.parametrize(
    ("args", "flag"),
    [
        (("--variant", "0"), "--variant 0"),
        (("--variant", "7"), "unknown variant"),
        (("--variant", "2", "--plant", "dK=0.1"), "--plant"),
        (("--variant", "2", "--reference", "zeta=0.9"), "--reference"),
        (("--variant", "2", "--starts", "0"), "--starts"),
        (("--variant", "2", "--band", "-1"), "--band"),
    ],
)
def test_bad_input_is_refused_before_any_work(capsys, args, flag):
    code, out, err = cli(capsys, "sensitivity", *args)
    assert code == 2 and not out
    assert err.startswith("espijax: error:") and flag in err and err.count("\n") == 1


@pytest.mark.slow
def test_check_agrees_with_re_optimisation_on_the_thesis_problem(capsys):
    """ESπ1: implicit differentiation against central differences of exact re-optimisation (1e-3)."""
    code, out, err = cli(capsys, "sensitivity", "--variant", "1", "--starts", "8", "--check", "--json")
    assert code == 0, err
    doc = json.loads(out)
    # the JSON carries the elasticities of every parameter (one optimisation: the slow set's)
    assert doc["verb"] == "sensitivity" and doc["variant"] == 1
    assert set(doc["elasticities"]) == set(doc["check"]) == {"M", "B", "K", "Kv", "band", "KN", "wc"}
    assert all(set(e) == {"hinf", "X"} for e in doc["elasticities"].values())
    assert doc["peak_frequency"] == "inf" and doc["multipliers"][0] > 0
    for p, e in doc["elasticities"].items():
        fd = doc["check"][p]
        assert abs(e["hinf"] - fd["hinf"]) < 1e-3 and abs(e["X"] - fd["X"]) < 1e-3, (p, e, fd)
