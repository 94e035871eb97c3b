"""One convention per flag across the verbs (issue 34): help texts, --variant, --out, the sensors, --from.

Every check here parses flags or refuses input before any work: nothing is compiled.
"""

import argparse
import json
import re

import pytest

from espijax.cli import _options as opt
from espijax.cli import build_parser, main
from espijax.cli._from import apply_from
from espijax.testbed import TESTBED_SENSORS

VERBS = ("evaluate", "optimize", "sweep", "testbed", "reproduce", "verify", "identify", "export", "sensitivity")


def _subparsers() -> dict[str, argparse.ArgumentParser]:
    action = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    return dict(action.choices)


def _shown(default) -> list[str]:
    """The ways a default may be written in a help text (6.0 as 6, 3000.0 as 3000)."""
    if isinstance(default, float):
        return [f"{default:g}", repr(default)]
    return [str(default)]


def test_every_verb_is_there():
    assert set(_subparsers()) == set(VERBS)


@pytest.mark.parametrize("verb", VERBS)
def test_help_shows_every_default_and_an_example(verb):
    p = _subparsers()[verb]
    assert re.search(r"^examples?: .*espijax " + verb, p.epilog or "", re.M), f"{verb}: no example line"
    for a in p._actions:
        if isinstance(a, (argparse._HelpAction, argparse._StoreTrueAction)) or not a.option_strings or a.required:
            continue
        name = a.option_strings[0]
        says = a.help and ("default" in a.help or "required" in a.help)  # required: no default to show
        assert says, f"{verb} {name}: the help does not say its default"
        if a.default is not None:
            assert any(s in a.help for s in _shown(a.default)), f"{verb} {name}: default {a.default!r} not shown"


def test_top_level_help_explains_the_terms():
    text = build_parser().format_help()
    for term in ("ESπV", "w_N", "K_O", "H1", "thesis", "free", "zoh", "foh", "--out", "--from"):
        assert term in text, term


def test_variant_is_spelled_the_same_in_every_verb():
    helps = {
        v: next(a.help for a in p._actions if "--variant" in a.option_strings)
        for v, p in _subparsers().items()
        if any("--variant" in a.option_strings for a in p._actions)
    }
    assert set(helps) == {"evaluate", "optimize", "testbed", "export", "sensitivity"}
    for verb, text in helps.items():
        assert text.startswith("ESπ variant ") and opt.VARIANT_WORDS in text, verb
    assert "0, 1, 2, 3 or 4" in helps["evaluate"] and "1, 2, 3, 4 or all" in helps["optimize"]
    assert "1, 2, 3 or 4" in helps["sensitivity"] and "0," not in helps["sensitivity"]


def _refused(capsys, argv, *words):
    code = main([str(a) for a in argv])
    lines = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and lines[0].startswith("espijax: error:"), (argv, code, lines)
    for w in words:
        assert w in lines[0], (w, lines[0])


def test_esp0_is_refused_by_optimize_with_its_reason_and_all_only_where_several_make_sense(capsys):
    _refused(capsys, ["optimize", "--variant", "0"], "--variant 0", "improper", "infinite")
    _refused(capsys, ["sensitivity", "--variant", "0"], "--variant 0")
    _refused(capsys, ["evaluate", "--variant", "all"], "--variant", "choose 0, 1, 2, 3 or 4")
    _refused(capsys, ["export", "--variant", "all"], "--variant", "choose 0, 1, 2, 3 or 4")


def test_out_is_a_folder_in_every_verb(capsys, tmp_path):
    outs = {v: a for v, p in _subparsers().items() for a in p._actions if "--out" in a.option_strings}
    assert set(outs) == set(VERBS) - {"verify", "sensitivity"}
    for verb, a in outs.items():
        assert a.help.startswith(opt.OUT_HELP) and a.metavar == "DIR", verb
    # the old spelling of a file is refused, not made a folder named result.json
    _refused(capsys, ["optimize", "--variant", "2", "--out", tmp_path / "r.json"], "--out", "folder", "r.json")
    _refused(capsys, ["evaluate", "--variant", "2", "--out", tmp_path / "r.JSON"], "--out", "folder")
    assert list(tmp_path.iterdir()) == []


