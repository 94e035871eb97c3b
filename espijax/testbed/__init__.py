"""The virtual testbed: discretisation, the sampled loop, experiments, and the H1 estimator.

`_discrete` discretises the joint (ZOH) and the implemented controller
(Tustin); `_sampled` runs the sampled loop (`lax.scan`: saturation, computational delay, quantised
sensors, a set-point step limiter) and gives its exact frequency response and the white-noise
model of its quantisers; `_experiment` runs a noise or impact test and
compares the estimate (`_frf`, eqs. 2.23-2.26) with the analytic responses; `_plant_test` records the
open-loop plant test that `espijax identify` fits.
"""

from ._discrete import Discrete, controller_matrices, plant_matrices, tustin, zoh, zoh_controller
from ._experiment import (
    BYTES_PER_SAMPLE,
    IMPACT_BACKGROUND_PSD,
    MAX_SAMPLES,
    NOISE_PSD,
    Experiment,
    band_limited_noise,
    check_samples,
    impact_train,
    run_experiment,
    summarise_experiment,
)
from ._export import INPUTS as EXPORT_INPUTS
from ._export import ExportedController, c_header, c_source, export_controller
from ._frf import FRFEstimate, exponential, h1_estimate, hann
from ._multisine import multisine, periodic_start
from ._plant_test import (
    PLANT_TEST_EXCITATIONS,
    PLANT_TEST_PD,
    PLANT_TEST_PERIOD,
    PLANT_TEST_PERIODS,
    PLANT_TEST_SENSOR_PSD,
    PLANT_TEST_TORQUE,
    PlantTest,
    multisine_periods,
    plant_test,
)
from ._sampled import (
    MAX_DELAY,
    RATE,
    SATURATION,
    TESTBED_SENSORS,
    Quantisation,
    Run,
    Testbed,
    closed_loop_matrices,
    is_stable,
    make_testbed,
    quantisation_noise,
    sampled_response,
    simulate,
    time_at_limit,
)

__all__ = [
    "PLANT_TEST_EXCITATIONS",
    "PLANT_TEST_PERIOD",
    "PLANT_TEST_PERIODS",
    "multisine",
    "multisine_periods",
    "periodic_start",
    "PLANT_TEST_PD",
    "PLANT_TEST_SENSOR_PSD",
    "PLANT_TEST_TORQUE",
    "PlantTest",
    "plant_test",
    "EXPORT_INPUTS",
    "ExportedController",
    "c_header",
    "c_source",
    "export_controller",
    "BYTES_PER_SAMPLE",
    "IMPACT_BACKGROUND_PSD",
    "MAX_DELAY",
    "MAX_SAMPLES",
    "NOISE_PSD",
    "RATE",
    "SATURATION",
    "TESTBED_SENSORS",
    "Discrete",
    "Experiment",
    "FRFEstimate",
    "Quantisation",
    "Run",
    "Testbed",
    "band_limited_noise",
    "check_samples",
    "closed_loop_matrices",
    "controller_matrices",
    "exponential",
    "h1_estimate",
    "hann",
    "impact_train",
    "is_stable",
    "make_testbed",
    "plant_matrices",
    "quantisation_noise",
    "run_experiment",
    "sampled_response",
    "simulate",
    "summarise_experiment",
    "time_at_limit",
    "tustin",
    "zoh",
    "zoh_controller",
]
