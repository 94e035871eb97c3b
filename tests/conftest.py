"""Shared case registry: variants × parameter sets, physical parameters only."""

from __future__ import annotations

import csv
import math
import os
import shutil
import subprocess
import sys
import tempfile
import tomllib

import second_core

# Four CPU devices for the whole session (and its CLI subprocesses), so the sharded
# sweep is tested in-process; single-device work runs on device 0 as before.
_DEVICES = "--xla_force_host_platform_device_count=4"
# The suite is dominated by XLA compilation, not by running the kernels: LLVM's
# optimisation level 0 compiles about a quarter faster, and XLA's older fusion
# emitters compile a cold `optimize --variant all` in 15-17 s against 35-36 s (3 runs
# each, the same execution time). Results move in the last bits only (measured: the
# optimize JSON at levels 0 and 2 agree to ~1e-15 relative), far inside every
# tolerance below. XLA aborts on a flag it does not know, so another jaxlib gets
# them only if a probe process starts with them.
_SPEED = "--xla_backend_optimization_level=0 --xla_cpu_use_fusion_emitters=false"


_GIVEN = os.environ.get("XLA_FLAGS", "")
# the second test process inherits the flags the first one chose (no probe, no doubled flags)
_FAST = _GIVEN if second_core.is_worker() else f"{_GIVEN} {_DEVICES} {_SPEED}".strip()
# XLA reads XLA_FLAGS when the backend starts, not at `import jax`: the probe runs while
# this process imports (about 1 s of the probe's 2-3 s), and nothing below starts the
# backend before the flags are set
_PROBE = subprocess.Popen(
    [sys.executable, "-c", "import sys; sys.exit(0)" if second_core.is_worker() else "import jax; jax.devices()"],
    env=os.environ | {"XLA_FLAGS": _FAST},
    stdout=subprocess.DEVNULL,
    stderr=subprocess.DEVNULL,
)

import jax  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

os.environ["XLA_FLAGS"] = _FAST if _PROBE.wait() == 0 else f"{_GIVEN} {_DEVICES}".strip()

# One fresh persistent compilation cache per test session, shared with the CLI
# subprocesses (ESPIJAX_CACHE) and the second test process (second_core.py): every
# session starts cold, but a kernel is compiled once per session rather than once per process.
_SESSION_CACHE = (
    os.environ["ESPIJAX_CACHE"] if second_core.is_worker() else tempfile.mkdtemp(prefix="espijax-test-cache-")
)
os.environ["ESPIJAX_CACHE"] = _SESSION_CACHE
jax.config.update("jax_compilation_cache_dir", _SESSION_CACHE)
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.2)


#: files run after all others. First in the session (alphabetically), the artefact tests compiled
#: evaluate twice (with and without an artefact), 8.0 s and 8.5 s of XLA in a slow run; last, the
#: artefact is a persistent-cache hit of the session's evaluate program (the one the CLI tests and
#: `reproduce` use) and the plain compile runs once those are done
RUN_LAST = ("test_aot.py",)


def _order(item) -> bool:
    return item.nodeid.split("::")[0].endswith(RUN_LAST)


def pytest_collection_modifyitems(session, config, items):
    second_core.keep_only_handed_tests(config, items)
    items.sort(key=_order)  # stable: else as collected


def pytest_collection_finish(session):
    if not second_core.is_worker():
        second_core.start(session)


@pytest.hookimpl(tryfirst=True)
def pytest_runtest_protocol(item, nextitem):
    """A test of the second process is replayed from its reports, not run again here."""
    return True if second_core.replay(item) else None


def pytest_runtest_logreport(report):
    second_core.write_report(_CONFIG["config"], report)


_CONFIG: dict = {}


def pytest_configure(config):
    _CONFIG["config"] = config


def pytest_terminal_summary(terminalreporter):
    line = second_core.summary()
    if line:
        terminalreporter.write_line(line)


