"""Ahead-of-time kernels: `jax.export` artefacts in the user cache, so a warm process neither traces nor lowers.

A `kernel` is called like ``jax.jit(fun, static_argnums=...)``. The first call
with a new *signature* (the static arguments, the argument tree and every leaf's
shape, dtype and weak type) exports ``fun`` (trace and lower once), writes the
serialised StableHLO to ``<cache>/aot/<name>-<digest>.jaxexport`` and runs the
exported program; a later process with the same signature deserialises it
instead, and the persistent compilation cache then skips the XLA compile too.

The artefact key is the signature plus everything the program depends on:
the espijax version, a digest of its source files and one of the values of its
module-level constants (a constant patched at run time is a new key), the jax and jaxlib
versions, the backend and ``jax_enable_x64``. The key is hashed into the file
name and repeated in the file's first line, so a stale artefact (any part of
the key differs) is never used; a corrupt one is ignored with a one-line
warning on stderr and rebuilt.

Called inside a trace (under jit, grad or vmap), a kernel is inlined into the caller's
program like a plain function. Without a cache folder (`set_kernel_cache_dir`, or the
environment variable ``ESPIJAX_CACHE``) it is a plain ``jax.jit``.

On XLA:CPU every kernel compiles with `CPU_COMPILER_OPTIONS` (XLA's older loop
fusion emitters): measured on a cold ``optimize --variant all``, the five kernels'
XLA compile took 15.0 s against 31.1 s, and the warm run was no slower.
"""

from __future__ import annotations

import concurrent.futures
import functools
import hashlib
import heapq
import inspect
import itertools
import json
import os
import sys
import threading
from collections.abc import Callable
from pathlib import Path

import jax
import jaxlib
import numpy as np
from jax import export as _export
from jax._src import core as _jax_core  # trace_state_clean has no public spelling; jit asks the same

from ._artefact import read_artefact, write_artefact
from ._lapack import load_scipy_lapack
from ._version import __version__

__all__ = [
    "Kernel",
    "kernel",
    "set_kernel_cache_dir",
    "kernel_cache_dir",
    "environment_key",
    "CPU_COMPILER_OPTIONS",
    "PREFETCH_THREADS",
    "spec",
    "strong_jit",
    "outside_trace",
]

#: XLA options of every kernel on the CPU backend (module docstring: half the compile time)
CPU_COMPILER_OPTIONS = {"xla_cpu_use_fusion_emitters": False}

_CACHE_DIR: list[str | None] = [os.environ.get("ESPIJAX_CACHE")]


def set_kernel_cache_dir(path: str | os.PathLike | None) -> None:
    """Write and read kernel artefacts under ``path/aot`` (None: no artefacts, plain jit).

    Parameters
    ----------
    path : str or os.PathLike or None
        The cache folder.

    Raises
    ------
    Nothing: the path is only recorded here.
    """
    _CACHE_DIR[0] = None if path is None else os.fspath(path)


def kernel_cache_dir() -> Path | None:
    """The artefact folder (``<cache>/aot``), or None when artefacts are off.

    Returns
    -------
    pathlib.Path or None
        The folder.

    Raises
    ------
    Nothing.
    """
    return None if _CACHE_DIR[0] is None else Path(_CACHE_DIR[0]) / "aot"


@functools.cache
def _source_digest() -> str:
    """sha256 of every espijax source file (path and bytes): a change to any of them is a new key."""
    root = Path(__file__).parent
    h = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        h.update(str(path.relative_to(root)).encode())
        h.update(path.read_bytes())
    return h.hexdigest()


_CONSTANT_NAMES: dict = {"modules": -1, "names": ()}


def _constant_names() -> tuple[tuple[object, str, str], ...]:
    """(module, name, qualified name) of every module-level constant (an UPPER_CASE name bound to a
    number, string, tuple or numpy array) of the loaded espijax modules; found again when the module
    table grows (a lazily imported stage)."""
    if _CONSTANT_NAMES["modules"] != len(sys.modules):
        names = []
        for mod in sorted(m for m in list(sys.modules) if m == "espijax" or m.startswith("espijax.")):
            module = sys.modules[mod]
            for key, value in sorted(vars(module).items()):
                if key.isupper() and isinstance(value, int | float | str | tuple | np.ndarray):
                    names.append((module, key, f"{mod}.{key}"))
        _CONSTANT_NAMES.update(modules=len(sys.modules), names=tuple(names))
    return _CONSTANT_NAMES["names"]


_CONSTANTS_MEMO: dict = {}


