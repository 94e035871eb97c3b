"""Stage 2, responses: polynomials → frequency responses, exact peaks and the figures of one loop.

`_peak` is the exact peak search (H∞ norms, stationary points, Routh–Hurwitz),
`_freq` the scaled evaluation on frequency grids, `_analysis` the margins,
poles, M_S/M_T, resonances and the step response, `_evaluate` all of them for
one controller (what `espijax evaluate` prints).
"""

from ._analysis import (
    Poles,
    closed_loop_poles,
    continuous_margin,
    impedance_extrema,
    impedance_margin_continuous,
    impedance_margin_grid,
    impedance_ratio_db,
    objective,
    resonance_modes,
    sensitivity_peaks,
    step_response,
    substitution_states,
)
from ._evaluate import Evaluation, evaluate, prefetch_evaluate
from ._freq import CONSTRAINT_INTERVAL, GRID_BUCKET, THESIS_GRID, freqresp, frequency_responses, miso_responses
from ._peak import (
    Peak,
    Stationary,
    guarded_peak,
    hinf_norm,
    is_hurwitz,
    peak_gain,
    reference_frequency,
    routh_first_column,
    stationary_points,
)

__all__ = [
    "CONSTRAINT_INTERVAL",
    "GRID_BUCKET",
    "THESIS_GRID",
    "Evaluation",
    "Peak",
    "Poles",
    "Stationary",
    "closed_loop_poles",
    "continuous_margin",
    "evaluate",
    "freqresp",
    "frequency_responses",
    "guarded_peak",
    "hinf_norm",
    "impedance_extrema",
    "impedance_margin_continuous",
    "impedance_margin_grid",
    "impedance_ratio_db",
    "is_hurwitz",
    "miso_responses",
    "objective",
    "peak_gain",
    "prefetch_evaluate",
    "reference_frequency",
    "resonance_modes",
    "routh_first_column",
    "sensitivity_peaks",
    "step_response",
    "stationary_points",
    "substitution_states",
]
