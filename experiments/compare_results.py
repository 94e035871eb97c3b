"""Compare two result files of espijax field by field: are they the same numbers, bit for bit?

    python experiments/compare_results.py A.json B.json [--ignore seconds] [--show 12]

Walks both JSON documents (any verb's ``--json`` output or ``--out`` file) and reports every
path where they differ: a number that is not the same float, a string, a missing key, a list
of another length. Keys named by ``--ignore`` (default: ``seconds``, the wall times) are left
out at every depth. Exit code 0 when the files are identical, 1 when they differ, 2 when a
file cannot be read as JSON.

A line-based comparison (``diff <(grep -v seconds A) <(grep -v seconds B)``) is no check at all
here: espijax prints its JSON on one line, so such a filter removes everything and compares two
empty texts.
"""

from __future__ import annotations

import argparse
import json
import math
import sys


def differences(a, b, ignore: frozenset = frozenset({"seconds"}), path: str = "") -> list[tuple[str, object, object]]:
    """``(path, value in a, value in b)`` for every leaf where the documents differ (`_same`)."""
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for key in sorted((set(a) | set(b)) - ignore):
            out += differences(a.get(key, _MISSING), b.get(key, _MISSING), ignore, f"{path}.{key}")
        return out
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        return [d for i, (x, y) in enumerate(zip(a, b, strict=True)) for d in differences(x, y, ignore, f"{path}[{i}]")]
    return [] if type(a) is type(b) and _same(a, b) else [(path or "(top)", a, b)]


def _same(a, b) -> bool:
    """Equal, and for floats the same bits: NaN equals NaN, 0.0 is not -0.0 (they print apart)."""
    if isinstance(a, float):
        if math.isnan(a) or math.isnan(b):
            return math.isnan(a) and math.isnan(b)
        return a == b and math.copysign(1.0, a) == math.copysign(1.0, b)
    return a == b


class _Missing:
    def __repr__(self) -> str:
        return "<missing>"


_MISSING = _Missing()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("a")
    ap.add_argument("b")
    ap.add_argument("--ignore", nargs="*", default=["seconds"], help="keys left out at every depth")
    ap.add_argument("--show", type=int, default=12, help="differences printed")
    args = ap.parse_args(argv)
    docs = []
    for name in (args.a, args.b):
        try:
            with open(name, encoding="utf-8") as f:
                docs.append(json.load(f))
        except (OSError, ValueError) as e:
            print(f"compare_results: error: {name}: {e}", file=sys.stderr)
            return 2
    found = differences(*docs, ignore=frozenset(args.ignore))
    if not found:
        print("identical")
        return 0
    print(f"{len(found)} differences")
    for path, x, y in found[: args.show]:
        print(f"  {path}: {x!r} | {y!r}")
    return 1


if __name__ == "__main__":
    sys.exit(main())
