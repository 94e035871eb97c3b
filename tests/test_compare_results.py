"""`experiments/compare_results.py`: two result files compared field by field (``seconds`` aside)."""

from __future__ import annotations

import importlib.util
import json
import math
from pathlib import Path

from hypothesis import given, settings
from hypothesis import strategies as st

_SPEC = importlib.util.spec_from_file_location(
    "compare_results", Path(__file__).resolve().parents[1] / "experiments" / "compare_results.py"
)
compare = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(compare)

# the shape of an optimize --json output, one line like espijax's
_RESULT = {
    "verb": "optimize",
    "seconds": 1.96,
    "variants": [{"params": {"X": 5.398030568791927, "m": None}, "hinf": 4.1397412827222295, "seconds": 1.96}],
}


def _files(tmp_path, a, b):
    pa, pb = tmp_path / "a.json", tmp_path / "b.json"
    pa.write_text(json.dumps(a))
    pb.write_text(json.dumps(b))
    return str(pa), str(pb)


def test_files_that_differ_in_their_wall_times_only_are_identical(tmp_path, capsys):
    other = json.loads(json.dumps(_RESULT))
    other["seconds"] = other["variants"][0]["seconds"] = 9.0
    assert compare.main(list(_files(tmp_path, _RESULT, other))) == 0
    assert capsys.readouterr().out.strip() == "identical"


def test_a_last_digit_a_missing_key_and_a_type_are_each_reported_with_their_path(tmp_path, capsys):
    other = json.loads(json.dumps(_RESULT))
    other["variants"][0]["params"]["X"] = 5.3980305687919055  # the 15th digit
    del other["variants"][0]["hinf"]
    other["verb"] = 1
    assert compare.main(list(_files(tmp_path, _RESULT, other))) == 1
    out = capsys.readouterr().out
    assert out.startswith("3 differences")
    for path in (".variants[0].params.X", ".variants[0].hinf", ".verb"):
        assert f"  {path}:" in out


def test_floats_are_compared_by_their_bits():
    # NaN (JSON NaN) equals NaN; 0.0 and -0.0 compare equal as numbers but are two floats
    assert compare.differences({"x": math.nan}, {"x": math.nan}) == []
    assert compare.differences({"x": 0.0}, {"x": -0.0}) == [(".x", 0.0, -0.0)]
    (path, nan, one), *rest = compare.differences({"x": math.nan}, {"x": 1.0})
    assert (path, one, rest) == (".x", 1.0, []) and math.isnan(nan)


def test_a_file_that_is_not_json_is_refused_with_one_line_naming_it(tmp_path, capsys):
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    good, _ = _files(tmp_path, _RESULT, _RESULT)
    assert compare.main([good, str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "bad.json" in err[0]


_LEAVES = st.one_of(st.none(), st.booleans(), st.integers(), st.floats(allow_nan=True), st.text(max_size=4))
_DOCS = st.recursive(
    _LEAVES, lambda kids: st.lists(kids, max_size=3) | st.dictionaries(st.text(max_size=3), kids, max_size=3)
)


@settings(max_examples=80, deadline=None)
@given(_DOCS)
def test_a_document_equals_itself_and_a_nudged_float_is_found(doc):
    assert compare.differences(doc, json.loads(json.dumps(doc))) == []
    nudged = {"wrapped": [doc, 1.5]}
    moved = {"wrapped": [doc, math.nextafter(1.5, 2.0)]}
    assert compare.differences(nudged, moved) == [(".wrapped[1]", 1.5, math.nextafter(1.5, 2.0))]
