"""Stage 1, the model: parameters → closed-loop polynomials.

The plant, reference, weight and controller (`_types`), the ESπ parameter
sets (`_params`), polynomial arithmetic (`_poly`), the thesis's SISO loop
(`_siso`), the MISO implementation loop (`_miso`), and `build_loop`, the one
place that picks between the two (`_loop`).
"""

from . import _poly as poly
from ._loop import Loop, build_loop
from ._miso import (
    MISO_LENGTH,
    MisoLoop,
    SensorArrays,
    Sensors,
    miso_controller,
    miso_loop,
    miso_objective_row,
    miso_transfer_functions,
    sensor_arrays,
)
from ._params import (
    FREE_NAMES,
    START,
    TABLE_4_1,
    THESIS_NAMES,
    default_deta,
    default_dq,
    free_controller,
    from_thesis,
    merged_params,
    physical_dict,
    thesis_controller,
    thesis_named,
    thesis_vector,
)
from ._siso import (
    LENGTH,
    ClosedLoop,
    closed_loop,
    controller_terms,
    controller_transfer_functions,
    objective_row,
    transfer_functions,
)
from ._types import PLANT_KEYS, Controller, Plant, Rational, Reference, Variant, Weight
from ._validate import (
    DAMPERS,
    MAX_SEED,
    check_controller,
    check_fields,
    check_nonnegative,
    check_number,
    check_positive,
    check_problem,
    check_seed,
    check_variant,
)

__all__ = [
    "FREE_NAMES",
    "LENGTH",
    "DAMPERS",
    "MAX_SEED",
    "PLANT_KEYS",
    "MISO_LENGTH",
    "START",
    "TABLE_4_1",
    "THESIS_NAMES",
    "ClosedLoop",
    "Controller",
    "Loop",
    "MisoLoop",
    "Plant",
    "Rational",
    "Reference",
    "SensorArrays",
    "Sensors",
    "Variant",
    "Weight",
    "build_loop",
    "check_controller",
    "check_fields",
    "check_nonnegative",
    "check_number",
    "check_positive",
    "check_problem",
    "check_seed",
    "check_variant",
    "closed_loop",
    "controller_terms",
    "controller_transfer_functions",
    "default_deta",
    "default_dq",
    "free_controller",
    "from_thesis",
    "merged_params",
    "miso_controller",
    "miso_loop",
    "miso_objective_row",
    "miso_transfer_functions",
    "objective_row",
    "physical_dict",
    "poly",
    "sensor_arrays",
    "thesis_controller",
    "thesis_named",
    "thesis_vector",
    "transfer_functions",
]
