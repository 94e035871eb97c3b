"""Kernel artefacts (`espijax.kernel`): a deserialised program gives the numbers of a fresh trace, is
loaded without tracing, a stale one is never used and a corrupt one is rebuilt with one warning."""

from __future__ import annotations

import collections
import dataclasses
import json
import threading

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax import monitoring

import espijax as ej
import espijax.response._freq as _freq_module  # the module whose constant a test patches

_TRACES = collections.Counter()
monitoring.register_event_duration_secs_listener(
    lambda name, _d, **kw: _TRACES.update({kw.get("fun_name"): 1}) if name.endswith("jaxpr_trace_duration") else None
)


def _peaks(scale, num, den):
    """A small real kernel: the exact H∞ norm of ``scale · num/den`` (static ``scale``)."""
    pk = ej.hinf_norm(scale * num, den)
    return {"value": pk.value, "frequency": pk.frequency}


_GRID = np.logspace(-1, 4, 64)


def _gains(scale, num, den):
    """A cheap kernel for the artefact mechanics (keys, files, warnings, inlining): the largest
    ``|scale · num/den (jω)|`` on a fixed grid and its ω (static ``scale``)."""
    g = jnp.abs(scale * ej.freqresp(ej.Rational(num, den), jnp.asarray(_GRID)))
    return {"value": jnp.max(g), "frequency": jnp.asarray(_GRID)[jnp.argmax(g.reshape(-1)) % _GRID.size]}


def _fresh(fun=_gains, name="tests.gains"):
    """A new `Kernel` object: what a new process has (nothing loaded in memory)."""
    return ej.kernel(fun, static_argnums=(0,), name=name)


@pytest.fixture
def cache(tmp_path):
    before = ej.kernel_cache_dir()
    ej.set_kernel_cache_dir(tmp_path)
    yield tmp_path / "aot"
    ej.set_kernel_cache_dir(None if before is None else before.parent)


def _row():
    row = ej.objective_row(2, ej.controller(2), ej.Plant(), ej.Weight())
    return jnp.asarray(row.num), jnp.asarray(row.den)


def test_an_artefact_gives_the_numbers_of_a_fresh_trace_and_is_loaded_without_tracing(cache):
    num, den = _row()
    fresh = jax.jit(_peaks, static_argnums=0)(2.0, num, den)  # a plain trace, no artefact
    built = _fresh(_peaks, "tests.peaks")(2.0, num, den)  # exports and writes the artefact
    (path,) = cache.glob("tests.peaks-*.jaxexport")
    traced = _TRACES["_peaks"]
    loaded = _fresh(_peaks, "tests.peaks")(2.0, num, den)  # a new kernel object: reads the file
    assert _TRACES["_peaks"] == traced, "a loaded artefact must not trace the function again"
    for out in (built, loaded):
        for k in ("value", "frequency"):
            # the same StableHLO compiled by the same XLA: equal to rounding (1e-12 is the bound)
            np.testing.assert_allclose(np.asarray(out[k]), np.asarray(fresh[k]), rtol=1e-12, atol=0)
    # and the independent figure: the ESπ2 start point peaks at 178.3 rad/s (test_cli), twice the gain here
    assert float(loaded["frequency"]) == pytest.approx(178.3, rel=1e-3)
    assert (
        path.read_bytes().split(b"\n", 1)[0]
        == json.dumps(_fresh(_peaks, "tests.peaks").key((2.0, num, den)), sort_keys=True).encode()
    )


def test_a_new_signature_or_static_argument_is_a_new_artefact(cache):
    num, den = _row()
    k = _fresh()
    k(2.0, num, den)
    k(3.0, num, den)  # another static value
    k(2.0, num[:, :-1], den[:-1])  # another shape
    assert len(list(cache.glob("tests.gains-*.jaxexport"))) == 3
    np.testing.assert_allclose(float(k(3.0, num, den)["value"]), 1.5 * float(k(2.0, num, den)["value"]), rtol=1e-12)


