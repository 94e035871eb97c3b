"""``espijax verify FILE.json``: re-prove every point of a result file from the file alone.

Exit 0 when every claim is proven, 1 when any is refuted or undecided (each named), 2 for
a file that is not an espijax result: unreadable, or not of its verb's schema (a field of the
wrong type, NaN, a claim a point always carries missing; `espijax.proof._schema`), named by
its path (``variants[1].hinf: a number is needed, got a string``) before any proof work.

A document with nothing to check is never "proven": a file with no reported point is exit 2
(it is not a result verify can read), and a point whose claims are all null (quantities that
do not exist) gets an "undecided" verdict, so exit 1 (the file is well formed, but nothing in
it was proven). Exit 0 needs at least one claim, and every claim, proven.
"""

from __future__ import annotations

from .._errors import InputError
from .._read import read_json
from ..proof import read_points, verify_points
from . import _problem
from ._from import source_path
from ._options import RESULT_FILE
from ._render import print_json, versioned


def add_parser(sub) -> None:
    p = sub.add_parser(
        "verify",
        help="re-prove a result file (optimize, evaluate, sweep JSON) in exact arithmetic",
        epilog="examples: `espijax verify lab/opt` (the result.json that `optimize --out lab/opt` wrote); "
        "`espijax verify t41.json`",
    )
    p.add_argument(
        "file",
        nargs="?",
        help="a JSON file that espijax wrote (optimize/evaluate --json, or --out DIR's DIR/result.json, a sweep's "
        "results.json), or the folder holding it",
    )
    p.add_argument(
        "--from", dest="source", metavar="FILE", help="the same as FILE, as the other verbs spell it (default: none)"
    )
    p.add_argument("--json", action="store_true", help="print JSON instead of text")
    p.set_defaults(func=run)


def run(args) -> int:
    if (args.file is None) == (args.source is None):
        raise InputError("give the result to verify once: FILE or --from FILE")
    given, option = (args.file, "FILE") if args.source is None else (args.source, "--from")
    args.file = source_path(given, option, (RESULT_FILE, "results.json"))
    doc = read_json(args.file, label=args.file)  # read once: a design result or the thesis's
    if isinstance(doc, dict) and doc.get("kind") == "design":
        return _verify_design(args, doc)
    points = read_points(args.file, doc)
    verdicts = verify_points(points)
    failed = [v for v in verdicts if v.status != "proven"]
    labels = len({p.label for p in points})
    if args.json:
        print_json(
            versioned(
                "verify",
                {"file": args.file},
                points=labels,
                claims=len(verdicts),
                proven=len(verdicts) - len(failed),
                verdicts=[v.to_json() for v in verdicts],
            )
        )
    else:
        print(f"verifying {args.file}: every point re-proven from its parameters and the problem in the file")
        for v in verdicts:
            mark = {"proven": "proven   ", "refuted": "REFUTED  ", "undecided": "UNDECIDED"}[v.status]
            print(f"{mark} {v.point}: {v.claim}: {v.detail}")
        print(f"{args.file}: {len(verdicts) - len(failed)} of {len(verdicts)} claims proven on {labels} point(s)")
    return 1 if failed or not verdicts else 0


def _verify_design(args, doc: dict) -> int:
    """A design problem's result: every claim re-proven from the problem tables in the file."""
    verdicts = _problem.verify_design(args.file, doc)
    failed = [v for v in verdicts if v[1] not in ("proven", "unproven")]
    proven = sum(v[1] == "proven" for v in verdicts)
    if not proven:
        raise InputError(f"{args.file}: no claim to prove (a result states stable, certified, values and goals)")
    if args.json:
        rows = [{"claim": c, "status": s, "detail": d} for c, s, d in verdicts]
        print_json(versioned("verify", {"file": args.file}, claims=len(verdicts), proven=proven, verdicts=rows))
    else:
        print(f"verifying {args.file}: the point re-proven from its parameters and the problem tables in the file")
        for c, s, d in verdicts:
            print(f"{s.upper() if s not in ('proven', 'unproven') else s:<9} {c}: {d}")
        print(f"{args.file}: {proven} of {len(verdicts)} claims proven" + (f", {len(failed)} not" if failed else ""))
    return 1 if failed else 0
