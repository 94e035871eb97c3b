"""The API reference is the docstrings: every public callable documents its arguments, returns and errors.

The convention (numpy style, the one scientific Python reads): a ``Parameters`` section with an entry
``name : type`` for every named argument (of a class: of its constructor), a ``Returns`` section unless
the function returns None, and a ``Raises`` section (what it raises, or that it raises nothing of its
own), each header underlined with dashes::

    Parameters
    ----------
    variants : sequence of int
        ...

Public: every name in ``espijax.__all__`` and in each subpackage's ``__all__``. `PENDING` lists the
callables not documented yet; each must still fail the check (the list only shrinks: a callable that
is documented must leave it), and every other callable must pass.
"""

import enum
import importlib
import inspect
import re
from pathlib import Path

import pytest

import espijax

SUBPACKAGES = ("model", "response", "tuning", "design", "proof", "testbed", "identification", "studies", "cli")
PENDING_FILE = Path(__file__).with_name("api_docs_pending.txt")
PENDING = frozenset(PENDING_FILE.read_text(encoding="utf-8").split())


def public_callables() -> dict[str, object]:
    """Every public callable once, by its first public name (``espijax.X``, else ``espijax.stage.X``)."""
    seen, out = set(), {}
    modules = [("", espijax)] + [(s + ".", importlib.import_module(f"espijax.{s}")) for s in SUBPACKAGES]
    for prefix, module in modules:
        for name in module.__all__:
            obj = getattr(module, name)
            if callable(obj) and id(obj) not in seen:
                seen.add(id(obj))
                out[prefix + name] = obj
    return out


def _sections(doc: str) -> dict[str, str]:
    """The numpy-style sections of ``doc``: header -> body."""
    parts = re.split(r"^([A-Z][a-z]+)\n-{3,}\n", doc, flags=re.M)
    return {parts[i]: parts[i + 1] for i in range(1, len(parts) - 1, 2)}


def _signature(obj):
    try:
        return inspect.signature(obj)
    except (TypeError, ValueError):
        return None


def problems(obj) -> list[str]:
    """What the docstring of ``obj`` lacks under the convention (module docstring); [] when complete."""
    doc = inspect.getdoc(obj) or ""
    if not doc:
        return ["no docstring"]
    sections = _sections(doc)
    out = []
    sig = _signature(obj)
    names = (
        []
        if sig is None
        else [p.name for p in sig.parameters.values() if p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)]
    )
    if inspect.isclass(obj) and issubclass(obj, (BaseException, enum.Enum)):
        names = []  # an exception takes its message; an enum its value
    if names:
        entries = set(re.findall(r"^([\w, *]+?) ?:", sections.get("Parameters", ""), flags=re.M))
        documented = {n.strip(" *") for e in entries for n in e.split(",")}
        out += [f"parameter {n!r} not documented" for n in names if n not in documented]
    returns_none = sig is not None and sig.return_annotation in (None, "None")
    if not inspect.isclass(obj) and not returns_none and "Returns" not in sections and "Yields" not in sections:
        out.append("no Returns section")
    if "Raises" not in sections and not (inspect.isclass(obj) and issubclass(obj, BaseException)):
        out.append("no Raises section")  # an exception is what is raised
    return out


CALLABLES = public_callables()


def test_pending_names_are_public_callables():
    assert PENDING <= set(CALLABLES), sorted(PENDING - set(CALLABLES))


def test_every_public_callable_documents_its_arguments_returns_and_errors():
    missing = {name: problems(obj) for name, obj in CALLABLES.items() if name not in PENDING}
    missing = {name: p for name, p in missing.items() if p}
    assert not missing, "\n".join(f"{name}: {'; '.join(p)}" for name, p in sorted(missing.items()))


def test_pending_only_shrinks():
    """A pending callable that is documented now must leave `PENDING_FILE`."""
    done = sorted(name for name in PENDING if name in CALLABLES and not problems(CALLABLES[name]))
    assert not done, f"documented now, remove from {PENDING_FILE.name}: {done}"


@pytest.mark.parametrize(
    "doc, ok",
    [
        (
            "f.\n\nParameters\n----------\nx : float\n    x.\n\nReturns\n-------\nfloat\n\nRaises\n------\nInputError",
            True,
        ),
        ("f.\n\nParameters\n----------\ny : float\n\nReturns\n-------\nfloat\n\nRaises\n------\nInputError", False),
        ("f.\n\nParameters\n----------\nx : float\n\nRaises\n------\nInputError", False),
        ("f.\n\nParameters\n----------\nx : float\n\nReturns\n-------\nfloat", False),
        ("f of ``x`` (module docstring).", False),
    ],
)
def test_the_check_itself(doc, ok):
    def f(x: float) -> float:
        return x

    f.__doc__ = doc
    assert (problems(f) == []) is ok, problems(f)


def test_help_of_optimize_is_complete_on_its_own():
    doc = inspect.getdoc(espijax.optimize)
    assert "module docstring" not in doc and not problems(espijax.optimize)