def _constants_digest() -> str:
    """sha256 of every constant's value (`_constant_names`): what a program may have read at trace time,
    so a constant patched at run time (a grid, a bound) is a new key and a warm cache never serves a
    program traced with the old value. Memoised on the values' identities: rebinding a name recomputes it."""
    items = [(q, getattr(m, k, None)) for m, k, q in _constant_names()]
    ids = tuple(id(v) for _, v in items)
    digest = _CONSTANTS_MEMO.get(ids)
    if digest is None:
        h = hashlib.sha256()
        for q, v in items:
            h.update(q.encode())
            h.update(np.ascontiguousarray(v).tobytes() if isinstance(v, np.ndarray) else repr(v).encode())
        digest = _CONSTANTS_MEMO.setdefault(ids, h.hexdigest())
    return digest


def environment_key() -> dict:
    """What every artefact depends on beyond its own signature.

    Returns
    -------
    dict
        The espijax version, source and constants digests, jax and jaxlib versions, the backend and x64.

    Raises
    ------
    Nothing.
    """
    return {
        "espijax": __version__,
        "source": _source_digest(),
        "constants": _constants_digest(),
        "jax": jax.__version__,
        "jaxlib": jaxlib.__version__,
        "backend": jax.default_backend(),
        "x64": bool(jax.config.jax_enable_x64),
    }


def spec(x) -> jax.ShapeDtypeStruct:
    """The shape, dtype and weak type of array ``x`` (or of a `jax.ShapeDtypeStruct`): what a
    kernel's signature sees of an argument, for `Kernel.prefetch`.

    Parameters
    ----------
    x : array or jax.ShapeDtypeStruct
        The argument.

    Returns
    -------
    jax.ShapeDtypeStruct
        Its shape, dtype and weak type.

    Raises
    ------
    Nothing.
    """
    if isinstance(x, jax.ShapeDtypeStruct):
        return x
    aval = jax.typeof(x)
    return jax.ShapeDtypeStruct(aval.shape, aval.dtype, weak_type=bool(getattr(aval, "weak_type", False)))


def _strong(x):
    """A concrete leaf as a strongly typed array of its own dtype (a Python float is float64, an
    int int64); a tracer, a bool and None stay as they are."""
    if isinstance(x, jax.core.Tracer) or x is None or isinstance(x, bool):
        return x
    if isinstance(x, jax.Array):
        return jax.numpy.asarray(x, dtype=x.dtype) if jax.typeof(x).weak_type else x
    return np.asarray(x)


def outside_trace(*trees) -> bool:
    """True when called outside any trace with no tracer among the leaves of ``trees``: a call
    whose arguments are all concrete, so its shapes and dtypes may be chosen (bucketed) freely.

    Parameters
    ----------
    *trees : pytree
        The arguments.

    Returns
    -------
    bool
        As above.

    Raises
    ------
    Nothing.
    """
    return _trace_state_clean() and not any(isinstance(x, jax.core.Tracer) for x in jax.tree.leaves(trees))


def strong_jit(fun: Callable) -> Callable:
    """``jax.jit(fun)`` whose calls see every concrete argument strongly typed (`_strong`), so a
    Python number, a numpy scalar and a 0-d array of one dtype share one compilation (under plain
    jit each is its own signature). Inside a trace it is ``fun`` inlined, like any jit.

    Parameters
    ----------
    fun : callable
        The function.

    Returns
    -------
    callable
        The jitted function.

    Raises
    ------
    Nothing.
    """
    jitted = jax.jit(fun)

    @functools.wraps(fun)
    def call(*args, **kwargs):
        args, kwargs = jax.tree.map(_strong, (args, kwargs))
        return jitted(*args, **kwargs)

    return call


def _default_device():
    given = jax.config.jax_default_device
    if isinstance(given, jax.Device):
        return given
    return jax.devices(given)[0] if isinstance(given, str) else jax.devices()[0]


def _uncommitted(x):
    """``x`` as jit sees an array that it places itself, where ``x`` is a CPU array committed to the
    default device alone: jit lowers a committed and an uncommitted argument as two programs, so a
    loaded kernel called first with numpy and then with an earlier call's result compiled twice
    (measured: `identify`'s `_lm`, 1.9 s each). A host copy on the CPU only; anything else (a weak
    type, another device, several devices, an accelerator) is left as it is."""
    if isinstance(x, jax.Array) and x.committed and not x.weak_type:
        devices = x.sharding.device_set
        if len(devices) == 1 and devices == {_default_device()} and next(iter(devices)).platform == "cpu":
            return np.asarray(x)
    return x


