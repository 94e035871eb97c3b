"""Stage 4, identification: the plant fitted to measured frequency responses or time series.

(Not `identify`: the function `espijax.identify` would shadow a subpackage of that name.)
"""

from ._data import (
    OUTPUTS,
    FRFData,
    frf_from_time_series,
    read_frf_csv,
    read_measurements,
    write_frf_csv,
)
from ._fit import (
    MIN_COHERENCE,
    Identification,
    identify,
    plant_responses,
    read_plant_file,
    sampled_plant_responses,
    sigma_box,
)

__all__ = [
    "MIN_COHERENCE",
    "OUTPUTS",
    "FRFData",
    "Identification",
    "frf_from_time_series",
    "identify",
    "plant_responses",
    "read_plant_file",
    "sampled_plant_responses",
    "sigma_box",
    "read_frf_csv",
    "read_measurements",
    "write_frf_csv",
]