def pytest_sessionfinish(session, exitstatus):
    second_core.stop()
    if not second_core.is_worker():  # the first process owns the session's cache
        shutil.rmtree(_SESSION_CACHE, ignore_errors=True)


#: the hand-solved design problem as a problem file: P = 1/(s + 2), u = k (r - y), min ‖y/d_u‖∞ s.t.
#: ‖u/n_y‖∞ ≤ 5 (optimum k = 5 on the bound, J* = 1/(2 + 5); tests/test_design_polish.py has the closed forms)
HAND_LOOP_TOML = """
[plant]
kind = "transfer_function"
num = [1.0]
den = [1.0, 2.0]
[[controller]]
block = "gain"
measure = "y"
[params.k]
box = [0.5, 3.0]
[[goal]]
kind = "peak"
name = "disturbance"
channels = [["d_u", "y"]]
[[goal]]
kind = "peak"
name = "noise"
channels = [["n_y", "u"]]
bound = 5.0
"""
#: the same problem as the file's tables (what `espijax.design_sensitivity` and `problem_from_dict` take)
HAND_LOOP_TABLES = tomllib.loads(HAND_LOOP_TOML)


#: the damped plant of the identification tests
LSIM_TRUTH = {"M": 1.0, "B": 0.598, "K": 374.0, "dK": 0.8, "dtheta": 0.3, "dq": 0.05}


def lsim_series(path, hold, seconds=4.0, rate=1000.0):
    """A time-series CSV of the damped plant simulated by scipy's ``lsim`` (an independent simulator:
    its own matrix exponentials), open loop under white torque noise, u held (zoh) or linear (foh)
    between samples; no sensor noise. The state space is written out here from the equations of
    motion of `Plant`'s docstring, not taken from espijax."""
    from scipy.signal import lsim  # the test extra's; imported only where a test simulates

    M, B, K, dK, dth, dq = (LSIM_TRUTH[k] for k in ("M", "B", "K", "dK", "dtheta", "dq"))
    A = [[0, 1, 0, 0], [-K / M, -(dK + dq) / M, K / M, dK / M], [0, 0, 0, 1], [K / B, dK / B, -K / B, -(dK + dth) / B]]
    system = (A, [[0], [0], [0], [1 / B]], [[1, 0, 0, 0], [0, 0, 1, 0]], [[0], [0]])
    t = np.arange(int(seconds * rate)) / rate
    u = np.random.default_rng(7).standard_normal(t.size)
    _, y, _ = lsim(system, u, t, interp=hold == "foh")
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["time_s", "u", "q", "theta"])
        w.writerows(zip(t, u, y[:, 0], y[:, 1], strict=True))
    return str(path)


PLANT = {"M": 1.0, "B": 0.598, "K": 374.0}
KV = 200.0
DETA = 0.3 * 2 * math.sqrt(374.0 * 0.598)  # (3.26)


def dq(Kq):
    return 0.7 * 2 * math.sqrt(Kq * 1.0)  # (3.27)


def thesis_physical(variant, X=None, Km=None, m_ratio=None):
    """Section 3.6.2 written out by hand (independent of espijax._params)."""
    if variant in (1, 2):
        Kq, Km = KV * (X + 1) / X, KV * (X + 1)  # (3.30), (3.31)
    else:
        Kq, Km = KV, (Km if Km is not None else 0.0)
    m = (m_ratio or 0.0) * PLANT["M"]
    return {"Kq": Kq, "Km": Km, "Dq": dq(Kq), "Deta": DETA, "m": m}


