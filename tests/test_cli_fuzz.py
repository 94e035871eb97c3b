"""A CLI fuzz: argv drawn from the option grammar, each with at least one bad element for the long
verbs, so that every run must end at once with exit code 2 and one line on stderr; evaluate also
gets valid and extreme values and must end with 0, 1 or 2. Never a traceback, never a signal."""

from __future__ import annotations

import time

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from espijax.cli import main

NUMBERS = st.sampled_from(["1", "0.5", "374", "1e-3", "2e4"])
BAD_NUMBERS = st.sampled_from(["0", "-1", "nan", "inf", "-inf", "1e400", "abc", "", "1e-400", "0x10"])
KEYS = {"--plant": ("M", "B", "K"), "--reference": ("Kv", "zeta"), "--weight": ("KN", "wc")}


@st.composite
def keyval(draw, option: str, bad: bool):
    keys = draw(st.lists(st.sampled_from(KEYS[option]), min_size=1, max_size=3, unique=not bad))
    values = [draw(BAD_NUMBERS if bad and i == 0 else NUMBERS) for i in range(len(keys))]
    spec = ",".join(f"{k}={v}" for k, v in zip(keys, values, strict=True))
    if bad and draw(st.booleans()):
        spec = draw(st.sampled_from([spec + ",", ",," + spec, spec.replace("=", ":"), "Q=1", ""]))
    return [option, spec]


@st.composite
def bad_element(draw, verb: str):
    """One element that must be refused: a bad number, key, flag, path or count."""
    kind = draw(st.sampled_from(["keyval", "band", "flag", "variant", "path", "count", "seed"]))
    if kind == "keyval":
        return draw(keyval(draw(st.sampled_from(sorted(KEYS))), bad=True))
    if kind == "band":
        return ["--band", draw(st.sampled_from(["-6", "0", "nan", "1e6", "x"]))]
    if kind == "flag":
        return [draw(st.sampled_from(["--bogus", "--plant-range", "--velocity-corner"])), "zz"]
    if kind == "variant":
        return ["--variant", draw(st.sampled_from(["5", "-1", "two", "1.5", "0" if verb == "optimize" else "9"]))]
    if kind == "path":
        # paths that even root cannot write (a missing folder is creatable by root)
        return ["--out", draw(st.sampled_from(["/proc/x", "/dev/null/x", "/proc/self/x.json"]))]
    if kind == "seed":
        return ["--seed", draw(st.sampled_from(["-1", "99999999999999999999", "1.5"]))]
    flag = {"optimize": "--starts", "testbed": "--seconds"}.get(verb, "--band")
    return [flag, draw(st.sampled_from(["0", "-3", "1000000000000", "1e12"]))]


@st.composite
def long_verb_argv(draw):
    verb = draw(st.sampled_from(["optimize", "testbed", "reproduce"]))
    argv = [verb]
    if verb != "reproduce":
        argv += ["--variant", draw(st.sampled_from(["1", "2", "3", "4"]))]
    if verb == "testbed":
        argv += ["--signal", draw(st.sampled_from(["noise", "impact"]))]
    if verb != "reproduce" and draw(st.booleans()):
        argv += draw(keyval(draw(st.sampled_from(sorted(KEYS))), bad=False))
    argv += draw(bad_element(verb))
    return argv


@pytest.mark.slow
@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(long_verb_argv())
def test_bad_argv_of_a_long_verb_is_refused_at_once(capsys, argv):
    t0 = time.perf_counter()
    code = main(argv)
    elapsed = time.perf_counter() - t0
    err = capsys.readouterr().err
    assert code == 2, (argv, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("espijax: error:"), (argv, err)
    assert elapsed < 5.0, (argv, elapsed)  # refused before any work: no optimisation, no simulation


@pytest.mark.slow
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    variant=st.sampled_from(["0", "1", "2", "3", "4"]),
    extra=st.lists(st.sampled_from(["plant", "reference", "weight", "bad"]), max_size=3),
    data=st.data(),
)
def test_evaluate_ends_with_0_1_or_2_and_never_a_traceback(capsys, variant, extra, data):
    argv = ["evaluate", "--variant", variant, "--json"]
    for e in extra:
        if e == "bad":
            argv += data.draw(bad_element("evaluate"))
        else:
            argv += data.draw(keyval(f"--{e}", bad=False))
    code = main(argv)
    err = capsys.readouterr().err
    assert code in (0, 1, 2), (argv, err)
    assert "Traceback" not in err and "internal error" not in err, (argv, err)


# ---- hostile files, documents and output paths (issue 31) ----

FILE_TIMEOUT = 30  # s; every refusal below takes well under one


