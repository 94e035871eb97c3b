"""Every reader refuses a hostile or mistaken file in one `espijax: error:` line naming it, within
seconds and before any compiled work (issue 31): a FIFO, /dev/zero, a folder, a file past the
stated size, nesting past the stated depth, a CSV field past csv's limit, a 400-digit integer,
a repeated JSON key; a UTF-8 byte-order mark (Excel's "CSV UTF-8") is read.

Each CLI run is in a thread joined with a timeout: a hang (a FIFO read blocks until a writer
comes) fails the test instead of blocking the suite, and the FIFO is then opened for writing so
the thread ends."""

from __future__ import annotations

import json
import os
import threading

import pytest

from espijax import InputError
from espijax._read import MAX_DEPTH, MAX_DOCUMENT_BYTES, MAX_TABLE_BYTES, read_csv_rows, read_json

TIMEOUT = 30  # s; a refusal takes well under one


def run(capsys, argv, fifo=None):
    """``main(argv)`` in a thread, failing after `TIMEOUT`; (exit code, stderr lines)."""
    from espijax.cli import main

    box = {}
    t = threading.Thread(target=lambda: box.setdefault("code", main([str(a) for a in argv])), daemon=True)
    t.start()
    t.join(TIMEOUT)
    if t.is_alive() and fifo is not None:
        os.close(os.open(fifo, os.O_WRONLY | os.O_NONBLOCK))  # release the blocked reader
        t.join(5)
    assert "code" in box, f"{argv} still running after {TIMEOUT} s"
    err = capsys.readouterr().err
    return box["code"], err.strip().splitlines()


def refused(capsys, argv, name, *words, fifo=None):
    code, lines = run(capsys, argv, fifo)
    assert code == 2 and len(lines) == 1, (argv, code, lines)
    assert lines[0].startswith("espijax: error:") and str(name) in lines[0], lines[0]
    for w in words:
        assert w in lines[0], (w, lines[0])
    return lines[0]


def _sweep_argv(path, tmp_path):
    return ["sweep", path, "--out", tmp_path / "out"]


#: verb -> argv reading the file given
READERS = {
    "identify": lambda path, tmp: ["identify", path],
    "plant-file": lambda path, tmp: ["evaluate", "--variant", "1", "--plant-file", path],
    "verify": lambda path, tmp: ["verify", path],
    "sweep": _sweep_argv,
    "plant-set": lambda path, tmp: ["optimize", "--variant", "1", "--plant-set", path],
}


@pytest.mark.parametrize("verb", sorted(READERS))
def test_a_fifo_is_refused_not_read(verb, tmp_path, capsys):
    fifo = tmp_path / "pipe.json"
    os.mkfifo(fifo)
    refused(capsys, READERS[verb](fifo, tmp_path), fifo, "FIFO", "not a regular file", fifo=fifo)
    assert not (tmp_path / "out").exists()  # the sweep made no folder


@pytest.mark.parametrize("verb", ["identify", "plant-file", "verify", "sweep"])
def test_dev_zero_and_a_folder_are_refused(verb, tmp_path, capsys):
    refused(capsys, READERS[verb]("/dev/zero", tmp_path), "/dev/zero", "character device")
    refused(capsys, READERS[verb](tmp_path, tmp_path), tmp_path, "a folder")


@pytest.mark.parametrize(
    ("verb", "limit", "name"), [("verify", "64 MiB", "big.json"), ("identify", "256 MiB", "big.csv")]
)
def test_a_file_past_the_size_limit_is_refused_with_the_limit_named(verb, limit, name, tmp_path, capsys):
    path = tmp_path / name
    with open(path, "wb") as fh:  # sparse: no disk used
        fh.truncate((MAX_DOCUMENT_BYTES if name.endswith("json") else MAX_TABLE_BYTES) + 1)
    refused(capsys, READERS[verb](path, tmp_path), path, f"past the limit of {limit}")


@pytest.mark.parametrize(
    ("verb", "text"),
    [
        ("verify", "[" * 100_000 + "]" * 100_000),
        ("verify", '{"a":' * 100_000 + "1" + "}" * 100_000),
        ("verify", "[" * (MAX_DEPTH + 1) + "]" * (MAX_DEPTH + 1)),  # parses, but past the stated depth
        ("plant-file", '{"M": ' + "[" * 500 + "]" * 500 + "}"),
        ("sweep", "a = " + "{b = " * 100_000 + "1" + "}" * 100_000),
        ("sweep", "a = " + "[" * 100_000 + "]" * 100_000),
    ],
    ids=["json arrays", "json objects", "json depth 65", "plant file", "toml inline tables", "toml arrays"],
)
def test_nesting_past_the_stated_depth_is_refused(verb, text, tmp_path, capsys):
    path = tmp_path / ("c.toml" if verb == "sweep" else "d.json")
    path.write_text(text)
    refused(capsys, READERS[verb](path, tmp_path), path, f"nested deeper than {MAX_DEPTH} levels")


def test_a_csv_field_past_csvs_limit_is_refused_naming_its_line(tmp_path, capsys):
    path = tmp_path / "frf.csv"
    path.write_text("frequency_rad_s,q_mag_db,q_phase_deg\n1,2,3\n" + '"' + "9" * 200_000 + '",2,3\n')
    refused(capsys, ["identify", path], path, "line 3", "field larger than field limit")


