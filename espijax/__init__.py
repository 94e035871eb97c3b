"""espijax: differentiable frequency-domain tuning of ESπ impedance controllers.

Importing espijax enables float64 in JAX (``jax_enable_x64``). The public surface
is every stage's ``__all__``, re-exported here in stage order (ARCHITECTURE.md):
model → response → tuning (and proof, independent of JAX) → robust/sweep/testbed → studies; `espijax.cli` is the
command line.
"""

import jax as _jax

_jax.config.update("jax_enable_x64", True)

# ruff: noqa: E402, F403 - the star imports re-export each stage's __all__, its one list of public names
from . import (
    _aot,
    _config,
    _design_sweep,
    _errors,
    _json,
    _robust,
    _sweep,
    design,
    identification,
    model,
    proof,
    response,
    studies,
    testbed,
    tuning,
)
from ._aot import *
from ._config import *
from ._design_sweep import *
from ._errors import *
from ._json import *
from ._robust import *
from ._sweep import *
from ._version import __version__
from .design import *
from .identification import *
from .model import *
from .proof import *
from .response import *
from .studies import *
from .testbed import *
from .tuning import *

__all__ = [
    *_errors.__all__,
    *_aot.__all__,
    *_json.__all__,
    *_config.__all__,
    *model.__all__,
    *response.__all__,
    *tuning.__all__,
    *design.__all__,
    *proof.__all__,
    *_robust.__all__,
    *_sweep.__all__,
    *_design_sweep.__all__,
    *testbed.__all__,
    *identification.__all__,
    *studies.__all__,
    "__version__",
]
