"""`espijax verify` cannot be fooled: a document is held to its verb's schema before any proof
work, every field it cannot read is exit 2 with the field's path, and nothing unchecked is
reported as proven (issue 31's cases: NaN and wrong-typed claims, claims removed, lists and
strings where numbers belong)."""

from __future__ import annotations

import contextlib
import copy
import io
import json

import pytest


@pytest.fixture(scope="module")
def evaluate_doc():
    """`espijax evaluate --json` of the Table 4.1 ESπ4 point (certified, as the thesis reports)."""
    from espijax.cli import main

    text = io.StringIO()
    with contextlib.redirect_stdout(text):
        assert main(["evaluate", "--variant", "4", "--param", "Km=1000.6", "--param", "m=0.0754", "--json"]) == 0
    return json.loads(text.getvalue())


def _result(ev: dict) -> dict:
    """An optimize variant result (`VariantResult.to_json`'s shape) whose optimum is the evaluated
    point: certified, its ‖·‖∞ the evaluated one, one distinct optimum (itself)."""
    keys = ("params", "hinf", "peak_frequency", "impedance_margin_db", "stable", "certified", "proof")
    out = {"variant": ev["variant"], "starts": 1, "feasible_starts": 1, **{k: ev[k] for k in keys}}
    out["distinct_optima"] = [{"params": dict(ev["params"]), "hinf": ev["hinf"]}]
    return out


@pytest.fixture(scope="module")
def docs(evaluate_doc):
    """A genuine document of each kind, built from the evaluated point."""
    ev = evaluate_doc
    res = _result(ev)
    optimize = {
        "schema_version": 2,
        "verb": "optimize",
        "problem": ev["problem"],
        "variants": [res, copy.deepcopy(res)],
    }
    plant = ev["problem"]["plant"]
    robust = {
        "schema_version": 2,
        "verb": "optimize",
        "problem": ev["problem"] | {"plant_set_size": 1},
        "plants": [dict(plant)],
        "variants": [{"variant": 4, "robust": res, "nominal": res}],
    }
    return {"evaluate": ev, "optimize": optimize, "robust": robust}


def verify(capsys, path):
    from espijax.cli import main

    code = main(["verify", str(path)])
    return code, capsys.readouterr()


def _write(tmp_path, doc, name="doc.json"):
    path = tmp_path / name
    path.write_text(doc if isinstance(doc, str) else json.dumps(doc))
    return path


@pytest.mark.parametrize("kind", ["evaluate", "optimize", "robust"])
def test_a_genuine_document_is_still_proven(docs, kind, tmp_path, capsys):
    code, out = verify(capsys, _write(tmp_path, docs[kind]))
    assert code == 0, out.out + out.err
    assert "REFUTED" not in out.out and "UNDECIDED" not in out.out and " claims proven on " in out.out


def _set(path, value):
    """A change at ``path`` (keys and indices) of a document."""

    def change(doc):
        *head, last = path
        d = doc
        for k in head:
            d = d[k]
        d[last] = value

    return change


def _strip_claims(doc):
    for r in doc["variants"]:
        for d in (r, *r["distinct_optima"]):
            for k in ("stable", "hinf", "impedance_margin_db", "certified", "proof"):
                d.pop(k, None)


NAN = float("nan")

