"""espijax: differentiable frequency-domain tuning of ESπ impedance controllers.

Importing espijax enables float64 in JAX (``jax_enable_x64``).
"""

import jax as _jax

_jax.config.update("jax_enable_x64", True)

from ._analysis import (  # noqa: E402
    CONSTRAINT_INTERVAL,
    THESIS_GRID,
    Poles,
    closed_loop_poles,
    freqresp,
    frequency_responses,
    impedance_margin_continuous,
    impedance_margin_grid,
    impedance_ratio_db,
    objective,
    sensitivity_peaks,
)
from ._evaluate import Evaluation, evaluate  # noqa: E402
from ._model import (  # noqa: E402
    LENGTH,
    ClosedLoop,
    Controller,
    Plant,
    Rational,
    Reference,
    Variant,
    Weight,
    closed_loop,
    controller_terms,
    objective_row,
    transfer_functions,
)
from ._optimize import (  # noqa: E402
    Certificate,
    LocalCheck,
    OptimizeConfig,
    Optimum,
    SolverState,
    VariantResult,
    certify,
    local_check,
    make_solver,
    optimize,
    sample_starts,
)
from ._params import (  # noqa: E402
    FREE_NAMES,
    START,
    TABLE_4_1,
    THESIS_NAMES,
    default_deta,
    default_dq,
    free_controller,
    from_thesis,
    thesis_vector,
)
from ._peak import Peak, hinf_norm, is_hurwitz, peak_gain  # noqa: E402
from ._surrogate import (  # noqa: E402
    Problem,
    SurrogateConfig,
    controller_from_z,
    exact_objective,
    grid_margin,
    soft_margin,
    soft_objective,
    surrogate,
)

__version__ = "0.1.0"

__all__ = [
    "CONSTRAINT_INTERVAL",
    "FREE_NAMES",
    "LENGTH",
    "START",
    "TABLE_4_1",
    "THESIS_GRID",
    "THESIS_NAMES",
    "ClosedLoop",
    "Controller",
    "Evaluation",
    "Peak",
    "Plant",
    "Poles",
    "Rational",
    "Reference",
    "Variant",
    "Weight",
    "closed_loop",
    "closed_loop_poles",
    "controller_terms",
    "default_deta",
    "default_dq",
    "evaluate",
    "free_controller",
    "freqresp",
    "frequency_responses",
    "from_thesis",
    "hinf_norm",
    "impedance_margin_continuous",
    "impedance_margin_grid",
    "impedance_ratio_db",
    "is_hurwitz",
    "objective",
    "objective_row",
    "peak_gain",
    "sensitivity_peaks",
    "thesis_vector",
    "transfer_functions",
    "Certificate",
    "LocalCheck",
    "OptimizeConfig",
    "Optimum",
    "SolverState",
    "VariantResult",
    "certify",
    "local_check",
    "make_solver",
    "optimize",
    "sample_starts",
    "Problem",
    "SurrogateConfig",
    "controller_from_z",
    "exact_objective",
    "grid_margin",
    "surrogate",
    "soft_margin",
    "soft_objective",
]
