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