def _leaf_spec(x) -> list:
    s = spec(x)
    return [list(s.shape), str(s.dtype), bool(s.weak_type)]


class _Prefetcher:
    """`PREFETCH_THREADS` background threads that run prefetch jobs by (priority, order of asking).

    Two threads: XLA's compile of one program already keeps both cores of a small machine
    busy, but tracing and lowering are Python, on one core under the GIL, so a second thread
    traces the next program while XLA compiles the one before (a cold ``optimize --variant
    all``: 1.0 s sooner on average over six alternating rounds, README Latency). A thread
    ends when the queue is empty, and takes no new job once the main thread has ended (an
    exit does not wait for unneeded compiles).
    """

    def __init__(self, workers: int = 2):
        self._queue: list = []
        self._lock = threading.Lock()
        self._order = itertools.count()
        self._threads = 0
        self._workers = workers

    def submit(self, priority: int, job: Callable) -> concurrent.futures.Future:
        future: concurrent.futures.Future = concurrent.futures.Future()
        with self._lock:
            heapq.heappush(self._queue, (priority, next(self._order), job, future))
            if self._threads < self._workers:  # one that finds the queue empty ends at once
                self._threads += 1
                threading.Thread(target=self._work, name="espijax-prefetch").start()
        return future

    def _work(self) -> None:
        while True:
            with self._lock:
                if not self._queue or not threading.main_thread().is_alive():
                    for *_, future in self._queue:
                        future.cancel()
                    self._queue.clear()
                    self._threads -= 1
                    return
                *_, job, future = heapq.heappop(self._queue)
            if future.set_running_or_notify_cancel():
                try:
                    future.set_result(job())
                except BaseException as exc:  # the call that waits for it sees it
                    future.set_exception(exc)


#: threads that run `Kernel.prefetch` jobs (`_Prefetcher`)
PREFETCH_THREADS = 2
_PREFETCHER = _Prefetcher(PREFETCH_THREADS)


def _trace_state_clean() -> bool:
    """False inside any trace, even of a call whose own arguments are all concrete."""
    return _jax_core.trace_state_clean()


#: every kernel's XLA options (name -> one of its values), probed together by `_options_supported`
_OPTION_NAMES: dict[str, object] = dict(CPU_COMPILER_OPTIONS)
_PROBE_LOCK = threading.Lock()


def _options_supported(items: tuple) -> bool:
    """Whether this jax and XLA take these compile options: another version may not know one
    (XLA refuses an unknown option), and then the kernels compile without any. One probe
    compile for the names of every kernel's options, made once (by the first thread that asks;
    the others wait for it rather than compiling it again beside a kernel's compile)."""
    with _PROBE_LOCK:
        return dict(items).keys() <= _supported_names(tuple(sorted(_OPTION_NAMES.items())))


@functools.cache
def _supported_names(items: tuple) -> frozenset:
    """The option names XLA takes: all of ``items`` in one probe, else those it takes one by one.

    The probe compiles a tiny program (~0.1 s, in every process): with an artefact folder its answer is
    kept there, keyed by the options, jax, jaxlib and the backend, and read back by later processes."""
    folder = kernel_cache_dir()
    key = repr((items, jax.__version__, jaxlib.__version__, jax.default_backend()))
    path = None if folder is None else folder / f"xla-options-{hashlib.sha256(key.encode()).hexdigest()[:20]}.json"
    try:
        if path is not None:
            kept = json.loads(path.read_text(encoding="utf-8"))
            if kept.get("key") == key and isinstance(kept.get("names"), list):
                return frozenset(kept["names"])
    except (OSError, ValueError, AttributeError):  # absent, unreadable or corrupt: probe again
        pass
    names = _probe_names(items)
    if path is not None:
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
            tmp.write_text(json.dumps({"key": key, "names": sorted(names)}), encoding="utf-8")
            os.replace(tmp, path)  # a concurrent reader sees the old file or the new one
        except OSError:
            pass  # a read-only cache: the next process probes again
    return names


def _probe_names(items: tuple) -> frozenset:
    def takes(options: dict) -> bool:
        try:
            jax.jit(lambda x: x + 1, compiler_options=options)(np.float64(0.0))
        except Exception:  # TypeError (no compiler_options in this jax) or XLA's INVALID_ARGUMENT
            return False
        return True

    if takes(dict(items)):
        return frozenset(dict(items))
    return frozenset(name for name, value in items if takes({name: value}))


