"""Output handling (issue 31): nothing is created before the input is accepted, no output may be an
input of the same command, every result file is written to a temporary name and renamed, and a
failed write is exit 2 naming the path with the earlier file intact."""

from __future__ import annotations

import os
import stat
import subprocess
import sys

import pytest

from espijax.cli import main

POINT = ["--variant", "4", "--param", "Km=1000.6", "--param", "m=0.0754"]


def refused(capsys, argv, *words):
    code = main([str(a) for a in argv])
    lines = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and lines[0].startswith("espijax: error:"), (argv, code, lines)
    for w in words:
        assert w in lines[0], (w, lines[0])
    return lines[0]


def test_export_makes_no_folder_for_input_it_refuses(tmp_path, capsys):
    out = tmp_path / "new" / "export"
    # refused inside the export (the sampled loop at this rate), after the folder was tried
    refused(capsys, ["export", *POINT, "--rate", "1e300", "--out", out], "--rate")
    assert not (tmp_path / "new").exists()


def test_identify_makes_no_folder_for_input_it_refuses(tmp_path, capsys):
    data = tmp_path / "frf.csv"
    data.write_text("frequency_rad_s,q_mag_db,q_phase_deg\n1,x,3\n")
    refused(capsys, ["identify", data, "--out", tmp_path / "id"], "row 2")
    assert not (tmp_path / "id").exists()


def test_an_input_is_never_an_output(tmp_path, capsys):
    plant = tmp_path / "result.json"  # optimize --out DIR writes DIR/result.json
    text = '{"M": 1.0, "B": 0.598, "K": 374.0}'
    plant.write_text(text)
    refused(capsys, ["optimize", "--variant", "1", "--plant-file", plant, "--out", tmp_path], "is an input")
    assert plant.read_text() == text
    # a time series named frf.csv in identify's --out would be replaced by its own estimate
    series = tmp_path / "frf.csv"
    series.write_text("time_s,u,q,theta\n0,0,0,0\n")
    refused(capsys, ["identify", series, "--out", tmp_path], "is an input")
    assert series.read_text() == "time_s,u,q,theta\n0,0,0,0\n"
    (tmp_path / "controller.json").write_text(text)  # a plant file named as the export's output
    refused(capsys, ["export", *POINT, "--plant-file", tmp_path / "controller.json", "--out", tmp_path], "is an input")
    assert (tmp_path / "controller.json").read_text() == text


@pytest.mark.parametrize("verb", ["optimize", "export", "identify", "sweep"])
def test_a_100000_character_out_is_refused_in_one_line(verb, tmp_path, capsys):
    long = "a" * 100_000
    argv = {
        "optimize": ["optimize", "--variant", "1", "--out", long],
        "export": ["export", *POINT, "--out", long],
        "identify": ["identify", tmp_path / "x.csv", "--out", long],
        "sweep": ["sweep", tmp_path / "c.toml", "--out", long],
    }[verb]
    (tmp_path / "x.csv").write_text("frequency_rad_s,q_mag_db,q_phase_deg\n1,2,3\n")
    (tmp_path / "c.toml").write_text("variants = [1]\nstarts = 8\n")
    refused(capsys, argv, "--out", "longer than the limit of 4096")


def test_a_device_is_not_an_output_file(capsys, tmp_path):
    refused(capsys, ["optimize", "--variant", "1", "--out", "/dev/full"], "/dev/full", "not a folder")
    assert stat.S_ISCHR(os.stat("/dev/full").st_mode)  # never replaced by a renamed temporary file
    os.mkfifo(tmp_path / "result.json")  # the file optimize --out DIR writes, not a regular file
    refused(capsys, ["optimize", "--variant", "1", "--out", tmp_path], "result.json", "not a regular file")
    assert stat.S_ISFIFO(os.stat(tmp_path / "result.json").st_mode)


def test_write_atomic_keeps_the_earlier_file_when_a_write_fails(tmp_path, monkeypatch):
    from espijax._artefact import write_atomic

    path = tmp_path / "result.json"
    write_atomic(path, "earlier")

    def fail(fd):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "fsync", fail)
    with pytest.raises(OSError, match="No space"):
        write_atomic(path, "later")
    assert path.read_text() == "earlier" and os.listdir(tmp_path) == ["result.json"]  # no temporary left


#: a process whose files may hold at most 1000 bytes (controller.json is about 2 kB; Python ignores
#: SIGXFSZ, so the write fails with EFBIG), its caches off (their writes would fail too)
SMALL_FILES = (
    "import resource, sys; resource.setrlimit(resource.RLIMIT_FSIZE, (1000, 1000)); "
    "from espijax.cli import main; sys.exit(main(sys.argv[1:]))"
)


def test_a_write_past_a_file_size_quota_is_exit_2_naming_the_path_and_keeps_the_earlier_file(tmp_path):
    out = tmp_path / "export"
    out.mkdir()
    (out / "controller.json").write_text("earlier")
    r = subprocess.run(
        [sys.executable, "-c", SMALL_FILES, "export", *POINT, "--out", str(out)],
        capture_output=True,
        text=True,
        env=os.environ | {"ESPIJAX_CACHE": "/proc/no-cache"},
        timeout=300,
    )
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1, (r.returncode, r.stderr)
    assert f"{out / 'controller.json'}: cannot write it" in lines[0], lines[0]
    assert (out / "controller.json").read_text() == "earlier" and os.listdir(out) == ["controller.json"]
