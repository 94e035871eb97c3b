"""``espijax reproduce``: the thesis's figures and tables, and the new studies, into ``report.md``."""

from __future__ import annotations

from ..studies import reproduce
from . import _options as opt
from ._render import progress_printer


def add_parser(sub) -> None:
    rp = sub.add_parser(
        "reproduce",
        help="the thesis's figures and tables, and new studies -> report.md",
        epilog="example: espijax reproduce --out out --quick",
    )
    rp.add_argument(
        "--out", metavar="DIR", help=f"{opt.OUT_HELP} (default: a new folder out/reproduce, out/reproduce-2, ...)"
    )
    rp.add_argument(
        "--quick", action="store_true", help="8 starts per variant and coarse grids (default: 256 starts, fine grids)"
    )
    opt.add_progress_option(rp)
    rp.set_defaults(func=run)


def run(args) -> int:
    out = opt.output_folder("--out", str(opt.new_folder("out/reproduce")) if args.out is None else args.out)
    print(reproduce(out, args.quick, progress=progress_printer(opt.progress_enabled(args))))
    return 0