class Kernel:
    """A jitted function whose compiled form is shared between processes (module docstring).

    Parameters
    ----------
    fun : callable
        The function (traceable).
    static_argnums : tuple of int
        Its static arguments, as for ``jax.jit``.
    name : str
        The artefact's name.
    cpu_options : dict or None
        XLA options on top of `CPU_COMPILER_OPTIONS` (None: none).

    Raises
    ------
    Nothing on construction; a call raises what ``fun`` raises.
    """

    def __init__(self, fun: Callable, static_argnums: tuple[int, ...], name: str, cpu_options: dict | None = None):
        self.fun = fun
        self.static_argnums = tuple(static_argnums)
        self.name = name
        self.cpu_options = {**CPU_COMPILER_OPTIONS, **(cpu_options or {})}
        for option, value in self.cpu_options.items():
            _OPTION_NAMES.setdefault(option, value)
        self._inline = jax.jit(fun, static_argnums=self.static_argnums)  # inside a trace: no options allowed
        self._loaded: dict[tuple[Path, str], Callable] = {}  # (folder, digest) -> the loaded program
        self._compiled: dict[tuple[Path | None, str], Callable] = {}  # (folder, digest) -> prefetched executable
        self._pending: dict = {}  # (folder, digest) -> the prefetch's future
        self._loading: dict[tuple[Path, str], threading.Lock] = {}  # (folder, digest) -> held while loading
        self._lock = threading.Lock()
        self._top: Callable | None = None  # `_jit`
        functools.update_wrapper(self, fun)

    @property
    def _jit(self) -> Callable:
        """The top-level jit with the XLA options, made at the first call (the backend is known
        then), once: threads calling at once share one jit, so its compile too."""
        with self._lock:
            if self._top is None:
                self._top = jax.jit(self.fun, static_argnums=self.static_argnums, **self._options())
            return self._top

    def _options(self) -> dict:
        """``jax.jit``'s keyword for the XLA options: none off the CPU, or where this jax or XLA
        does not take them (an older jax has no ``compiler_options`` keyword at all). Every jit
        of a kernel's program is made with these, so on the CPU LAPACK is made ready here too,
        before the program is lowered (`load_scipy_lapack`; an export does it before exporting)."""
        if jax.default_backend() != "cpu":
            return {}
        load_scipy_lapack()
        if not _options_supported(tuple(sorted(self.cpu_options.items()))):
            return {}
        return {"compiler_options": dict(self.cpu_options)}

    def _load(self, exported: _export.Exported) -> Callable:
        """The jitted exported program, named after the kernel (profiles and `jax.monitoring` say which)."""

        def run(*leaves):
            return exported.call(*leaves)

        run.__name__ = run.__qualname__ = self.name.rsplit(".", 1)[-1]
        return jax.jit(run, **self._options())

    def _split(self, args):
        statics = tuple(args[i] for i in self.static_argnums)
        dynamic = tuple(a for i, a in enumerate(args) if i not in self.static_argnums)
        return statics, dynamic

    def _bound(self, statics, tree):
        """``fun`` of the flat dynamic leaves: the exported calling convention is a flat list of arrays."""

        def bound(*leaves):
            dynamic = jax.tree.unflatten(tree, leaves)
            given, st = iter(dynamic), iter(statics)
            n = len(statics) + len(dynamic)
            return self.fun(*(next(st) if i in self.static_argnums else next(given) for i in range(n)))

        bound.__name__, bound.__qualname__ = self.fun.__name__, self.fun.__qualname__  # for profiles
        return bound

    def key(self, args) -> dict:
        """The full artefact key of a call with ``args`` (signature and environment)."""
        statics, dynamic = self._split(args)
        return self._key(statics, *jax.tree.flatten(dynamic))

    def _key(self, statics, leaves, tree) -> dict:
        return {
            "kernel": self.name,
            "statics": repr(statics),
            "tree": str(tree),
            "leaves": [_leaf_spec(x) for x in leaves],
            **environment_key(),
        }

    def _signature(self, args):
        """(statics, flat dynamic leaves, their tree, the key as JSON text, its digest)."""
        statics, dynamic = self._split(args)
        leaves, tree = jax.tree.flatten(dynamic)
        text = json.dumps(self._key(statics, leaves, tree), sort_keys=True)
        return statics, leaves, tree, text, hashlib.sha256(text.encode()).hexdigest()[:32]

    def _program(self, folder: Path, statics, leaves, tree, text: str, digest: str) -> Callable:
        """The loaded program of this signature: from memory, from its artefact, or exported now.

        Threads that ask for one signature at once load or export it once: the others wait for it
        (two exports would also be two programs, each compiled on its own)."""
        slot = (folder, digest)
        call = self._loaded.get(slot)
        if call is None:
            with self._lock:
                loading = self._loading.setdefault(slot, threading.Lock())
            with loading:
                call = self._loaded.get(slot)
                if call is None:
                    if jax.default_backend() == "cpu":
                        load_scipy_lapack()  # before an export lowers the program: see _lapack
                    path = folder / f"{self.name}-{digest}.jaxexport"
                    exported = read_artefact(path, text)
                    if exported is None:
                        exported = _export.export(jax.jit(self._bound(statics, tree)))(*leaves)
                        write_artefact(path, text, exported)
                    call = self._loaded[slot] = self._load(exported)
        return call

    def prefetch(self, *args, priority: int = 0) -> concurrent.futures.Future | None:
        """Make the compiled program of a call with ``args`` on a background thread, so that it is
        ready (or under way) when the call comes; any array may be given as a `jax.ShapeDtypeStruct`
        (`spec`). Jobs run by ``priority`` (smaller first), then in the order asked. Export,
        artefact and XLA compile are those of the call itself, so its result is the same; a
        prefetch that fails leaves no trace, and the call then does its own work. A call that
        comes before its prefetch has started cancels it and does the work itself.

        Returns the job's future (done when the program is ready, or the prefetch gave up), or
        None where there is nothing to do: inside a trace, or the program is ready already.
        """
        if not _trace_state_clean():
            return None
        folder = kernel_cache_dir()
        statics, leaves, tree, text, digest = self._signature(args)
        slot = (folder, digest)
        with self._lock:
            if slot in self._compiled:
                return None
            if slot not in self._pending:
                job = functools.partial(self._compile, slot, statics, leaves, tree, text)
                self._pending[slot] = _PREFETCHER.submit(priority, job)
            return self._pending[slot]

    def _compile(self, slot, statics, leaves, tree, text: str) -> None:
        folder, digest = slot
        specs = [spec(x) for x in leaves]
        try:
            if folder is None:
                jitted = jax.jit(self._bound(statics, tree), **self._options())
            else:
                jitted = self._program(folder, statics, leaves, tree, text, digest)
            self._compiled[slot] = jitted.lower(*specs).compile()
        except Exception:  # the call itself will do the work again and report what fails
            pass

    def __call__(self, *args, **kwargs):
        if kwargs:  # keyword arguments by position: one signature however the call spells them
            args = inspect.signature(self.fun).bind(*args, **kwargs).args
        folder = kernel_cache_dir()
        if not outside_trace(args):
            return self._inline(*args)
        if folder is None and not self._pending and not self._compiled:
            return self._jit(*args)
        statics, leaves, tree, text, digest = self._signature(args)
        slot = (folder, digest)
        with self._lock:
            pending = self._pending.get(slot)
        if pending is not None:
            if not pending.cancel():
                pending.exception()  # the prefetch of this very call is under way: wait for it
            with self._lock:  # only once it is done, so a thread arriving meanwhile waits too
                if self._pending.get(slot) is pending:
                    del self._pending[slot]
        compiled = self._compiled.get(slot)
        if compiled is not None:
            try:
                return compiled(*leaves)
            except ValueError:  # arguments committed to another device than the prefetch's: jit's own path
                pass
        if folder is None:
            return self._jit(*args)
        return self._program(folder, statics, leaves, tree, text, digest)(*map(_uncommitted, leaves))


def kernel(
    fun: Callable | None = None,
    *,
    static_argnums: tuple[int, ...] = (),
    name: str | None = None,
    cpu_options: dict | None = None,
):
    """Decorator: ``fun`` as a `Kernel` (``jax.jit`` with artefacts shared between processes);
    ``cpu_options`` are XLA options on top of `CPU_COMPILER_OPTIONS` for the CPU backend.

    Parameters
    ----------
    fun : callable or None
        The function (None: the decorator with these options).
    static_argnums : tuple of int
        As for ``jax.jit`` (default ()).
    name : str or None
        The artefact's name (None: ``fun``'s qualified name).
    cpu_options : dict or None
        As above.

    Returns
    -------
    Kernel or callable
        The kernel, or a decorator making one.

    Raises
    ------
    Nothing.
    """

    def wrap(f):
        name_ = name or f"{f.__module__}.{f.__qualname__}".replace("<", "").replace(">", "")
        return Kernel(f, static_argnums, name_, cpu_options)

    return wrap if fun is None else wrap(fun)
