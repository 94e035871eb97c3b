"""Sweeps: config validation, sharding over devices, SIGKILL and resume."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import jax
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import espijax as ej
from espijax import ConfigError, make_problems, parse_config, read_records, run_batch, run_sweep

# the shapes of the test suite's optimize() (4 variants × 8 starts): no new compilation
CONFIG = """\
seed = 3
variants = [1, 2, 3, 4]
starts = 16
batch_starts = 8
"""


def _config(text=CONFIG):
    import tomllib

    return parse_config(tomllib.loads(text))


@pytest.mark.parametrize(
    "text,key",
    [
        ("starts = 16", "variants"),
        ("variants = [1]", "starts"),
        ("variants = [0]\nstarts = 8", "variants[0]"),
        ("variants = [1, 1]\nstarts = 8", "variants"),
        ("variants = [1]\nstarts = 10\nbatch_starts = 4", "batch_starts"),
        ("variants = [1]\nstarts = -8", "starts"),
        ("variants = [1]\nstarts = 8\nband = nan", "band"),
        ("variants = [1]\nstarts = 8\nparam_set = 'fre'", "param_set"),
        ("variants = [1]\nstarts = 8\nplant = {K = 0.0}", "plant.K"),
        ("variants = [1]\nstarts = 8\nplant = {k = 1.0}", "plant.k"),
        ("variants = [1]\nstarts = 8\nbox = {X = [5.0, 1.0]}", "box.X"),
        ("variants = [1]\nstarts = 8\nbox = {Kq = [5.0, 10.0]}", "box.Kq"),
        ("variants = [1]\nstarts = 8\noptimizer = {steps = 1.5}", "optimizer.steps"),
        ("variants = [1]\nstarts = 8\noptimizer = {name = 'sgd'}", "optimizer.name"),
        ("variants = [1]\nstarts = 8\nplants = {grid = {K = {min = 1.0, max = 2.0}}}", "plants.grid.K.count"),
        ("variants = [1]\nstarts = 8\nseeds = 1", "config.seeds"),
    ],
)
def test_malformed_config_is_refused_naming_the_key(text, key):
    with pytest.raises(ConfigError) as e:
        _config(text)
    assert str(e.value).split(":")[0] == key, str(e.value)


_values = st.one_of(
    st.integers(-(10**6), 10**6),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=4),
    st.booleans(),
    st.lists(st.integers(-2, 6), max_size=4),
    st.dictionaries(st.sampled_from(["M", "B", "K", "min", "max", "count", "x"]), st.floats(-10, 1e3), max_size=3),
)
_keys = st.sampled_from(
    ["seed", "variants", "starts", "batch_starts", "param_set", "band", "plant", "box", "optimizer", "plants", "zz"]
)


@settings(max_examples=300, deadline=None)
@given(st.dictionaries(_keys, _values, max_size=6))
def test_random_configs_parse_or_fail_with_a_config_error(data):
    try:
        cfg = parse_config(data)
    except ConfigError as e:
        assert str(e) and "\n" not in str(e)
        return
    assert cfg.starts % cfg.batch_starts == 0 and set(cfg.variants) <= {1, 2, 3, 4}


@pytest.mark.slow
def test_sharded_batch_equals_the_single_device_batch():
    assert len(jax.devices()) == 4  # conftest forces four CPU devices
    cfg = _config()
    problems = make_problems(list(cfg.variants))
    z0 = np.asarray(ej.sample_starts(jax.random.PRNGKey(11), list(cfg.variants), 8, False))
    single = run_batch(problems, z0, cfg.optimizer, devices=jax.devices()[:1])
    sharded = run_batch(problems, z0, cfg.optimizer, devices=jax.devices())
    # a device vectorises 2 starts, not 8, so sums may round differently; 120 adam steps amplify
    # those ulps to ~3e-10 relative in the end points (measured); every discrete outcome is the same
    np.testing.assert_allclose(sharded.least_z, single.least_z, rtol=1e-8, atol=1e-10)
    for field in ("valid", "feasible_starts"):
        np.testing.assert_array_equal(getattr(sharded, field), getattr(single, field))
    np.testing.assert_array_equal(sharded.cert.certified, single.cert.certified)
    ok = single.cert.certified & single.valid
    # the polish stops on a step-length tolerance, so those differences reach ~5e-8 in J at a
    # secondary cluster point (measured); the best point of each variant agrees to 1e-9
    np.testing.assert_allclose(sharded.cert.hinf[ok], single.cert.hinf[ok], rtol=1e-6)
    best = lambda c: np.where(ok, c.cert.hinf, np.inf).min(axis=1)  # noqa: E731
    np.testing.assert_allclose(best(sharded), best(single), rtol=1e-9)


def _results(path):
    payload = json.loads((path / "results.json").read_text())
    for r in payload["results"]:
        r.pop("seconds")
    return payload


ONE_DEVICE = jax.devices()[:1]  # the in-process sweeps share the suite's single-device compilations


@pytest.fixture(scope="module")
def whole(tmp_path_factory):
    """An uninterrupted sweep of CONFIG."""
    out = tmp_path_factory.mktemp("whole")
    return out, run_sweep(_config(), out, ONE_DEVICE)


@pytest.mark.slow
def test_verify_reproves_a_sweeps_results_file_from_its_manifest(whole, capsys):
    from espijax.cli import main

    out, outcome = whole
    assert main(["verify", str(out / "results.json"), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    # every variant's optimum and distinct optima, re-proven from the file and its manifest alone
    assert doc["points"] >= len(outcome.results) and doc["proven"] == doc["claims"]


@pytest.mark.slow
def test_a_sweep_resumes_after_a_partial_record(whole, tmp_path):
    out, outcome = whole
    assert outcome.batches_run == 2 and outcome.batches_resumed == 0
    assert all(r.best is not None and r.local_check.verified for r in outcome.results)
    # a folder as a kill during the second record's write leaves it
    first = (out / "records.jsonl").read_bytes().split(b"\n")[0] + b"\n"
    (tmp_path / "records.jsonl").write_bytes(first + b'{"batch": 1, "candidates": {"z": [[0.1')
    (tmp_path / "manifest.json").write_bytes((out / "manifest.json").read_bytes())
    again = run_sweep(_config(), tmp_path, ONE_DEVICE)
    assert again.batches_resumed == 1 and again.batches_run == 1
    assert _results(tmp_path) == _results(out)
    assert (tmp_path / "records.jsonl").read_bytes() == (out / "records.jsonl").read_bytes()


@pytest.mark.slow
def test_a_killed_sweep_resumes_and_ends_identical(whole, tmp_path):
    cfg = _config()
    config_file = tmp_path / "sweep.toml"
    config_file.write_text(CONFIG)
    whole, _ = whole
    killed = tmp_path / "killed"
    proc = subprocess.Popen(
        [sys.executable, "-m", "espijax", "sweep", str(config_file), "--out", str(killed), "--devices", "1"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    records = killed / "records.jsonl"
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and proc.poll() is None:
        if records.exists() and records.read_bytes().count(b"\n") >= 1:
            break
        time.sleep(0.05)
    assert proc.poll() is None, proc.stderr.read().decode()  # still busy with the second batch
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert not (killed / "results.json").exists()
    on_disk, _ = read_records(records)
    assert len(on_disk) == 1
    with open(records, "ab") as fh:  # as if killed while writing the next record
        fh.write(b'{"batch": 1, "candidates": {"z": [[0.1')
    resumed = run_sweep(cfg, killed, ONE_DEVICE)
    assert resumed.batches_resumed == 1 and resumed.batches_run == 1  # lost: only the batch in flight
    assert _results(killed) == _results(whole)
    assert records.read_bytes() == (whole / "records.jsonl").read_bytes()
    # and a complete folder is not recomputed
    assert run_sweep(cfg, killed, ONE_DEVICE).batches_run == 0


def _minimal_record(batch: int) -> str:
    """One complete record line (one variant, one point) as `run_sweep` writes it."""
    cert = {
        "hinf": [[1.0]],
        "peak_frequency": [["inf"]],
        "margin_db": [[-1.0]],
        "stable": [[True]],
        "certified": [[True]],
    }
    least = {k: v[0] for k, v in cert.items()}
    candidates = {"z": [[[0.0, 0.0]]], "cert": cert, "valid": [[True]], "feasible_starts": [1], "least_z": [[0.0, 0.0]]}
    return json.dumps({"batch": batch, "candidates": candidates | {"least_cert": least}}) + "\n"


def test_a_folder_of_another_config_is_refused_where_records_stand_behind_it(tmp_path):
    run_sweep_dir = tmp_path / "s"
    run_sweep_dir.mkdir()
    (run_sweep_dir / "manifest.json").write_text(json.dumps({"config_hash": "0" * 64}))
    (run_sweep_dir / "records.jsonl").write_text(_minimal_record(0))
    assert len(read_records(run_sweep_dir / "records.jsonl")[0]) == 1  # the record is complete
    with pytest.raises(ConfigError, match="holds a sweep of another config"):
        run_sweep(_config(), run_sweep_dir)


def test_a_failed_sweep_does_not_poison_its_folder(tmp_path):
    # a sweep that stopped before its first record left a manifest and nothing else: the
    # corrected config takes the folder over (tested on the folder check itself: no sweep runs)
    from espijax._sweep import _open_folder

    folder = tmp_path / "s"
    folder.mkdir()
    (folder / "manifest.json").write_text(json.dumps({"config_hash": "0" * 64}))
    cfg = _config()
    assert _open_folder(cfg, folder, cfg.digest(), writer=True) == {}
    assert json.loads((folder / "manifest.json").read_text())["config_hash"] == cfg.digest()


@pytest.mark.parametrize(
    "args,key",
    [
        (["sweep", "{dir}/missing.toml", "--out", "{dir}/o"], "missing.toml"),
        (["sweep", "{dir}/bad.toml", "--out", "{dir}/o"], "not valid TOML"),
        (["sweep", "{dir}/keys.toml", "--out", "{dir}/o"], "optimizer.steps"),
        (["optimize", "--variant", "2", "--plant-range", "K=350:abc"], "--plant-range K"),
        (["optimize", "--variant", "2", "--plant-range", "Q=1:2"], "--plant-range"),
        (["optimize", "--variant", "2", "--plant-set", "{dir}/keys.toml"], "keys.toml.batch_starts"),
    ],
)
def test_bad_sweep_and_plant_set_input_gets_one_line_and_exit_2(tmp_path, capsys, args, key):
    from espijax.cli import main

    (tmp_path / "bad.toml").write_text("variants = [1,\n")
    (tmp_path / "keys.toml").write_text(CONFIG + "optimizer = {steps = -3}\n")
    code = main([a.format(dir=tmp_path) for a in args])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("espijax: error: ") and err.count("\n") == 1 and key in err, err


@pytest.mark.slow
def test_a_two_process_sweep_equals_the_single_device_sweep(whole, tmp_path):
    # jax.distributed on localhost: two processes with two CPU devices each (gloo collectives);
    # the surrogate stage is sharded over all four, the exact stages run in each process
    import socket

    with socket.socket() as sock:
        sock.bind(("localhost", 0))
        port = sock.getsockname()[1]
    config_file = tmp_path / "sweep.toml"
    config_file.write_text(CONFIG)
    env = dict(os.environ)
    env["XLA_FLAGS"] = env["XLA_FLAGS"].replace("device_count=4", "device_count=2")
    cmd = [sys.executable, "-m", "espijax", "sweep", str(config_file), "--out", str(tmp_path / "multi"), "--json"]
    cmd += ["--coordinator", f"localhost:{port}", "--num-processes", "2", "--process-id"]
    procs = [subprocess.Popen([*cmd, str(i)], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE) for i in (0, 1)]
    outs = [p.communicate(timeout=600) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], outs[0][1].decode()[-2000:]
    payloads = [json.loads(o[0]) for o in outs]  # stdout is the JSON alone (gloo's logs go to stderr)
    assert [p["devices"] for p in payloads] == [4, 4]
    single = json.loads((whole[0] / "results.json").read_text())["results"]
    multi = json.loads((tmp_path / "multi" / "results.json").read_text())["results"]
    for m, s in zip(multi, single, strict=True):
        # sharding changes which starts a device vectorises together: ulps (measured 2e-16 in J)
        assert m["feasible_starts"] == s["feasible_starts"] and len(m["distinct_optima"]) == len(s["distinct_optima"])
        assert m["hinf"] == pytest.approx(s["hinf"], rel=1e-9)
        for k, v in s["params"].items():
            assert (m["params"][k] is None) if v is None else m["params"][k] == pytest.approx(v, rel=1e-8)


@pytest.mark.slow
def test_an_infeasible_sweep_says_so_in_one_line_with_exit_1(tmp_path, capsys):
    from espijax.cli import main

    config = tmp_path / "tight.toml"
    config.write_text("variants = [1]\nstarts = 8\nbatch_starts = 8\nband = 0.001\n")  # no ESπ1 meets ±0.001 dB
    code = main(["sweep", str(config), "--out", str(tmp_path / "o"), "--progress", "never"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 1 and len(err) == 1 and err[0].startswith("espijax: ") and "ESπ1" in err[0], err
