"""The suite on both cores: a second pytest process runs a fixed set of test files, this one the rest.

The suite is dominated by XLA compilation, which runs on one core per process. `start` (called once
the session is collected) hands the collected tests of `SECOND_CORE_FILES` to a second pytest process
that shares the session's compilation caches; this process runs every other test first and then
*replays* the second process's reports for those tests, in collection order, through pytest's own
hooks (`pytest_report_to_serializable` and back, as pytest-xdist does). Every test is run exactly
once, with its own fixtures, and its outcome, output, duration and traceback are reported here as
if it had run here: nothing is skipped or weakened, a failure there is a failure of this session, and
a test the second process never reported (it crashed or hung) fails here, naming the process's
stderr. The files were chosen so the two processes build few programs twice (the design-problem
and proof files compile programs no other file needs).

A session that collects fewer than `MIN_ITEMS` tests, or no test of those files, runs in one process
(so ``pytest tests/test_x.py -k name`` is unchanged); ``ESPIJAX_TEST_ONE_CORE=1`` forces one process.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
import threading
import time

from _pytest.reports import TestReport

#: test files the second process runs (the rest run here): about half the suite's time, the files that
#: share a stage's programs kept together (design, identification, proof)
SECOND_CORE_FILES = (
    "test_architecture.py",
    "test_design.py",
    "test_design_cli.py",
    "test_design_grid.py",
    "test_design_kkt.py",
    "test_design_polish.py",
    "test_design_siso.py",
    "test_design_sweep.py",
    "test_float64_limits.py",
    "test_frf.py",
    "test_fuzz.py",
    "test_identify.py",
    "test_identify_adequacy.py",
    "test_identify_kills.py",
    "test_identify_programs.py",
    "test_interop.py",
    "test_lapack.py",
    "test_miso.py",
    "test_model.py",
    "test_peak.py",
    "test_proof.py",
    "test_sampled.py",
    "test_sampled_zoh.py",
)
#: fewer collected tests than this: one process (a second one's start-up would cost more than it saves)
MIN_ITEMS = 50
#: the environment variable that makes a process the second one: the path of its reports file
WORKER_ENV = "ESPIJAX_TEST_WORKER"
#: the longest this process waits for the second one's next report after it has run its own tests [s]
REPLAY_TIMEOUT = 1800.0

_STATE: dict = {}


def is_worker() -> bool:
    """True in the second process."""
    return WORKER_ENV in os.environ


def _file(item) -> str:
    return item.nodeid.split("::")[0].rsplit("/", 1)[-1]


def start(session) -> None:
    """Start the second process on this session's tests of `SECOND_CORE_FILES`, if worth it."""
    items = session.items
    mine = [item for item in items if _file(item) in SECOND_CORE_FILES]
    if is_worker() or os.environ.get("ESPIJAX_TEST_ONE_CORE") == "1" or len(items) < MIN_ITEMS or not mine:
        return
    if len(mine) == len(items) or session.config.option.collectonly:
        return
    folder = tempfile.mkdtemp(prefix="espijax-test-second-core-")
    ids = os.path.join(folder, "nodeids.txt")
    with open(ids, "w", encoding="utf-8") as fh:
        fh.write("\n".join(item.nodeid for item in mine))
    reports = os.path.join(folder, "reports.jsonl")
    files = sorted({item.nodeid.split("::")[0] for item in mine})
    config = session.config
    args = [sys.executable, "-m", "pytest", "-p", "no:cacheprovider", "-q", "-m", config.option.markexpr or ""]
    env = os.environ | {WORKER_ENV: reports, "ESPIJAX_TEST_NODEIDS": ids, "ESPIJAX_TEST_PARENT": str(os.getpid())}
    log = open(os.path.join(folder, "output.txt"), "w")  # noqa: SIM115
    proc = subprocess.Popen([*args, *files], cwd=str(config.rootpath), env=env, stdout=log, stderr=subprocess.STDOUT)
    # run this process's own tests first, the replayed ones after them (stable: else as collected)
    items.sort(key=lambda item: _file(item) in SECOND_CORE_FILES)
    _STATE.update(proc=proc, log=log, folder=folder, path=reports, ids={i.nodeid for i in mine}, reports={}, offset=0)
    _STATE["started"] = time.time()


def _exit_with_the_first_process() -> None:
    """In the second process: end it once the first one is gone (killed without its cleanup, e.g. by a
    timeout), also in the middle of a test that hangs, which would never report (checked every second)."""
    parent = int(os.environ.get("ESPIJAX_TEST_PARENT", os.getppid()))

    def watch():
        while os.getppid() == parent:
            time.sleep(1.0)
        os._exit(3)

    threading.Thread(target=watch, name="second-core-watchdog", daemon=True).start()


