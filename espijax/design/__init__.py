"""Stage 3b, design: any fixed-structure controller on any LTI plant, with goals, tuned and certified.

A `DesignProblem` holds a plant (`LTI`: `flexible_joint`, `rigid_joint`, `mass_chain`,
`state_space`, `transfer_function`, or a python-control/scipy object through `as_lti`), a
controller of tunable blocks (`Gain`, `PID`, `LeadLag`, `TransferFunctionBlock`,
`RationalBlock`, ESπ's laws `EspiBlock` and `EspiSisoBlock`, each read through a `Feedback`),
its `Param`s and goals (`PeakGain`, `Band`, `SensitivityPeak`, `ComplementaryPeak`, `DecayRate`,
`PoleDamping`). `interconnect` forms every channel over the full characteristic polynomial;
`certify_design` gives a point's exact figures; `tune` minimises the soft goals under the hard ones
from many starts and certifies the result; `espijax.prove_design` proves it in exact rational
arithmetic.
"""

from ._active import polish_active_set
from ._blocks import PID, Block, Feedback, Gain, LeadLag, Param, RationalBlock, TransferFunctionBlock, canonical
from ._certify import DesignCertificate, certify_design, certify_design_batch
from ._espi import EspiBlock
from ._espi_siso import EspiSisoBlock
from ._file import TUNE_KEYS, problem_from_dict, read_problem, tune_options
from ._goals import (
    Band,
    ComplementaryPeak,
    DecayRate,
    GainMargin,
    PeakGain,
    PhaseMargin,
    PoleDamping,
    SensitivityPeak,
    Weighting,
)
from ._loop import (
    DesignLoop,
    LoopStructure,
    PlantPolynomials,
    controller_polynomials,
    interconnect,
    loop_structure,
    plant_data,
)
from ._lti import LTI, MAX_PLANT_ORDER, as_lti, flexible_joint, mass_chain, rigid_joint, state_space, transfer_function
from ._polish import LOCAL_TOL, DesignLocalCheck, local_check_design, polish_and_check, polish_design, violation
from ._problem import DesignProblem, band_ratio, design_loop, goal_row
from ._sensitivity import SENSITIVITY_METHODS, SENSITIVITY_STEP, data_path, design_sensitivity
from ._tune import DESIGN_GRID, DesignResult, design_surrogate, tune

__all__ = [
    "DESIGN_GRID",
    "LOCAL_TOL",
    "SENSITIVITY_METHODS",
    "SENSITIVITY_STEP",
    "LTI",
    "MAX_PLANT_ORDER",
    "PID",
    "TUNE_KEYS",
    "Band",
    "Block",
    "DesignLoop",
    "ComplementaryPeak",
    "DecayRate",
    "DesignCertificate",
    "DesignLocalCheck",
    "DesignProblem",
    "DesignResult",
    "EspiBlock",
    "EspiSisoBlock",
    "Feedback",
    "GainMargin",
    "Gain",
    "LeadLag",
    "LoopStructure",
    "Param",
    "PeakGain",
    "PhaseMargin",
    "PlantPolynomials",
    "PoleDamping",
    "RationalBlock",
    "SensitivityPeak",
    "TransferFunctionBlock",
    "Weighting",
    "as_lti",
    "band_ratio",
    "canonical",
    "certify_design",
    "certify_design_batch",
    "interconnect",
    "design_loop",
    "design_surrogate",
    "controller_polynomials",
    "data_path",
    "design_sensitivity",
    "flexible_joint",
    "goal_row",
    "local_check_design",
    "loop_structure",
    "mass_chain",
    "plant_data",
    "polish_active_set",
    "polish_and_check",
    "polish_design",
    "problem_from_dict",
    "read_problem",
    "rigid_joint",
    "state_space",
    "transfer_function",
    "tune",
    "tune_options",
    "violation",
]
