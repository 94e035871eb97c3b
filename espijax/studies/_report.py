"""The study registry and the report: ``espijax reproduce`` and ``experiments/<study>.py``."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path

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
    """``out/<name>.md``: the study's title, table and summary."""
    path = out / f"{a.name}.md"
    path.write_text(f"## {a.title}\n\n{a.table}\n\n{a.summary}\n")
    return path


def reproduce(
    out: Path,
    quick: bool,
    names: list[str] | None = None,
    progress: Callable[[str], None] | None = None,
    context: StudyContext | None = None,
) -> Path:
    """Run every study (or ``names``) and write ``out/report.md`` with the figures and tables embedded.

    ``context`` shares the optima with earlier studies of the same run (default: a new one).
    """
    ctx = context or StudyContext(quick)
    p, r, w = Plant(), Reference(), Weight()
    out.mkdir(parents=True, exist_ok=True)
    parts = [
        "# espijax: reproduction of the thesis's analysis\n",
        f"Mode: {'quick' if quick else 'full'}; figures and tables written by `espijax reproduce`.\n",
        f"Problem: the thesis's, plant M={p.M:g}, B={p.B:g}, K={p.K:g}; ESπV Kv={r.Kv:g}, ζ={r.zeta:g}; "
        f"w_N = {w.KN:g}/(s+{w.wc:g})³; band ±6 dB; thesis parameter set; SISO noise model (3.19), "
        f"optima from {ctx.starts} starts per variant, seed 0.\n",
    ]
    for name in names or list(STUDIES):
        if progress:
            progress(f"study {name}")
        a = STUDIES[name](ctx, out)
        write_artifact(a, out)
        parts.append(f"## {a.title}\n")
        parts += [f"![{p.stem}]({p.name})\n" for p in a.figures]
        parts.append(a.table + "\n")
        if a.summary:
            parts.append(a.summary + "\n")
    report = out / "report.md"
    report.write_text("\n".join(parts))
    return report


def run_study(name: str, argv: list[str] | None = None) -> int:
    """Entry point of ``experiments/<name>.py [--out DIR] [--quick]``: one study, its files listed."""
    ap = argparse.ArgumentParser(description=STUDIES[name].__doc__.splitlines()[0])
    ap.add_argument("--out", default="out", help="output folder (default ./out)")
    ap.add_argument("--quick", action="store_true", help="small grids and few starts (seconds)")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    a = STUDIES[name](StudyContext(args.quick), out)
    md = write_artifact(a, out)
    print("\n".join(str(p) for p in [*a.figures, md]))
    return 0