def _args(*argv):
    return build_parser().parse_args([str(a) for a in argv])


def test_the_same_sensor_flags_give_the_same_loop_in_every_verb():
    """evaluate/optimize --noise-model miso, testbed and export: one default (the testbed's), one meaning."""
    point = ("--variant", "2")
    made = {
        "evaluate": opt.noise_model_sensors(_args("evaluate", *point, "--noise-model", "miso")),
        "optimize": opt.noise_model_sensors(_args("optimize", *point, "--noise-model", "miso")),
        "testbed": opt.sensor_options(_args("testbed", *point, "--signal", "noise"), sampled=True),
        "export": opt.sensor_options(_args("export", *point), sampled=True),
    }
    assert all(s == TESTBED_SENSORS for s in made.values()), made
    assert TESTBED_SENSORS.velocity_corner == TESTBED_SENSORS.derivative_corner == 500.0
    flags = ("--velocity-corner", "300", "--derivative-corner", "200", "--observer-gain", "80")
    given = {
        opt.noise_model_sensors(_args("evaluate", *point, "--noise-model", "miso", *flags)),
        opt.sensor_options(_args("testbed", *point, "--signal", "noise", *flags), sampled=True),
        opt.sensor_options(_args("export", *point, *flags), sampled=True),
    }
    assert given == {TESTBED_SENSORS._replace(velocity_corner=300.0, derivative_corner=200.0, observer_gain=80.0)}
    ideal = opt.noise_model_sensors(_args("evaluate", *point, "--noise-model", "miso", "--velocity-corner", "ideal"))
    assert ideal.velocity_corner is None and ideal.derivative_corner == 500.0
    with pytest.raises(opt.InputError, match="--velocity-corner ideal: the sampled controller needs a filter"):
        opt.sensor_options(_args("export", *point, "--velocity-corner", "ideal"), sampled=True)


# an optimize result as the CLI writes it, with the digits of floats that a decimal print would lose
X, MM = 0.1 + 0.2, 2.7193532303315426 / 7
PLANT = {"M": 1.0000028800000001, "B": 0.597997126, "K": 373.999314, "dK": 0.8000109, "dtheta": 0.2999888, "dq": 0.05}


def _result(tmp_path, **problem):
    echo = {
        "plant": PLANT,
        "reference": {"Kv": 200.0, "zeta": 0.7},
        "weight": {"KN": 150.0, "wc": 100.0},
        "band_db": 6.0,
        "param_set": "thesis",
        "noise_model": "siso",
        "sensors": None,
        "plant_set_size": None,
    } | problem
    point = {"params": {"X": X, "m/M": MM, "Kq": 1.0, "Km": 2.0, "Dq": 3.0, "Deta": 4.0, "m": 5.0}, "certified": True}
    doc = {
        "schema_version": 2,
        "verb": "optimize",
        "problem": echo,
        "variants": [{"variant": 2} | point, {"variant": 4, "certified": False}],
    }
    (tmp_path / "result.json").write_text(json.dumps(doc))
    return tmp_path


def test_from_takes_the_point_and_the_problem_bit_for_bit(tmp_path):
    folder = _result(tmp_path)
    for verb in ("evaluate", "testbed", "export"):
        extra = ("--signal", "noise") if verb == "testbed" else ()
        args = _args(verb, "--from", folder, "--variant", "2", *extra)
        apply_from(args, sampled=verb != "evaluate")
        assert args.variant == "2" and args.params == "thesis"
        assert [float(t.split("=")[1]) for t in args.param] == [X, MM]  # the same floats, not 17 digits retyped
        plant, ref, weight, band = opt.physics(args)
        assert plant._asdict() == PLANT and (ref.Kv, ref.zeta, weight.KN, weight.wc, band) == (200, 0.7, 150, 100, 6)


