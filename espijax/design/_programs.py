"""A design problem's compiled programs, shared by every problem of the same content.

A problem is static structure: its programs bake the plant's polynomials, the blocks, the goals and
their grids in as constants. `problem_program` compiles one program per (function, problem content),
not per problem object: two problems built alike (the same file read twice, a registry case built in
two tests, a CLI run after an in-process one) share it, in memory and, through `espijax._aot.kernel`,
across processes. The content is `content_key`: every field of the problem, recursively, as exact
plain data (floats by their round-trip ``repr``, arrays element by element, each object by its class's
qualified name). A problem holding something that is not plain data (a `RationalBlock` made from a
Python function) has no content key; its programs are then compiled per object and never written to
disk, as no later process could tell whether its function is the same.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
from collections.abc import Callable

import jax
import numpy as np

from .._aot import Kernel

__all__ = ["content_key", "problem_program"]


class _Unkeyable(Exception):
    """A value that is not plain data (a function): the problem has no content key."""


def _plain(x) -> object:
    """x as nested tuples of str, int, bool, None and float ``repr`` strings (exact), or `_Unkeyable`."""
    if x is None or isinstance(x, bool | int | str):
        return x
    if isinstance(x, float | np.floating):
        return repr(float(x))
    if isinstance(x, np.ndarray):
        return ("ndarray", str(x.dtype), x.shape, tuple(_plain(v) for v in x.reshape(-1).tolist()))
    if isinstance(x, tuple | list):
        kind = type(x).__qualname__ if hasattr(x, "_fields") else type(x).__name__
        return (kind, *(_plain(v) for v in x))
    if isinstance(x, dict):
        return ("dict", *((_plain(k), _plain(v)) for k, v in sorted(x.items(), key=lambda kv: repr(kv[0]))))
    content = getattr(x, "content", None)  # a block that says what defines it (a RationalBlock's source)
    if callable(content) and not isinstance(x, type):
        c = content()
        if c is None:
            raise _Unkeyable(type(x).__qualname__)
        return (f"{type(x).__module__}.{type(x).__qualname__}", _plain(c))
    if callable(x) or not type(x).__module__.startswith("espijax."):
        raise _Unkeyable(type(x).__qualname__)
    cls = type(x)
    fields = [f.name for f in dataclasses.fields(x)] if dataclasses.is_dataclass(x) else []
    names = fields + sorted(n for n in vars(x) if n not in fields and not n.startswith("_"))  # "_": caches
    return (f"{cls.__module__}.{cls.__qualname__}", *((n, _plain(getattr(x, n))) for n in names))


def content_key(problem) -> str | None:
    """sha256 of the problem's content (module docstring), or None where it holds a function. Kept on the
    problem (it is frozen)."""
    memo = problem.__dict__.get("_content_key", False)
    if memo is False:
        try:
            memo = hashlib.sha256(repr(_plain(problem)).encode()).hexdigest()[:32]
        except _Unkeyable:
            memo = None
        object.__setattr__(problem, "_content_key", memo)
    return memo


class _Static:
    """The problem as a static argument: equal, hashed and written by its content key, so the programs
    of equal problems are one (in jit's cache and in the artefact's key)."""

    __slots__ = ("key", "problem")

    def __init__(self, problem, key: str):
        self.problem, self.key = problem, key

    def __hash__(self) -> int:
        return hash(self.key)

    def __eq__(self, other) -> bool:
        return isinstance(other, _Static) and other.key == self.key

    def __repr__(self) -> str:
        return f"DesignProblem<{self.key}>"


_KERNELS: dict[str, Kernel] = {}


def _kernel(fun: Callable) -> Kernel:
    name = f"{fun.__module__}.{fun.__qualname__}"
    k = _KERNELS.get(name)
    if k is None:
        k = _KERNELS[name] = Kernel(lambda static, extra, *args: fun(static.problem, *extra, *args), (0, 1), name)
    return k


def problem_program(problem, fun: Callable, static: tuple = ()) -> Callable:
    """``fun(problem, *static, *arrays)`` compiled: one program per (``fun``, problem content, ``static``)
    (module docstring).

    Parameters
    ----------
    problem : DesignProblem
        The problem (static: baked into the program).
    fun : callable
        A module-level function ``(problem, *static, *arrays) -> pytree of arrays`` (its qualified name names
        the program, so a lambda or a nested function is refused).
    static : tuple
        Further static arguments, plain hashable data whose ``repr`` is exact (e.g. an active set's specs)
        (default none).

    Returns
    -------
    callable
        ``(*arrays) -> pytree``.

    Raises
    ------
    ValueError
        ``fun`` is not a module-level function (a programming error, not user input).
    """
    if "<" in fun.__qualname__:
        raise ValueError(f"problem_program: {fun.__qualname__} must be a module-level function")
    key = content_key(problem)
    if key is not None:
        return functools.partial(_kernel(fun), _Static(problem, key), tuple(static))
    programs = problem.__dict__.setdefault("_programs", {})  # no content key: this object's own programs
    slot = (f"{fun.__module__}.{fun.__qualname__}", tuple(static))
    if slot not in programs:
        programs[slot] = jax.jit(functools.partial(fun, problem, *static))
    return programs[slot]
