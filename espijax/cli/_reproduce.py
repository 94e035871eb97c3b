"""``espijax reproduce``: the thesis's figures and tables, and the new studies, into ``report.md``."""

from __future__ import annotations

import shlex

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
    opt.add_format_option(rp)
    opt.add_progress_option(rp)
    rp.set_defaults(func=run)


def run(args) -> int:
    out = opt.output_folder("--out", str(opt.new_folder("out/reproduce")) if args.out is None else args.out)
    # the command as it ran, rebuilt from its options (the report's header)
    words = ["espijax", "reproduce", *(["--quick"] if args.quick else []), "--out", str(out)]
    command = shlex.join(words + (["--figure-format", args.format] if args.format != "png" else []))
    say = progress_printer(opt.progress_enabled(args))
    print(reproduce(out, args.quick, progress=say, command=command, fmt=args.format))
    return 0
