"""Stage 3, tuning: the problem, the surrogate and its descent, certificates, polish, local check, results.

Data flow: `make_problems` → `sample_starts` → `surrogate_stage` (or sharded)
→ `certify_batch` → `polish_batch` → `certify_batch` → `local_check` →
`VariantResult`; `run_batch` and `summarise` chain them, `optimize` is the
whole run. `optimum_sensitivity` differentiates a certified optimum.
"""

from ._certify import (
    CERTIFY_CHUNK,
    Certificate,
    certify,
    certify_batch,
    certify_chunk,
    certify_controller,
    plant_certificates,
)
from ._checks import BYTES_PER_START, MAX_BATCH_BYTES, check_memory, check_variants
from ._descent import (
    FREE_BOX,
    LARGE_BATCH_LANES,
    THESIS_BOX,
    OptimizeConfig,
    SolverState,
    make_optimizer,
    make_solver,
    sample_starts,
    start_box,
    surrogate_stage,
)
from ._exact import (
    ROBUST_TAU,
    exact_objective,
    fast_grid_margin,
    grid_margin,
    impedance_db,
    plant_margins,
    plant_objectives,
    polish_log_objective,
)
from ._local import LocalCheck, local_check
from ._polish import PolishState, active_constraints, polish_batch, polish_step, polish_threads, restore
from ._problem import (
    FREE_DIM,
    THESIS_DIM,
    Problem,
    active_mask,
    controller_from_z,
    make_problems,
    over_plants,
    plant_count,
    problem_loop,
    select,
)
from ._reoptimise import Reoptimum, reoptimise, reoptimised
from ._results import Optimum, VariantResult, cluster
from ._run import (
    Candidates,
    optimize,
    prefetch_run,
    run_batch,
    summarise,
)
from ._sensitivity import SENSITIVITY_BASE, SENSITIVITY_PARAMS, optimum_sensitivity
from ._surrogate import (
    CONSTRAINT_GRID,
    OBJECTIVE_GRID,
    SurrogateConfig,
    routh_barrier,
    soft_margin,
    soft_objective,
    surrogate,
)

__all__ = [
    "BYTES_PER_START",
    "CERTIFY_CHUNK",
    "CONSTRAINT_GRID",
    "FREE_BOX",
    "FREE_DIM",
    "LARGE_BATCH_LANES",
    "MAX_BATCH_BYTES",
    "OBJECTIVE_GRID",
    "ROBUST_TAU",
    "SENSITIVITY_BASE",
    "SENSITIVITY_PARAMS",
    "THESIS_BOX",
    "THESIS_DIM",
    "Candidates",
    "Certificate",
    "LocalCheck",
    "OptimizeConfig",
    "Optimum",
    "PolishState",
    "Problem",
    "SolverState",
    "Reoptimum",
    "SurrogateConfig",
    "VariantResult",
    "active_constraints",
    "active_mask",
    "certify",
    "certify_batch",
    "certify_chunk",
    "certify_controller",
    "check_memory",
    "check_variants",
    "cluster",
    "controller_from_z",
    "exact_objective",
    "fast_grid_margin",
    "grid_margin",
    "impedance_db",
    "local_check",
    "make_optimizer",
    "make_problems",
    "make_solver",
    "optimize",
    "optimum_sensitivity",
    "over_plants",
    "plant_certificates",
    "plant_count",
    "plant_margins",
    "plant_objectives",
    "polish_batch",
    "polish_log_objective",
    "polish_step",
    "polish_threads",
    "problem_loop",
    "reoptimise",
    "reoptimised",
    "restore",
    "routh_barrier",
    "prefetch_run",
    "run_batch",
    "sample_starts",
    "select",
    "soft_margin",
    "soft_objective",
    "start_box",
    "summarise",
    "surrogate",
    "surrogate_stage",
]