def _in_thread(argv, fifo=None):
    """``main(argv)`` in a thread joined with a timeout (a FIFO read blocks: a hang fails, never blocks)."""
    import os
    import threading

    box = {}
    t = threading.Thread(target=lambda: box.setdefault("code", main([str(a) for a in argv])), daemon=True)
    t.start()
    t.join(FILE_TIMEOUT)
    if t.is_alive() and fifo is not None:
        os.close(os.open(fifo, os.O_WRONLY | os.O_NONBLOCK))  # release the reader
        t.join(5)
    assert "code" in box, f"{argv} still running after {FILE_TIMEOUT} s"
    return box["code"]


def _hostile_file(kind: str, folder, suffix: str):
    """A file no reader may accept: (path, a FIFO to release or None)."""
    import os

    path = folder / f"in{suffix}"
    if kind == "fifo":
        os.mkfifo(path)
        return path, path
    if kind in ("/dev/zero", "/dev/null", "/dev/urandom"):
        return kind, None
    if kind == "folder":
        path.mkdir()
        return path, None
    if kind == "oversize":
        from espijax._read import MAX_DOCUMENT_BYTES, MAX_TABLE_BYTES

        with open(path, "wb") as fh:
            fh.truncate((MAX_TABLE_BYTES if suffix == ".csv" else MAX_DOCUMENT_BYTES) + 1)
        return path, None
    text = {
        "json nesting": "[" * 100_000 + "]" * 100_000,
        "toml nesting": "a = " + "{b = " * 50_000 + "1" + "}" * 50_000,
        "csv field": "frequency_rad_s,q_mag_db,q_phase_deg\n1," + "9" * 200_000 + ",3\n",
        "big integer": '{"M": 1' + "0" * 400 + ', "B": 1, "K": 1}',
        "toml big integer": "variants = [1]\nstarts = 1" + "0" * 400 + "\n",
        "repeated key": '{"M": 1.0, "M": 2.0, "B": 0.598, "K": 374.0}',
        "NaN": '{"M": NaN, "B": 0.598, "K": 374.0}',
        "binary": "\x00\xff\xfe garbage",
        "empty": "",
        "extreme": '{"M": 1e308, "B": 0.598, "K": 374.0}',
    }[kind]
    path.write_bytes(text.encode("utf-8", "surrogateescape") if kind != "binary" else b"\x00\xff\xfe garbage")
    return path, None


FILE_VERBS = {
    "identify": (".csv", lambda p, d: ["identify", p, "--out", d / "out"]),
    "plant-file": (".json", lambda p, d: ["evaluate", "--variant", "1", "--plant-file", p]),
    "verify": (".json", lambda p, d: ["verify", p]),
    "sweep": (".toml", lambda p, d: ["sweep", p, "--out", d / "out"]),
    "plant-set": (".toml", lambda p, d: ["optimize", "--variant", "1", "--plant-set", p, "--out", d / "o"]),
}
FILE_KINDS = [
    "fifo",
    "/dev/zero",
    "/dev/null",
    "/dev/urandom",
    "folder",
    "oversize",
    "json nesting",
    "toml nesting",
    "csv field",
    "big integer",
    "toml big integer",
    "repeated key",
    "NaN",
    "binary",
    "empty",
    "extreme",
]


@pytest.mark.slow
@pytest.mark.parametrize("kind", FILE_KINDS)
@pytest.mark.parametrize("verb", sorted(FILE_VERBS))
def test_a_hostile_input_file_is_refused_in_one_line_and_nothing_is_written(capsys, tmp_path, verb, kind):
    # every pair, not a sample of them: a sample once left `identify` of a 200,000-character line unrun
    folder = tmp_path
    suffix, argv = FILE_VERBS[verb]
    path, fifo = _hostile_file(kind, folder, suffix)
    t0 = time.perf_counter()
    code = _in_thread(argv(path, folder), fifo)
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and lines[0].startswith("espijax: error:"), (verb, kind, code, err)
    assert time.perf_counter() - t0 < 10, (verb, kind)  # before any compiled work
    assert not (folder / "out").exists() and not (folder / "o.json").exists(), (verb, kind)


@pytest.fixture(scope="module")
def evaluate_document():
    import contextlib
    import io
    import json

    text = io.StringIO()
    with contextlib.redirect_stdout(text):
        assert main(["evaluate", "--variant", "4", "--param", "Km=1000.6", "--param", "m=0.0754", "--json"]) == 0
    return json.loads(text.getvalue())