@pytest.mark.parametrize(
    ("verb", "text", "key"),
    [
        ("plant-file", '{"M": 1' + "0" * 400 + ', "B": 0.598, "K": 374.0}', "M"),
        ("sweep", "variants = [1]\nstarts = 8\nband = 1" + "0" * 400, "band"),
        ("sweep", "variants = [1]\nstarts = 8\nseed = 1" + "0" * 400, "seed"),
    ],
    ids=["plant file M", "sweep band", "sweep seed"],
)
def test_a_400_digit_integer_is_refused_naming_its_key(verb, text, key, tmp_path, capsys):
    path = tmp_path / ("c.toml" if verb == "sweep" else "d.json")
    path.write_text(text)
    refused(capsys, READERS[verb](path, tmp_path), path, key)


def test_a_repeated_key_in_a_plant_file_is_refused(tmp_path, capsys):
    path = tmp_path / "plant.json"
    path.write_text('{"M": 1.0, "M": 2.0, "B": 0.598, "K": 374.0}')
    refused(capsys, READERS["plant-file"](path, tmp_path), path, "'M' appears twice")


def test_a_newline_in_a_file_name_keeps_the_error_on_one_line(tmp_path, capsys):
    refused(capsys, ["verify", tmp_path / "a\nb.json"], "a\\nb.json", "no such file")


def test_a_byte_order_mark_is_read_and_other_readers_refuse_each_case(tmp_path):
    path = tmp_path / "frf.csv"
    path.write_bytes("\ufefffrequency_rad_s,q_mag_db\r\n1,2\r\n\r\n3,4\r\n".encode())
    assert read_csv_rows(path) == [(1, ["frequency_rad_s", "q_mag_db"]), (2, ["1", "2"]), (4, ["3", "4"])]
    from espijax import read_frf_csv

    with pytest.raises(InputError, match="q_phase_deg"):  # the header is read: the next check is reached
        read_frf_csv(str(path))
    doc = tmp_path / "d.json"
    doc.write_text(json.dumps({"a": [1, {"b": 2}]}))
    assert read_json(doc) == {"a": [1, {"b": 2}]}
    doc.write_text('{"a": 1, "b": {"a": 1, "a": 2}}')
    with pytest.raises(InputError, match="'a' appears twice"):
        read_json(doc)


def _record_line(batch: int = 0, clusters: int = 2) -> str:
    """One complete record of `records.jsonl` (the sweep's own encoder) for one variant."""
    import numpy as np

    from espijax._json import dumps
    from espijax._sweep import _encode
    from espijax.tuning import Candidates, Certificate

    def cert(shape):
        return Certificate(*(np.ones(shape) for _ in range(3)), np.ones(shape, bool), np.ones(shape, bool))

    cand = Candidates(
        z=np.zeros((1, clusters, 2)),
        cert=cert((1, clusters)),
        valid=np.ones((1, clusters), bool),
        feasible_starts=np.ones(1, np.int64),
        least_z=np.zeros((1, 2)),
        least_cert=cert((1,)),
    )
    return dumps({"batch": batch, "candidates": _encode(cand)}) + "\n"


@pytest.mark.parametrize("manifest", ["[]", '{"config_hash": 12345}', '{"config_hash": ["a"]}', "{"])
def test_a_resume_over_a_manifest_that_is_not_one_is_refused(manifest, tmp_path, capsys):
    config = tmp_path / "c.toml"
    config.write_text("variants = [1]\nstarts = 8\n")
    out = tmp_path / "out"
    out.mkdir()
    (out / "manifest.json").write_text(manifest)
    (out / "records.jsonl").write_text(_record_line())
    refused(capsys, ["sweep", config, "--out", out], "manifest.json")


def test_a_record_of_the_wrong_shape_is_not_complete(tmp_path):
    from pathlib import Path

    from espijax._sweep import read_records

    good = _record_line()
    path = Path(tmp_path / "records.jsonl")
    path.write_text(good)
    records, size = read_records(path)
    assert list(records) == [0] and size == len(good)  # the sweep's own record is read back
    doc = json.loads(good)
    for change in (
        lambda d: d["candidates"].__setitem__("valid", [[True]]),  # (1, 1) against z's (1, 2)
        lambda d: d["candidates"].__setitem__("z", [1.0, 2.0]),
        lambda d: d["candidates"]["cert"].__setitem__("hinf", "x"),
        lambda d: d.__setitem__("batch", 1e400),
        lambda d: d.__setitem__("candidates", []),
    ):
        bad = json.loads(json.dumps(doc))
        change(bad)
        path.write_text(good + json.dumps(bad) + "\n")
        records, size = read_records(path)
        assert list(records) == [0] and size == len(good)  # the bad line and what follows are dropped


def test_verify_refuses_a_sweeps_results_beside_another_sweeps_manifest(tmp_path, capsys):
    (tmp_path / "manifest.json").write_text(json.dumps({"config_hash": "a" * 64, "config": {}}))
    (tmp_path / "results.json").write_text(json.dumps({"config_hash": "b" * 64, "results": []}))
    refused(capsys, ["verify", tmp_path / "results.json"], "another sweep")


def test_a_glitch_in_the_last_time_stamp_is_blamed_on_its_own_row(tmp_path, capsys):
    rows = [f"{k / 1000!r},0,0,0" for k in range(99)] + ["0.0995,0,0,0"]  # the 100th sample half a step early
    path = tmp_path / "series.csv"
    path.write_text("time_s,u,q,theta\n" + "\n".join(rows) + "\n")
    refused(capsys, ["identify", path], "row 101", "time_s")