def _cases():
    cases = [
        ("espi0-thesis", 0, thesis_physical(0)),
        ("espi1-start", 1, thesis_physical(1, X=10)),
        ("espi2-start", 2, thesis_physical(2, X=10, m_ratio=0.1)),
        ("espi3-start", 3, thesis_physical(3, Km=2000)),
        ("espi4-start", 4, thesis_physical(4, Km=2000, m_ratio=0.1)),
        ("espi1-table41", 1, thesis_physical(1, X=5.3980)),
        ("espi2-table41", 2, thesis_physical(2, X=2.7273, m_ratio=0.3898)),
        ("espi3-table41", 3, thesis_physical(3, Km=1154.6)),
        ("espi4-table41", 4, thesis_physical(4, Km=1000.6, m_ratio=0.0754)),
        # Fig 4.1: detuned ESπ4 (Dq = 0.1·2√(Kq M), Km = 5 Kq, m = 2.5 M)
        ("espi4-fig41", 4, {"Kq": KV, "Km": 5 * KV, "Dq": 0.1 * 2 * math.sqrt(KV), "Deta": DETA, "m": 2.5}),
    ]
    rng = np.random.default_rng(20201)
    for v in range(5):
        for k in range(2):
            lo = np.log([20.0, 20.0, 1.0, 1.0, 0.01])
            hi = np.log([3000.0, 1e4, 200.0, 60.0, 5.0])
            vals = np.exp(rng.uniform(lo, hi))
            p = dict(zip(("Kq", "Km", "Dq", "Deta", "m"), map(float, vals), strict=True))
            cases.append((f"espi{v}-random{k}", v, p))
    return cases


CASES = _cases()
STABLE_CASES = [c for c in CASES if not c[0].startswith("espi0")]


@pytest.fixture(scope="session")
def quick_study():
    """One quick `StudyContext` for the session: the optima of `espijax reproduce --quick`,
    computed once and shared by the optimiser, robust, resonance and report tests. It writes no
    figures: `cli_reproduce` renders every one (test_reproduce checks them), and rendering them
    here again took 8-9 s of the 11 s the studies take in this process."""
    import espijax as ej

    return ej.StudyContext(quick=True, figures=False)


@pytest.fixture(scope="session")
def cli_reproduce(tmp_path_factory):
    """``(exit code, stdout, stderr, folder)`` of ``espijax reproduce --quick --out DIR --progress never``
    through the CLI's `main` in this process: every figure and the report, on this process's compiled
    programs (a shell process beside the suite compiled its own: 57 s of XLA in one logged run, on the
    suite's two cores; the console script itself is run from the shell in test_cli)."""
    import contextlib
    import io

    from espijax.cli import main

    folder = tmp_path_factory.mktemp("reproduce")
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(["reproduce", "--quick", "--out", str(folder), "--progress", "never"])
    return code, out.getvalue(), err.getvalue(), folder


@pytest.fixture(scope="session")
def quick_report(tmp_path_factory, quick_study):
    """``(folder, {name: Artifact})``: every study run once in this process on `quick_study`, its
    table written to the folder (the report and resonance tests share them)."""
    import espijax as ej

    out = tmp_path_factory.mktemp("report")
    artifacts = {name: study(quick_study, out) for name, study in ej.STUDIES.items()}
    for a in artifacts.values():
        ej.write_artifact(a, out)
    return out, artifacts


def case_params(cases):
    return pytest.mark.parametrize("name,variant,params", cases, ids=[c[0] for c in cases])


def central_differences(f, x0, h):
    """``(f(x0 + h e_i) - f(x0 - h e_i)) / 2h`` for every coordinate i of the 1-D array x0."""
    return np.array([(f(x0.at[i].add(h)) - f(x0.at[i].add(-h))) / (2 * h) for i in range(x0.size)])


def assert_rel(actual, expected, rtol, reason):
    """|actual - expected| <= rtol |expected| elementwise; ``reason`` says why rtol."""
    actual = np.asarray(actual, dtype=complex)
    expected = np.asarray(expected, dtype=complex)
    err = np.abs(actual - expected) / np.maximum(np.abs(expected), 1e-300)
    worst = float(np.max(err))
    assert worst <= rtol, f"relative error {worst:.3e} > {rtol:.1e} ({reason})"
