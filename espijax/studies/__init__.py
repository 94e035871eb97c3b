"""The studies: the thesis's figures and tables and new ones, each a function ``study(ctx, out) -> Artifact``.

One module per study; `StudyContext` computes the certified optima once per
run; `reproduce` writes them all into ``report.md`` (``espijax reproduce``),
`run_study` runs one (``experiments/<study>.py``).
"""

from ._common import FULL_STARTS, QUICK_STARTS, Artifact, StudyContext, controller
from ._report import STUDIES, reproduce, run_study, write_artifact
from ._resonances import HEAVY_MOTOR, detuned_espi4

__all__ = [
    "FULL_STARTS",
    "HEAVY_MOTOR",
    "QUICK_STARTS",
    "STUDIES",
    "Artifact",
    "StudyContext",
    "controller",
    "detuned_espi4",
    "reproduce",
    "run_study",
    "write_artifact",
]