@pytest.mark.parametrize("with_folder", [True, False], ids=["artefacts", "plain-jit"])
def test_threads_that_call_a_new_kernel_at_once_build_its_program_once(cache, with_folder):
    # `polish_batch` calls one kernel from several threads: they must share one export, one
    # artefact and one compile, and every thread gets the single-thread numbers

    if not with_folder:
        ej.set_kernel_cache_dir(None)
    num, den = _row()
    expected = float(jax.jit(_gains, static_argnums=0)(2.0, num, den)["value"])
    k = _fresh(_gains, "tests.gains_threads")
    compiles = collections.Counter()

    def listen(name, _d, **kw):
        if name.endswith("backend_compile_duration") and kw.get("fun_name") in ("jit(gains_threads)", "jit(_gains)"):
            compiles[kw.get("fun_name")] += 1  # the kernel's program: the loaded one, or the plain jit

    monitoring.register_event_duration_secs_listener(listen)
    start, values = threading.Barrier(4), []

    def call():
        start.wait()
        values.append(float(k(2.0, num, den)["value"]))

    traced = _TRACES["_gains"]
    try:
        threads = [threading.Thread(target=call) for _ in range(4)]
        [t.start() for t in threads]
        [t.join() for t in threads]
    finally:
        monitoring.unregister_event_duration_listener(listen)
    assert values == [expected] * 4
    assert _TRACES["_gains"] == traced + 1, "one trace (the export, or the plain jit's) for four threads"
    assert sum(compiles.values()) == 1, compiles
    assert len(list(cache.glob("tests.gains_threads-*.jaxexport"))) == (1 if with_folder else 0)


def test_a_stale_artefact_is_never_used(cache, monkeypatch):
    num, den = _row()
    _fresh()(2.0, num, den)
    (path,) = cache.glob("tests.gains-*.jaxexport")
    # another espijax source: another key, so another file; the old one is left alone and not read
    key = ej.environment_key()
    monkeypatch.setattr("espijax._aot.environment_key", lambda: {**key, "source": "0" * 64})
    traced = _TRACES["_gains"]
    _fresh()(2.0, num, den)
    assert _TRACES["_gains"] == traced + 1 and len(list(cache.glob("tests.gains-*.jaxexport"))) == 2
    # a file under the right name but written under another key (a hash collision) is not used either
    monkeypatch.undo()
    header, body = path.read_bytes().split(b"\n", 1)
    other = json.loads(header) | {"jax": "0.0.0"}
    path.write_bytes(json.dumps(other, sort_keys=True).encode() + b"\n" + body)
    out = _fresh()(2.0, num, den)
    assert _TRACES["_gains"] == traced + 2  # rebuilt, not loaded
    assert path.read_bytes().split(b"\n", 1)[0] == header  # and rewritten under its own key
    np.testing.assert_allclose(float(out["value"]), float(jax.jit(_gains, static_argnums=0)(2.0, num, den)["value"]))


def _grid_top(scale, x):
    """A kernel that reads an espijax module constant at trace time, as the certificate reads its grid."""
    return scale * x * jnp.max(jnp.asarray(_freq_module.THESIS_GRID))


def test_a_constant_patched_at_run_time_is_a_new_artefact(cache, monkeypatch):
    """A warm cache never serves a program traced with a module constant's old value: the artefact key
    holds a digest of every espijax constant (a grid patched by a user was silently ignored)."""
    one = np.float64(1.0)
    assert float(_fresh(_grid_top, "tests.grid")(1.0, one)) == 1000.0
    monkeypatch.setattr("espijax.response._freq.THESIS_GRID", np.arange(1.0, 11.0))
    traced = _TRACES["_grid_top"]
    assert float(_fresh(_grid_top, "tests.grid")(1.0, one)) == 10.0  # a new process: traced again, not loaded
    assert _TRACES["_grid_top"] == traced + 1 and len(list(cache.glob("tests.grid-*.jaxexport"))) == 2
    monkeypatch.undo()
    assert float(_fresh(_grid_top, "tests.grid")(1.0, one)) == 1000.0  # the first artefact, loaded again
    assert _TRACES["_grid_top"] == traced + 1