def test_from_a_free_set_result_takes_the_elements_its_variant_uses(tmp_path):
    folder = _result(tmp_path, param_set="free")
    doc = json.loads((folder / "result.json").read_text())
    doc["variants"][0] = {
        "variant": 1,
        "certified": True,
        "params": {"Kq": X, "Km": MM, "Dq": 3.0, "Deta": 4.0, "m": None},
    }
    (folder / "result.json").write_text(json.dumps(doc))
    args = _args("export", "--from", folder, "--variant", "1")
    apply_from(args, sampled=True)
    assert args.params == "free" and args.param == [f"Kq={X!r}", f"Km={MM!r}", "Dq=3.0", "Deta=4.0"]
    assert opt.one_controller(args).controller.Kq == X


def test_from_a_miso_result_takes_its_sensors(tmp_path):
    sensors = {"observer_gain": 80.0, "derivative_corner": None, "velocity_corner": 250.0}
    folder = _result(tmp_path, noise_model="miso", sensors=sensors)
    args = _args("export", "--from", folder, "--variant", "2")
    apply_from(args, sampled=True)
    # the null τ̇_ext corner is not read by ESπ2's law: the default stands in for it
    assert opt.sensor_options(args, sampled=True) == TESTBED_SENSORS._replace(observer_gain=80.0, velocity_corner=250.0)
    args = _args("evaluate", "--from", folder, "--variant", "2")
    apply_from(args)
    assert args.noise_model == "miso" and opt.noise_model_sensors(args).velocity_corner == 250.0
    ideal = _result(tmp_path, noise_model="miso", sensors=sensors | {"velocity_corner": None})
    with pytest.raises(opt.InputError, match="cannot be sampled"):
        apply_from(_args("testbed", "--from", ideal, "--variant", "2", "--signal", "noise"), sampled=True)


@pytest.mark.parametrize(
    ("flags", "words"),
    [
        (("--variant", "2", "--param", "X=3"), ("--param", "conflicts with --from")),
        (("--variant", "2", "--plant", "M=2"), ("--plant", "conflicts with --from")),
        (("--variant", "2", "--band", "6"), ("--band", "conflicts with --from")),
        (("--variant", "2", "--params", "free"), ("--params", "conflicts with --from")),
        (
            (
                "--variant",
                "3",
            ),
            ("--variant 3", "ESπ2, ESπ4 only"),
        ),
        ((), ("holds ESπ2, ESπ4", "give --variant")),
        (("--variant", "4"), ("ESπ4 has no certified optimum",)),
    ],
)
def test_a_flag_beside_from_that_conflicts_is_refused(capsys, tmp_path, flags, words):
    folder = _result(tmp_path)
    for verb in ("evaluate", "export"):
        _refused(capsys, [verb, "--from", folder, *flags], *words)
    _refused(capsys, ["testbed", "--from", folder, "--signal", "noise", *flags], *words)


def test_from_a_plant_file_gives_the_plant_only(capsys, tmp_path):
    plant = tmp_path / "plant.json"
    plant.write_text(json.dumps(PLANT | {"M_stderr": 1e-6}))
    args = _args("evaluate", "--from", tmp_path, "--variant", "2")
    apply_from(args)
    assert opt.physics(args)[0]._asdict() == PLANT and args.param is None
    _refused(
        capsys, ["evaluate", "--from", plant, "--variant", "2", "--plant-file", plant], "--plant-file", "conflicts"
    )
    _refused(capsys, ["export", "--from", tmp_path / "none"], "--from", "none")
    (tmp_path / "sweep.json").write_text('{"verb": "sweep"}')
    _refused(capsys, ["export", "--from", tmp_path / "sweep.json"], "--from", "not an optimize or evaluate result")


def test_verify_takes_from_or_a_file_once(capsys, tmp_path):
    _refused(capsys, ["verify"], "FILE or --from")
    _refused(capsys, ["verify", tmp_path / "a.json", "--from", tmp_path / "b.json"], "FILE or --from")
    _refused(capsys, ["verify", "--from", tmp_path], "--from", "result.json")