if is_worker():  # from the import on: the collection of a hung first process's files takes seconds too
    _exit_with_the_first_process()


def keep_only_handed_tests(config, items) -> None:
    """In the second process: deselect every collected test the first one did not hand over."""
    path = os.environ.get("ESPIJAX_TEST_NODEIDS")
    if not is_worker() or not path:
        return
    with open(path, encoding="utf-8") as fh:
        wanted = set(fh.read().split("\n"))
    keep = [item for item in items if item.nodeid in wanted]
    dropped = [item for item in items if item.nodeid not in wanted]
    if dropped:
        config.hook.pytest_deselected(items=dropped)
    items[:] = keep


def write_report(config, report) -> None:
    """In the second process: append ``report`` (serialised by pytest's hook) to the reports file."""
    if not is_worker():
        return
    data = config.hook.pytest_report_to_serializable(config=config, report=report)
    with open(os.environ[WORKER_ENV], "a", encoding="utf-8") as fh:
        fh.write(json.dumps(data) + "\n")


def _read_new(config) -> None:
    try:
        with open(_STATE["path"], encoding="utf-8") as fh:
            fh.seek(_STATE["offset"])
            text = fh.read()
    except FileNotFoundError:
        return
    end = text.rfind("\n") + 1  # a line still being written is read next time
    _STATE["offset"] += len(text[:end].encode("utf-8"))
    for line in text[:end].splitlines():
        report = config.hook.pytest_report_from_serializable(config=config, data=json.loads(line))
        # JSON has no tuples: a skip's (path, line, reason) and the location are tuples to pytest
        report.location = tuple(report.location)
        if isinstance(report.longrepr, list):
            report.longrepr = tuple(report.longrepr)
        _STATE["reports"].setdefault(report.nodeid, []).append(report)


def _finished(nodeid: str) -> bool:
    return any(r.when == "teardown" for r in _STATE["reports"].get(nodeid, []))


def _lost(item) -> list[TestReport]:
    """The failure of a test the second process never reported."""
    _STATE["log"].flush()
    with open(os.path.join(_STATE["folder"], "output.txt"), encoding="utf-8", errors="replace") as fh:
        tail = fh.read()[-4000:]
    code = _STATE["proc"].poll()
    text = (
        f"the second test process (tests/second_core.py; exit code {code}) ended without reporting this"
        f" test; the end of its output:\n{tail}"
    )
    return [TestReport(item.nodeid, item.location, {}, "failed", text, "call")]


def replay(item) -> bool:
    """In the first process: report a handed-over test from the second process's reports (True), or
    run it here (False: not handed over)."""
    if item.nodeid not in _STATE.get("ids", ()):
        return False
    config = item.config
    deadline = time.monotonic() + REPLAY_TIMEOUT
    _STATE.setdefault("first_replay", time.time())
    while not _finished(item.nodeid):
        _read_new(config)
        if _finished(item.nodeid):
            break
        if _STATE["proc"].poll() is not None:
            _read_new(config)
            break
        if time.monotonic() > deadline:
            _STATE["proc"].kill()
        time.sleep(0.05)
    reports = _STATE["reports"].get(item.nodeid, [])
    if not _finished(item.nodeid):  # it crashed or hung inside this test, or before it
        reports = [r for r in reports if r.when == "setup" and r.passed] + _lost(item)
    item.ihook.pytest_runtest_logstart(nodeid=item.nodeid, location=item.location)
    for report in reports:
        item.ihook.pytest_runtest_logreport(report=report)
    item.ihook.pytest_runtest_logfinish(nodeid=item.nodeid, location=item.location)
    return True


def summary() -> str | None:
    """One line for the terminal summary: how the session's time fell on the two processes."""
    if "first_replay" not in _STATE:
        return None
    mine = _STATE["first_replay"] - _STATE["started"]
    theirs = max((r.stop for rs in _STATE["reports"].values() for r in rs), default=0.0) - _STATE["started"]
    return (
        f"second core: {len(_STATE['ids'])} tests of tests/second_core.py's files ran in a second process"
        f" (it ended after {theirs:.0f} s); this process ran the others in {mine:.0f} s"
    )


def stop() -> None:
    """End the second process (a session stopped early by -x or Ctrl-C) and remove its folder."""
    if "proc" not in _STATE:
        return
    proc = _STATE["proc"]
    if proc.poll() is None:
        proc.kill()
    proc.wait()
    _STATE["log"].close()
    shutil.rmtree(_STATE["folder"], ignore_errors=True)


__all__ = ["SECOND_CORE_FILES", "is_worker", "keep_only_handed_tests", "replay", "start", "stop", "write_report"]