@pytest.mark.parametrize("damage", ["truncated", "garbage", "no-header"])
def test_a_corrupt_artefact_is_rebuilt_with_one_warning_line(cache, capsys, damage):
    num, den = _row()
    _fresh()(2.0, num, den)
    (path,) = cache.glob("tests.gains-*.jaxexport")
    blob = path.read_bytes()
    header = blob.split(b"\n", 1)[0]
    damaged = {
        "truncated": blob[: len(header) + 40],
        "garbage": header + b"\n" + b"\x00not an artefact\n" * 8,
        "no-header": b"\x89PNG",
    }[damage]
    path.write_bytes(damaged)
    capsys.readouterr()
    out = _fresh()(2.0, num, den)
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "corrupt" in err and str(path) in err, err
    np.testing.assert_allclose(float(out["value"]), float(jax.jit(_gains, static_argnums=0)(2.0, num, den)["value"]))
    # rebuilt: a valid artefact again, loaded by the next process without a warning or a trace
    assert path.read_bytes() != damaged
    traced = _TRACES["_gains"]
    _fresh()(2.0, num, den)
    assert capsys.readouterr().err == "" and _TRACES["_gains"] == traced


def test_inside_a_trace_a_kernel_is_inlined(cache):
    num, den = _row()
    k = _fresh()
    grad = jax.grad(lambda s: k(2.0, s * num, den)["value"])(1.0)  # tracers: differentiable
    # under jit with concrete arguments: still inside a trace (top-level XLA options would be refused there)
    jitted = jax.jit(lambda: k(2.0, np.asarray(num), np.asarray(den))["value"])()
    assert not list(cache.glob("*.jaxexport"))  # and nothing exported for a traced call
    np.testing.assert_allclose(float(grad), float(k(2.0, num, den)["value"]), rtol=1e-9)  # J is linear in s
    np.testing.assert_allclose(float(jitted), float(k(2.0, num, den)["value"]), rtol=1e-12)  # same program
    assert len(list(cache.glob("*.jaxexport"))) == 1


def test_an_xla_option_this_version_does_not_know_is_dropped(cache):
    num, den = _row()
    plain = _fresh()(2.0, num, den)
    unknown = ej.kernel(_gains, static_argnums=(0,), name="tests.gains", cpu_options={"xla_no_such_option": True})
    # XLA refuses the option (INVALID_ARGUMENT); the kernel compiles without options and gives the same numbers
    np.testing.assert_allclose(float(unknown(2.0, num, den)["value"]), float(plain["value"]), rtol=1e-12)


def test_evaluate_through_its_artefact_equals_evaluate_without_one(cache):
    """... and through the program `prefetch_evaluate` made: the call itself lowers nothing."""

    c = ej.controller(2)
    ej.set_kernel_cache_dir(None)
    plain = ej.evaluate(2, c)
    ej.set_kernel_cache_dir(cache.parent)
    ej.prefetch_evaluate().result(timeout=300)
    lowered = []

    def listen(name, _seconds, **kw):
        if name.endswith("jaxpr_to_mlir_module_duration") and kw.get("fun_name") == "jit(_evaluate_kernel)":
            lowered.append(threading.current_thread().name)

    monitoring.register_event_duration_secs_listener(listen)
    try:
        via = ej.evaluate(2, c)
    finally:
        monitoring.unregister_event_duration_listener(listen)
    assert lowered == [], "evaluate lowered its own program: prefetch_evaluate made another signature"
    assert list(cache.glob("espijax.response._evaluate._evaluate_kernel-*.jaxexport"))
    for field in ("hinf", "peak_frequency", "impedance_margin_db", "impedance_margin_continuous_db", "ms_db", "mt_db"):
        np.testing.assert_allclose(getattr(via, field), getattr(plain, field), rtol=1e-12, atol=1e-12, err_msg=field)
    np.testing.assert_allclose(via.poles, plain.poles, rtol=1e-12)


