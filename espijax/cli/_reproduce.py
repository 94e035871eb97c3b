"""``espijax reproduce``: the thesis's figures and tables, and the new studies, into ``report.md``."""

from __future__ import annotations

import sys
from pathlib import Path

from ..studies import reproduce
from ._render import progress_printer


def add_parser(sub) -> None:
    rp = sub.add_parser("reproduce", help="the thesis's figures and tables, and new studies -> report.md")
    rp.add_argument("--out", default="out", help="output folder (default ./out)")
    rp.add_argument("--quick", action="store_true", help="few starts, coarse grids")
    rp.set_defaults(func=run)


def run(args) -> int:
    print(reproduce(Path(args.out), args.quick, progress=progress_printer(sys.stderr.isatty())))
    return 0