def _paths(doc, prefix=()):
    """Every (path, value) of a JSON document."""
    yield prefix, doc
    items = doc.items() if isinstance(doc, dict) else enumerate(doc) if isinstance(doc, list) else ()
    for k, v in items:
        yield from _paths(v, (*prefix, k))


#: values no field of a result may hold (never a JSON number of the policy): exit 2 wherever they stand
NOT_NUMBERS = [float("nan"), float("inf"), -float("inf"), 10**400]
#: values of the wrong type for every claim, parameter and problem field
WRONG_TYPES = ["6.39", "false", [4.0], {"a": 1}, [None, 7]]
READ_KEYS = {"hinf", "stable", "certified", "impedance_margin_db", "impedance_margin_continuous_db", "variant"}
#: the fields verify reads (the problem it proves on, the point, its proof block): a wrong type there is exit 2
READ_PREFIXES = {
    ("problem",),
    ("params",),
    ("proof",),
    *(("problem", k) for k in ("plant", "reference", "weight", "band_db", "sensors")),
    *(("proof", k) for k in ("stable", "grid_band", "continuous_band", "hinf_enclosure", "certified")),
}


@pytest.mark.slow
@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_verify_of_a_mutated_document_is_never_fooled_and_never_crashes(
    capsys, tmp_path_factory, evaluate_document, data
):
    """One field of a genuine evaluate document set to a hostile value: NaN, ±Infinity or a 400-digit integer
    anywhere, or a wrong-typed value in a claim, a parameter or the problem, is exit 2 naming the field;
    any other value ends with 0, 1 or 2, never an internal error."""
    import json

    doc = json.loads(json.dumps(evaluate_document))
    paths = [p for p, _ in _paths(doc) if p]
    where = data.draw(st.sampled_from(paths))
    value = data.draw(st.sampled_from(NOT_NUMBERS + WRONG_TYPES + [None, -1.0, 0, 1e308, 1e-320, True, "inf", ""]))
    d = doc
    for k in where[:-1]:
        d = d[k]
    d[where[-1]] = value
    path = tmp_path_factory.mktemp("verify") / "doc.json"
    path.write_text(json.dumps(doc))
    code = _in_thread(["verify", path])
    err = capsys.readouterr().err
    assert code in (0, 1, 2) and "internal error" not in err, (where, value, code, err)
    read = where[0] == "params" or where[:2] in READ_PREFIXES or where in READ_PREFIXES or where[0] in READ_KEYS
    must_refuse = any(value is v for v in NOT_NUMBERS) or (read and any(value is v for v in WRONG_TYPES))
    if must_refuse:
        lines = err.strip().splitlines()
        assert code == 2 and len(lines) == 1, (where, value, code, err)


HOSTILE_OUTS = ["a" * 100_000, "/dev/full", "/dev/null", "/proc/x/y", "fifo", "input", "file/below", "x\n.json"]


@pytest.mark.slow
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(verb=st.sampled_from(["optimize", "export", "identify"]), out=st.sampled_from(HOSTILE_OUTS))
def test_a_hostile_output_path_is_refused_before_any_work(capsys, tmp_path_factory, verb, out):
    import os

    folder = tmp_path_factory.mktemp("out")
    plant = folder / "plant.json"
    plant.write_text('{"M": 1.0, "B": 0.598, "K": 374.0}')
    data = folder / "frf.csv"
    data.write_text("frequency_rad_s,q_mag_db,q_phase_deg\n1,2,3\n")
    (folder / "file").write_text("a file")
    os.mkfifo(folder / "fifo")
    targets = {"input": plant if verb != "identify" else folder, "fifo": folder / "fifo"}
    target = targets.get(out, folder / "file" / "below" if out == "file/below" else out)
    if out == "x\n.json":
        target = "/proc/x\n.json"  # unwritable, and its name must not split the error line
    argv = {
        "optimize": ["optimize", "--variant", "1", "--plant-file", plant, "--out", target],
        "export": ["export", "--variant", "4", "--param", "Km=1000.6", "--param", "m=0.0754", "--plant-file", plant],
        "identify": ["identify", data, "--out", target],
    }[verb]
    if verb == "export":
        argv += ["--out", target if out != "input" else folder]
        if out == "input":
            (folder / "controller.json").write_text('{"M": 1.0, "B": 0.598, "K": 374.0}')
            argv[argv.index(plant)] = folder / "controller.json"
    t0 = time.perf_counter()
    code = _in_thread(argv, folder / "fifo")
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and lines[0].startswith("espijax: error:"), (verb, out, code, err)
    assert time.perf_counter() - t0 < 10, (verb, out)
    assert plant.read_text() == '{"M": 1.0, "B": 0.598, "K": 374.0}'