def test_a_numpy_a_committed_and_a_result_argument_share_one_loaded_program(cache):
    """jit lowers a committed argument and an uncommitted one as two programs; a loaded kernel fed
    numpy first and then an earlier call's result (committed to the device) must lower once."""
    k = ej.kernel(lambda x: 2.0 * x, name="tests.commitment")
    lowered = []

    def listen(name, _seconds, **kw):
        if name.endswith("jaxpr_to_mlir_module_duration") and kw.get("fun_name") == "jit(commitment)":
            lowered.append(name)

    x = np.arange(3.0)
    monitoring.register_event_duration_secs_listener(listen)
    try:
        a = k(x)
        b = k(jax.device_put(x, jax.devices()[0]))
        c = k(a)
    finally:
        monitoring.unregister_event_duration_listener(listen)
    assert len(lowered) == 1, lowered
    np.testing.assert_array_equal(np.asarray(a), 2 * x)
    np.testing.assert_array_equal(np.asarray(b), 2 * x)
    np.testing.assert_array_equal(np.asarray(c), 4 * x)


@jax.tree_util.register_dataclass
@dataclasses.dataclass
class _Box:
    value: jax.Array


def test_a_result_the_file_format_cannot_carry_runs_but_keeps_no_artefact(cache):
    k = ej.kernel(lambda x: _Box(2.0 * x), name="tests.box")
    out = k(jnp.arange(3.0))
    assert isinstance(out, _Box)
    np.testing.assert_array_equal(np.asarray(out.value), [0.0, 2.0, 4.0])
    assert not list(cache.glob("tests.box-*"))  # an unknown pytree node: no file, and no error


@pytest.mark.parametrize("with_folder", [True, False], ids=["artefacts", "plain-jit"])
def test_a_prefetched_call_gives_the_numbers_of_the_call_and_does_not_trace_again(cache, with_folder):
    num, den = _row()
    if not with_folder:
        ej.set_kernel_cache_dir(None)
    expected = _fresh()(2.0, num, den)  # no prefetch: the call does its own work
    k = _fresh()
    future = k.prefetch(2.0, ej.spec(num), jax.ShapeDtypeStruct(den.shape, den.dtype))
    assert future is not None
    future.result(timeout=120)
    traced = _TRACES["_gains"]
    out = k(2.0, num, den)
    assert _TRACES["_gains"] == traced, "the call must use the prefetched program"
    for key in ("value", "frequency"):
        # the same program (same StableHLO, same XLA options): the same bits
        assert np.asarray(out[key]).tobytes() == np.asarray(expected[key]).tobytes()
    assert k.prefetch(2.0, num, den) is None  # made already: nothing to do


def test_a_call_before_its_prefetch_started_cancels_it_and_works_alone(cache):
    release, started = threading.Event(), threading.Semaphore(0)

    def blocking(scale, x):
        started.release()
        release.wait(60)  # holds a prefetch thread while it traces
        return scale * x

    num, den = _row()
    blockers = [
        ej.kernel(blocking, static_argnums=(0,), name=f"tests.blocking{i}").prefetch(2.0, ej.spec(num))
        for i in range(ej.PREFETCH_THREADS)
    ]
    for _ in blockers:  # every prefetch thread is held: the next job waits in the queue
        assert started.acquire(timeout=60)
    k = _fresh()
    queued = k.prefetch(2.0, ej.spec(num), ej.spec(den))
    try:
        out = k(2.0, num, den)  # before the queued job started: it is cancelled, the call works alone
        assert queued.cancelled()
    finally:
        release.set()
    for blocker in blockers:
        blocker.result(timeout=120)
    np.testing.assert_allclose(float(out["value"]), float(_fresh()(2.0, num, den)["value"]), rtol=0, atol=0)


