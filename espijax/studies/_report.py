"""The study registry and the report: ``espijax reproduce`` and ``experiments/<study>.py``."""

from __future__ import annotations

import argparse
import datetime
from collections.abc import Callable
from pathlib import Path

from .._plot import FORMATS, check_format
from .._version import __version__
from ..model import Plant, Reference, Weight
from ._band import fig_band
from ._common import Artifact, StudyContext
from ._comparison import fig_comparison
from ._gap import fig_gap
from ._landscape import fig_landscape
from ._loop_shaping import fig_loop
from ._noise_disturbance import fig_noise_disturbance
from ._plant import fig_plant
from ._pole_zero import fig_pole_zero
from ._reference import fig_reference
from ._resonances import fig_resonances
from ._sensitivity import fig_sensitivity
from ._table41 import fig_table41

#: every study by name, in report order: ``study(ctx, out) -> Artifact``
STUDIES: dict[str, Callable[[StudyContext, Path], Artifact]] = {
    "plant": fig_plant,
    "reference": fig_reference,
    "loop": fig_loop,
    "band": fig_band,
    "noise_disturbance": fig_noise_disturbance,
    "comparison": fig_comparison,
    "resonances": fig_resonances,
    "pole_zero": fig_pole_zero,
    "table41": fig_table41,
    "landscape": fig_landscape,
    "sensitivity": fig_sensitivity,
    "gap": fig_gap,
}


def write_artifact(a: Artifact, out: Path) -> Path:
    """``out/<name>.md``: the study's title, table and summary.

    Parameters
    ----------
    a : Artifact
        What the study wrote.
    out : pathlib.Path
        The folder.

    Returns
    -------
    pathlib.Path
        The markdown file's path.

    Raises
    ------
    OSError
        The file cannot be written.
    """
    path = out / f"{a.name}.md"
    path.write_text(f"## {a.title}\n\n{a.table}\n\n{a.summary}\n")
    return path


def _figure_line(path: Path) -> str:
    """A figure embedded in markdown (an SVG or PNG as an image, a PDF as a link)."""
    return f"[{path.name}]({path.name})\n" if path.suffix == ".pdf" else f"![{path.stem}]({path.name})\n"


def _sections(a: Artifact, counts: list[int]) -> list[str]:
    """One study's section: its figures, each with its caption below, then its tables, each with its caption.

    ``counts``: the running [figure, table] numbers, advanced in place.
    """
    parts = [f"## {a.title}\n"]
    for path in a.figures:
        counts[0] += 1
        parts += [_figure_line(path), f"*Figure {counts[0]}. {a.captions.get(path.stem, a.title)}*\n"]
    tables = [t for t in a.table.split("\n\n") if t.strip()]
    for k, t in enumerate(tables):
        counts[1] += 1
        caption = a.table_captions[k] if k < len(a.table_captions) else a.title
        parts += [t + "\n", f"*Table {counts[1]}. {caption}*\n"]
    if a.summary:
        parts.append(a.summary + "\n")
    return parts


def reproduce(
    out: Path,
    quick: bool,
    names: list[str] | None = None,
    progress: Callable[[str], None] | None = None,
    context: StudyContext | None = None,
    command: str | None = None,
    fmt: str = "png",
) -> Path:
    """Run every study (or ``names``) and write ``out/report.md`` with the figures and tables embedded.

    out: the folder (made if missing); quick: coarse grids and `QUICK_STARTS` starts (every figure
    stamped); names: studies of `STUDIES` (default all); progress: called with one line per study;
    context: shares the optima with earlier studies of the same run (default: a new one, whose
    ``format`` is ``fmt``); command: the command line written into the report's header (default:
    this Python call); fmt: the figures' format, one of `espijax._plot.FORMATS`.

    Returns the report's path. The report opens with the espijax version, the UTC date and the
    command; every figure and every table has a numbered caption below it.
    Raises `InputError` for an unknown ``fmt``.

    Parameters
    ----------
    out : pathlib.Path
        The output folder (made if missing).
    quick : bool
        Coarse grids and `QUICK_STARTS` starts.
    names : list of str or None
        Studies of `STUDIES` (None: all).
    progress : callable or None
        Called with one line per study (None: silent).
    context : StudyContext or None
        Shares the optima with earlier studies of the run (None: a new one).
    command : str or None
        The command written into the report's header (None: this Python call).
    fmt : str
        The figures' format: "png", "svg" or "pdf" (default "png").

    Returns
    -------
    pathlib.Path
        The path of report.md.

    Raises
    ------
    InputError
        An unknown ``fmt`` or study name.
    """
    check_format(fmt)
    ctx = context or StudyContext(quick, format=fmt)
    p, r, w = Plant(), Reference(), Weight()
    out.mkdir(parents=True, exist_ok=True)
    when = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC")
    command = command or f"espijax.reproduce({str(out)!r}, quick={quick})"
    parts = [
        "# espijax: reproduction of the thesis's analysis\n",
        f"espijax {__version__}, {when}; command: `{command}`.\n",
        f"Mode: {'quick (coarse grids, few starts: every figure is stamped)' if quick else 'full'}; "
        "figures and tables written by `espijax reproduce`.\n",
        f"Problem: the thesis's, plant M={p.M:g}, B={p.B:g}, K={p.K:g}; ESπV Kv={r.Kv:g}, ζ={r.zeta:g}; "
        f"w_N = {w.KN:g}/(s+{w.wc:g})³; band ±6 dB; thesis parameter set; SISO noise model (3.19), "
        f"optima from {ctx.starts} starts per variant, seed 0.\n",
    ]
    counts = [0, 0]
    for name in names or list(STUDIES):
        if progress:
            progress(f"study {name}")
        a = STUDIES[name](ctx, out)
        write_artifact(a, out)
        parts += _sections(a, counts)
    report = out / "report.md"
    report.write_text("\n".join(parts))
    return report


def run_study(name: str, argv: list[str] | None = None) -> int:
    """Entry point of ``experiments/<name>.py [--out DIR] [--quick] [--figure-format F]``: one study, its
    files listed.

    Parameters
    ----------
    name : str
        The study, a key of `STUDIES`.
    argv : list of str or None
        The command-line arguments (None: ``sys.argv[1:]``).

    Returns
    -------
    int
        The exit code, 0.

    Raises
    ------
    SystemExit
        Bad arguments (argparse's exit 2).
    """
    ap = argparse.ArgumentParser(description=STUDIES[name].__doc__.splitlines()[0])
    ap.add_argument("--out", default="out", help="output folder (default ./out)")
    ap.add_argument("--quick", action="store_true", help="small grids and few starts (seconds)")
    ap.add_argument(
        "--figure-format", dest="format", choices=FORMATS, default="png", help="figure file format (default png)"
    )
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    a = STUDIES[name](StudyContext(args.quick, format=args.format), out)
    md = write_artifact(a, out)
    print("\n".join(str(p) for p in [*a.figures, md]))
    return 0
