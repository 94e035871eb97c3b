"""What every study shares: its result (`Artifact`), the run's context with the optima, tables."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from .._plot import rational_phase_deg
from .._plot import save as _save_figure
from ..model import Controller, Variant, Weight, from_thesis, thesis_vector
from ..tuning import VariantResult, optimize

#: starts per variant of a quick run (the test suite's optimize() shape: quick runs reuse its compilation)
QUICK_STARTS = 8
#: starts per variant of a full run
FULL_STARTS = 256
#: the line a quick run writes on each of its figures
QUICK_STAMP = f"quick mode: coarse grids, {QUICK_STARTS} starts per variant (espijax reproduce --quick)"


@dataclasses.dataclass
class Artifact:
    """What one study wrote: figure files (none where its context writes no figures), a markdown
    table (several separated by blank lines), and a one-line summary.

    ``captions``: a figure's caption by its file stem (``fig3_1_plant_bode``), one per figure
    the study draws, written even where its context writes no figures; ``table_captions``: one
    per table of ``table``, in order; ``data``: the study's numbers (the plotted arrays where a
    test checks a figure's content).

    Parameters
    ----------
    name : str
        The study's name (its key in `STUDIES`).
    title : str
        Its section title in report.md.
    figures : list of pathlib.Path
        The figure files it wrote.
    table : str
        Its markdown table(s).
    summary : str
        One line (default "").
    data : dict
        Its numbers (default empty).
    captions : dict of str to str
        A caption per figure, by file stem (default empty).
    table_captions : list of str
        A caption per table, in order (default empty).

    Raises
    ------
    Nothing.
    """

    name: str
    title: str
    figures: list[Path]
    table: str
    summary: str = ""
    data: dict = dataclasses.field(default_factory=dict)
    captions: dict[str, str] = dataclasses.field(default_factory=dict)
    table_captions: list[str] = dataclasses.field(default_factory=list)


@dataclasses.dataclass
class StudyContext:
    """One reproduction run: quick or full, and the certified optima of ESπ1–4, computed on first use.

    ``figures=False``: the studies compute their tables and data but write no figure files
    (rendering a PNG costs 0.2-1 s, most of a warm quick study's time). ``format``: the figures'
    file format, one of `espijax._plot.FORMATS`. A quick run stamps `QUICK_STAMP` on every figure.

    Parameters
    ----------
    quick : bool
        Coarse grids and few starts (default False).
    figures : bool
        Write figure files (default True).
    format : str
        The figures' file format: "png", "svg" or "pdf" (default "png").
    _optima : dict or None
        The run's certified optima by variant, computed on first use (default None; not for callers).

    Raises
    ------
    InputError
        An unknown format, where a figure is saved.
    """

    quick: bool = False
    figures: bool = True
    format: str = "png"
    _optima: dict[int, VariantResult] | None = dataclasses.field(default=None, repr=False)

    @property
    def starts(self) -> int:
        return QUICK_STARTS if self.quick else FULL_STARTS

    def optima(self) -> dict[int, VariantResult]:
        """Certified optima of ESπ1–4 (thesis set, seed 0) by variant; `RuntimeError` if one is missing."""
        if self._optima is None:
            results = optimize((1, 2, 3, 4), starts=self.starts, seed=0)
            for r in results:
                if r.best is None:
                    raise RuntimeError(f"ESπ{r.variant}: no certified optimum")
            self._optima = {r.variant: r for r in results}
        return self._optima

    def optimum_named(self, variant: int) -> dict:
        """The named thesis parameters of ESπ``variant``'s certified optimum."""
        return self.optima()[variant].best.named


def save(ctx: StudyContext, fig, out: Path, name: str) -> list[Path]:
    """``[out/name.<ctx.format>]`` as written by `espijax._plot.save` (stamped `QUICK_STAMP` in a quick
    run), or ``[]`` where ``ctx.figures`` is False."""
    if not ctx.figures:
        return []
    return [_save_figure(fig, out, name, ctx.format, QUICK_STAMP if ctx.quick else None)]


def model_phase(tf, omega) -> np.ndarray:
    """The continuous phase [deg] of the rational function ``tf`` at ω (n,) rad/s (`rational_phase_deg`)."""
    num, den = tf.coefficients()
    return rational_phase_deg(num, den, omega)


def controller(variant: int, named: dict | None = None) -> Controller:
    """The controller of the thesis set's named parameters (Table 3.4 start where not given).

    Parameters
    ----------
    variant : int
        The ESπ variant 0..4.
    named : dict or None
        Thesis-set parameters by name (X or Km, m as m/M); None: the Table 3.4 start.

    Returns
    -------
    Controller
        The physical parameters by the thesis's rules (3.26)–(3.31).

    Raises
    ------
    InputError
        An unknown name for the variant.
    """
    return from_thesis(variant, thesis_vector(variant, named or {}))


def label(variant: int, named: dict) -> str:
    """``ESπ2 (X=2.719, m/M=0.3909)``."""
    parts = [f"{'m/M' if k == 'm' else k}={v:.4g}" for k, v in named.items()]
    return Variant(variant).label + (" (" + ", ".join(parts) + ")" if parts else "")


def markdown(header: list[str], rows: list[list]) -> str:
    """A markdown table; floats to 6 digits, ``|`` inside a cell escaped."""

    def cell(v):
        if isinstance(v, float):
            return "inf" if math.isinf(v) else f"{v:.6g}"
        return str(v).replace("|", "\\|")

    lines = ["| " + " | ".join(cell(h) for h in header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(cell(v) for v in r) + " |" for r in rows]
    return "\n".join(lines)


def weighted_noise(fr: dict, w, weight: Weight = Weight()):
    """``w_N N`` at ω from the responses ``fr`` of `frequency_responses`, ``w_N = K_N/(s + ω_c)³``."""
    return weight.KN / (1j * w + weight.wc) ** 3 * np.asarray(fr["N"])