def test_the_prefetch_threads_trace_as_many_programs_at_once(cache):
    # each trace waits for the others at a barrier: with fewer threads the barrier breaks (20 s)
    barrier = threading.Barrier(ej.PREFETCH_THREADS, timeout=20)
    met = []

    def meeting(scale, x):
        met.append(barrier.wait())
        return scale * x

    num, _ = _row()
    futures = [
        ej.kernel(meeting, static_argnums=(0,), name=f"tests.meeting{i}").prefetch(2.0, ej.spec(num))
        for i in range(ej.PREFETCH_THREADS)
    ]
    for future in futures:
        future.result(timeout=120)
    assert sorted(met) == list(range(ej.PREFETCH_THREADS))


def test_the_option_probe_keeps_the_options_this_version_knows():
    from espijax._aot import _supported_names

    known = ("xla_backend_optimization_level", 0), ("xla_cpu_use_fusion_emitters", False)
    assert _supported_names(known) == {"xla_backend_optimization_level", "xla_cpu_use_fusion_emitters"}
    # one unknown name: the probe of all fails, and the names are probed one by one
    assert _supported_names((*known, ("xla_no_such_option", True))) == {name for name, _ in known}


def test_the_option_probe_s_answer_is_kept_in_the_cache_folder(cache, monkeypatch):
    """A process with an artefact folder probes once: the next reads the answer (no probe compile); a
    corrupt or foreign file is probed again and rewritten."""
    import espijax._aot as aot

    items = (("xla_backend_optimization_level", 0), ("xla_cpu_use_fusion_emitters", False))
    probe = aot._supported_names.__wrapped__  # past functools.cache: a fresh process's first call
    assert probe(items) == {"xla_backend_optimization_level", "xla_cpu_use_fusion_emitters"}
    (kept,) = cache.glob("xla-options-*.json")
    calls = []
    monkeypatch.setattr(aot, "_probe_names", lambda it: calls.append(it) or frozenset({"probed"}))
    assert probe(items) == {"xla_backend_optimization_level", "xla_cpu_use_fusion_emitters"} and not calls
    kept.write_text("{not json")
    assert probe(items) == {"probed"} and len(calls) == 1
    assert probe(items) == {"probed"} and len(calls) == 1  # the rewritten file is read back
    other = (("xla_backend_optimization_level", 2),)
    assert probe(other) == {"probed"} and len(calls) == 2  # other options: another key, another file


def test_a_prefetch_that_fails_leaves_the_call_to_report_the_error(cache):
    def bad(scale, x):
        return scale * x @ jnp.ones((x.shape[0] + 1,))  # a shape error when traced

    x = jnp.ones(3)
    future = ej.kernel(bad, static_argnums=(0,), name="tests.bad").prefetch(2.0, ej.spec(x))
    future.result(timeout=120)  # the prefetch gave up quietly
    with pytest.raises(TypeError, match="dot_general"):
        ej.kernel(bad, static_argnums=(0,), name="tests.bad")(2.0, x)
    k = ej.kernel(bad, static_argnums=(0,), name="tests.bad")
    k.prefetch(2.0, ej.spec(x)).result(timeout=120)
    with pytest.raises(TypeError, match="dot_general"):  # and the same kernel object reports it too
        k(2.0, x)


def test_a_prefetch_inside_a_trace_does_nothing(cache):
    num, den = _row()
    k = _fresh()
    futures = []
    jax.jit(lambda n: futures.append(k.prefetch(2.0, n, den)) or n)(num)
    assert futures == [None] and not list(cache.glob("*.jaxexport"))


def test_a_prefetched_kernel_called_with_arrays_on_another_device_still_runs(cache):
    """The prefetched executable is for the default device; an argument committed to another
    device (the suite has four) takes jit's own path and gives the same numbers."""
    devices = jax.devices()
    if len(devices) < 2:
        pytest.skip("needs a second device (the suite forces four CPU devices)")
    num, den = _row()
    k = _fresh()
    k.prefetch(2.0, ej.spec(num), ej.spec(den)).result(timeout=120)
    moved = k(2.0, jax.device_put(num, devices[1]), jax.device_put(den, devices[1]))
    here = k(2.0, num, den)
    assert np.asarray(moved["value"]).tobytes() == np.asarray(here["value"]).tobytes()
