"""Stage 3b, proof: every reported point re-proven in exact rational arithmetic.

Pure Python (the standard library's `fractions`), independent of the JAX code paths:
the loops are rebuilt from the thesis's equations (`exact_siso_loop`, `exact_miso_loop`),
stability by an exact Routh array, ‖·‖∞ enclosed by Sturm sequences, the band decided by
integer comparisons (`prove_point`); result files are re-proven claim by claim
(`verify_file`), each document first held to its verb's schema (`check_result`).
"""

from ._bounds import (
    ENCLOSURE_WIDTH,
    EXACT_GRID,
    ContinuousBandProof,
    Enclosure,
    GridBandProof,
    StabilityProof,
    prove_continuous_band,
    prove_grid_band,
    prove_hinf,
    prove_stability,
)
from ._claims import (
    CLAIM_RTOL,
    Verdict,
    check_point,
    exact_stands,
    proof_json,
    proof_line,
    prove_points,
    verify_points,
)
from ._design import DesignProof, GoalProof, exact_design_loop, plant_polynomials, prove_design
from ._files import ResultPoint, attach_proofs, points_of, read_points
from ._loops import ExactLoop, exact_miso_loop, exact_siso_loop
from ._prove import ExactProblem, LoopProof, PointProof, exact_controller, prove_point
from ._schema import MAX_PROOF_PLANTS, check_result
from ._sturm import count_roots, isolate_roots, right_half_plane_roots, sturm_sequence
from ._sturm import is_hurwitz as is_hurwitz_exact  # espijax.is_hurwitz is the float test


def verify_file(path: str) -> list[Verdict]:
    """Re-prove every point of a result file (optimize, evaluate, sweep JSON) and check its claims.

    Parameters
    ----------
    path : str
        The result file (a sweep's ``results.json`` reads its folder's ``manifest.json``).

    Returns
    -------
    list of Verdict
        One per claim: "proven", "refuted" or "undecided", with the point, the claim and the detail.

    Raises
    ------
    InputError
        A file that cannot be read, is not an espijax result, or breaks its verb's schema (the field named
        by its path).
    """
    return verify_points(read_points(path))


__all__ = [
    "CLAIM_RTOL",
    "ENCLOSURE_WIDTH",
    "MAX_PROOF_PLANTS",
    "EXACT_GRID",
    "ContinuousBandProof",
    "DesignProof",
    "Enclosure",
    "ExactLoop",
    "ExactProblem",
    "GoalProof",
    "GridBandProof",
    "LoopProof",
    "ResultPoint",
    "PointProof",
    "StabilityProof",
    "Verdict",
    "attach_proofs",
    "check_point",
    "check_result",
    "count_roots",
    "isolate_roots",
    "exact_controller",
    "exact_design_loop",
    "exact_miso_loop",
    "exact_stands",
    "exact_siso_loop",
    "is_hurwitz_exact",
    "plant_polynomials",
    "points_of",
    "proof_json",
    "proof_line",
    "prove_continuous_band",
    "prove_design",
    "prove_grid_band",
    "prove_hinf",
    "prove_point",
    "prove_points",
    "prove_stability",
    "read_points",
    "right_half_plane_roots",
    "sturm_sequence",
    "verify_file",
    "verify_points",
]
