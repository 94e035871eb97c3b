"""Stage 4, identification: the plant fitted to measured frequency responses or time series.

(Not `identify`: the function `espijax.identify` would shadow a subpackage of that name.)
"""

from ._adequacy import LEVEL, Adequacy, chi2_sf_even, whiteness
from ._data import (
    OUTPUTS,
    FRFData,
    TimeSeries,
    frf_from_time_series,
    periodic_excitation,
    read_frf_csv,
    read_measurements,
    write_frf_csv,
)
from ._fit import METHODS, MIN_COHERENCE, Identification, identify
from ._model import (
    HOLDS,
    expm_small,
    fitted_responses,
    plant_responses,
    plant_state_space,
    sampled_plant_responses,
)
from ._plant_file import UntrustedStderr, read_plant_file, sigma_box
from ._record import RecordFit, RecordSpectra, fit_record, record_spectra

__all__ = [
    "HOLDS",
    "LEVEL",
    "Adequacy",
    "UntrustedStderr",
    "chi2_sf_even",
    "whiteness",
    "METHODS",
    "MIN_COHERENCE",
    "OUTPUTS",
    "FRFData",
    "Identification",
    "RecordFit",
    "RecordSpectra",
    "TimeSeries",
    "expm_small",
    "fit_record",
    "fitted_responses",
    "frf_from_time_series",
    "periodic_excitation",
    "record_spectra",
    "identify",
    "plant_responses",
    "plant_state_space",
    "read_plant_file",
    "sampled_plant_responses",
    "sigma_box",
    "read_frf_csv",
    "read_measurements",
    "write_frf_csv",
]