#: issue 31's list: (document kind, change, the path named in the one error line)
HOSTILE = {
    "NaN hinf": ("optimize", _set(("variants", 1, "hinf"), NAN), "variants[1].hinf"),
    "hinf the string 6.39": ("optimize", _set(("variants", 1, "hinf"), "6.39"), "variants[1].hinf"),
    "stable the string false": ("evaluate", _set(("stable",), "false"), "stable"),
    "NaN grid margin": ("evaluate", _set(("impedance_margin_db",), NAN), "impedance_margin_db"),
    "NaN continuous margin": ("evaluate", _set(("impedance_margin_continuous_db",), NAN), "impedance_margin_cont"),
    "every claim removed": ("optimize", _strip_claims, "variants[0]."),
    "hinf a list": ("optimize", _set(("variants", 0, "hinf"), [4.0]), "variants[0].hinf"),
    "a parameter a list": ("evaluate", _set(("params", "Kq"), [200.0]), "params.Kq"),
    "a parameter a 400-digit integer": ("evaluate", _set(("params", "Kq"), 10**400), "params.Kq"),
    "enclosure [null, 7]": ("evaluate", _set(("proof", "hinf_enclosure"), [None, 7]), "proof.hinf_enclosure[0]"),
    "enclosure a string": ("evaluate", _set(("proof", "hinf_enclosure"), "4"), "proof.hinf_enclosure"),
    "variants an integer": ("optimize", _set(("variants",), 3), "variants"),
    "plants an integer": ("robust", _set(("plants",), 3), "plants"),
    "MISO sensors a list": ("optimize", _set(("problem", "sensors"), [1, 2]), "problem.sensors"),
    "a misspelt plant key": ("evaluate", _set(("problem", "plant", "dk"), 1.0), "problem.plant.dk"),
    "certified the number 1": ("optimize", _set(("variants", 0, "certified"), 1), "variants[0].certified"),
    "a distinct optimum's hinf a string": (
        "optimize",
        _set(("variants", 0, "distinct_optima", 0, "hinf"), "4"),
        "variants[0].distinct_optima[0].hinf",
    ),
    "a distinct optimum claiming certified false": (
        "optimize",
        _set(("variants", 0, "distinct_optima", 0, "certified"), False),
        "variants[0].distinct_optima[0].certified",
    ),
    "band a string": ("evaluate", _set(("problem", "band_db"), "6"), "problem.band_db"),
    "5000 plants (optimize takes at most 4096)": (
        "robust",
        lambda d: d.__setitem__("plants", d["plants"] * 5000),
        "plants",
    ),
    "a plant dropped from a robust document": (
        "robust",
        lambda d: d["plants"].append(dict(d["plants"][0])),  # 2 plants listed, plant_set_size 1
        "problem.plant_set_size",
    ),
    "a robust plant's K a list": ("robust", _set(("plants", 0, "K"), [374.0]), "plants[0].K"),
}


@pytest.mark.parametrize("case", sorted(HOSTILE))
def test_a_document_verify_cannot_read_is_exit_2_naming_the_field(docs, case, tmp_path, capsys):
    kind, change, field = HOSTILE[case]
    doc = copy.deepcopy(docs[kind])
    change(doc)
    path = _write(tmp_path, json.dumps(doc))  # NaN is written as the literal NaN, as an attacker would
    code, out = verify(capsys, path)
    lines = out.err.strip().splitlines()
    assert code == 2 and len(lines) == 1, (case, code, out.out[-300:], out.err)
    assert lines[0].startswith(f"espijax: error: {path}: {field}"), lines[0]
    assert "proven" not in out.out  # refused before any proof work


def test_a_point_whose_claims_are_all_null_is_not_proven(docs, tmp_path, capsys):
    """A least infeasible point whose one claim (its margin) is null: a well-formed document with
    nothing to check in it is exit 1, its point UNDECIDED, never "0 of 0 claims proven"."""
    ev = docs["evaluate"]
    doc = copy.deepcopy(docs["optimize"])
    doc["variants"] = [
        {
            "variant": 4,
            "starts": 1,
            "feasible_starts": 0,
            "certified": False,
            "least_infeasible": {"params": ev["params"], "impedance_margin_db": None},
        }
    ]
    code, out = verify(capsys, _write(tmp_path, doc))
    assert code == 1 and "UNDECIDED" in out.out and "no claim to check" in out.out, out.out


def test_the_python_api_holds_a_document_to_its_schema(docs):
    from espijax import InputError, points_of

    doc = copy.deepcopy(docs["optimize"])
    doc["variants"][0]["hinf"] = "6.39"
    with pytest.raises(InputError, match=r"^mine: variants\[0\]\.hinf: a number is needed, got a string$"):
        points_of(doc, "mine")
    assert len(points_of(docs["optimize"], "mine")) == 4  # two optima, each with its distinct optimum


def test_a_sweeps_manifest_whose_config_was_edited_is_refused(tmp_path, capsys):
    """A sweep's results are proven on its manifest's config: one edited behind its hash is refused."""
    import tomllib

    from espijax._sweep import parse_config

    cfg = parse_config(tomllib.loads("variants = [1]\nstarts = 8\n"))
    manifest = {"config_hash": cfg.digest(), "config": cfg.canonical()}
    (tmp_path / "results.json").write_text(json.dumps({"config_hash": cfg.digest(), "results": []}))
    (tmp_path / "manifest.json").write_text(json.dumps(manifest))
    code, out = verify(capsys, tmp_path / "results.json")
    assert code == 2 and "no reported point" in out.err, out.err  # the genuine pair is read
    manifest["config"]["band"] = 12.0
    (tmp_path / "manifest.json").write_text(json.dumps(manifest))
    code, out = verify(capsys, tmp_path / "results.json")
    assert code == 2 and "does not hash to its config_hash" in out.err, out.err
