"""The kernel artefact's file format: one line of key, one line of metadata JSON, StableHLO bytecode.

`read_artefact` returns the `jax.export.Exported` of a file whose key line is the caller's key
(None for a missing or stale one; a corrupt one gives one warning line on stderr, then None, and
is rebuilt); `write_artefact` writes one atomically (`write_atomic`, the
one atomic writer of every file espijax writes). The pytree definitions of the arguments and
results are kept as JSON (`_encode_tree`), so only espijax's own NamedTuples are ever looked up.
"""

from __future__ import annotations

import contextlib
import importlib
import json
import os
import sys
import tempfile
from pathlib import Path

import jax
import numpy as np
from jax import export as _export

__all__ = ["read_artefact", "write_artefact", "write_atomic"]


def _encode_tree(t) -> object:
    """A `PyTreeDef` as JSON: ``"*"`` a leaf, null None, tuples, lists, dicts and espijax NamedTuples."""
    data = t.node_data()
    if data is None:
        return "*"
    typ, aux = data
    kids = [_encode_tree(c) for c in t.children()]
    if typ is type(None):
        return None
    if typ in (tuple, list):
        return {typ.__name__: kids}
    if typ is dict:
        return {"dict": [list(aux), kids]}
    if issubclass(typ, tuple) and hasattr(typ, "_fields") and typ.__module__.startswith("espijax."):
        return {"namedtuple": f"{typ.__module__}:{typ.__qualname__}", "children": kids}
    raise TypeError(f"a kernel cannot serialise a {typ.__name__} node")


def _decode_tree(j):
    """The `PyTreeDef` of `_encode_tree`'s JSON (only espijax classes are looked up)."""

    def example(j):
        if j == "*":
            return 0
        if j is None:
            return None
        if "tuple" in j or "list" in j:
            kind = tuple if "tuple" in j else list
            return kind(example(k) for k in j[kind.__name__])
        if "dict" in j:
            keys, kids = j["dict"]
            return {k: example(v) for k, v in zip(keys, kids, strict=True)}
        module, qualname = j["namedtuple"].split(":")
        if not module.startswith("espijax."):
            raise ValueError(f"not an espijax type: {module}")
        cls = importlib.import_module(module)
        for part in qualname.split("."):
            cls = getattr(cls, part)
        return cls(*(example(k) for k in j["children"]))

    return jax.tree.structure(example(j))


def _encode(exported: _export.Exported) -> bytes | None:
    """The exported program as ``metadata JSON line + StableHLO bytecode``; None where it cannot be
    (shardings, effects or safety-check exceptions, which the kernels never have)."""
    e = exported
    plain = (
        not any(x is not None for x in (*e._in_named_shardings, *e._out_named_shardings))
        and not any(x is not None for x in (*e.in_shardings_hlo, *e.out_shardings_hlo))
        and not (e.ordered_effects or e.unordered_effects or e.disabled_safety_checks)
    )
    if not plain:
        return None
    try:
        trees = _encode_tree(e.in_tree), _encode_tree(e.out_tree)
    except TypeError:  # a pytree node this format does not carry: run, but keep no artefact
        return None
    avals = lambda avs: [[list(a.shape), str(a.dtype), bool(a.weak_type)] for a in avs]  # noqa: E731
    meta = {
        "fun_name": e.fun_name,
        "in_tree": trees[0],
        "out_tree": trees[1],
        "in_avals": avals(e.in_avals),
        "out_avals": avals(e.out_avals),
        "has_named_shardings": bool(e._has_named_shardings),
        "nr_devices": e.nr_devices,
        "platforms": list(e.platforms),
        "calling_convention_version": e.calling_convention_version,
        "module_kept_var_idx": list(e.module_kept_var_idx),
        "uses_global_constants": bool(e.uses_global_constants),
    }
    return json.dumps(meta).encode() + b"\n" + bytes(e.mlir_module_serialized)


def _decode(blob: bytes) -> _export.Exported:
    """The inverse of `_encode` (raises on anything malformed)."""
    line, sep, module = blob.partition(b"\n")
    if not sep or not module:
        raise ValueError("truncated")
    m = json.loads(line)
    avals = lambda avs: tuple(jax.core.ShapedArray(tuple(s), np.dtype(d), weak_type=w) for s, d, w in avs)  # noqa: E731
    n_in, n_out = len(m["in_avals"]), len(m["out_avals"])
    return _export.Exported(
        fun_name=m["fun_name"],
        in_tree=_decode_tree(m["in_tree"]),
        in_avals=avals(m["in_avals"]),
        out_tree=_decode_tree(m["out_tree"]),
        out_avals=avals(m["out_avals"]),
        _has_named_shardings=m["has_named_shardings"],
        _in_named_shardings=(None,) * n_in,
        _out_named_shardings=(None,) * n_out,
        in_shardings_hlo=(None,) * n_in,
        out_shardings_hlo=(None,) * n_out,
        nr_devices=m["nr_devices"],
        platforms=tuple(m["platforms"]),
        ordered_effects=(),
        unordered_effects=(),
        disabled_safety_checks=(),
        mlir_module_serialized=module,
        calling_convention_version=m["calling_convention_version"],
        module_kept_var_idx=tuple(m["module_kept_var_idx"]),
        uses_global_constants=m["uses_global_constants"],
        _get_vjp=None,
    )


def read_artefact(path: Path, key_text: str):
    """The artefact at ``path`` if it is there and its key is ``key_text``; None otherwise.

    A file that cannot be read or decoded is corrupt: one warning line, then None (rebuilt).
    """
    try:
        blob = path.read_bytes()
    except FileNotFoundError:
        return None
    except OSError as exc:
        print(f"espijax: warning: kernel artefact {path} cannot be read ({exc}); rebuilding it", file=sys.stderr)
        return None
    header, _, body = blob.partition(b"\n")
    if header.decode(errors="replace") != key_text:
        try:
            json.loads(header)
        except ValueError:
            print(f"espijax: warning: kernel artefact {path} is corrupt (no key); rebuilding it", file=sys.stderr)
            return None
        return None  # stale: written under another key, never used
    try:
        return _decode(body)
    except Exception as exc:  # anything malformed is a corrupt file
        reason = (str(exc).splitlines() or [type(exc).__name__])[0][:120]
        print(f"espijax: warning: kernel artefact {path} is corrupt ({reason}); rebuilding it", file=sys.stderr)
        return None


def write_atomic(path, data: bytes | str) -> None:
    """Write ``data`` (text as UTF-8) to ``path`` atomically: into a temporary file beside it, flushed
    and fsynced, then renamed over ``path``, so a reader (or a failure: a full disk, a quota) sees the
    old file or the new one, never half of one. `OSError` on failure, the temporary file removed."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name[:100]}.tmp-")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data.encode() if isinstance(data, str) else data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def write_artefact(path: Path, key_text: str, exported: _export.Exported) -> None:
    """Atomically write the artefact (a concurrent reader sees the old file or the new one, never half)."""
    body = _encode(exported)
    if body is None:
        return
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        write_atomic(path, key_text.encode() + b"\n" + body)
    except OSError as exc:  # a read-only cache costs speed, not correctness
        print(f"espijax: warning: cannot write kernel artefact {path} ({exc})", file=sys.stderr)
