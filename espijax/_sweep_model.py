"""A sweep config's noise model: ``noise_model`` (siso, miso, sampled), its ``[sensors]`` and ``[sampling]``.

Config (TOML; every key optional)::

    noise_model = "sampled"          # siso (the default), miso or sampled
    sensors = {observer_gain = 200.0, velocity_corner = 500.0, derivative_corner = 500.0}
    sampling = {rate = 3000.0, delay = 1.5, discretisation = "zoh"}

As on the command line: under miso and sampled a corner not given is the testbed's 500 rad/s and no
observer gain is a torque sensor; ``sensors`` needs miso or sampled, ``sampling`` needs sampled (rate
default 3000 Hz, delay 0 samples, discretisation tustin). Each bad key is a `ConfigError` naming it.
"""

from __future__ import annotations

from ._config import config_range, config_table
from ._errors import ConfigError, InputError
from .model import Sampling, Sensors, check_sampling

NOISE_MODELS = ("siso", "miso", "sampled")
_CORNER = 500.0  # the testbed's filters (espijax.TESTBED_SENSORS)


def noise_model_of(data: dict, variants) -> tuple[str, Sensors | None, Sampling | None]:
    """``(noise_model, sensors, sampling)`` of a parsed sweep config (module docstring).

    Parameters
    ----------
    data : dict
        The parsed TOML.
    variants : sequence of int
        The sweep's variants (ESπ0 would need the jerk filter).

    Returns
    -------
    tuple
        The model's name, its `Sensors` (None: siso) and `Sampling` (None: not sampled).

    Raises
    ------
    ConfigError
        An unknown model, a table the model does not take, a bad sensor or sampling key.
    """
    model = data.get("noise_model", "siso")
    if model not in NOISE_MODELS:
        raise ConfigError(f"noise_model: expected one of {', '.join(NOISE_MODELS)}, got {model!r}")
    for key, needs in (("sensors", ("miso", "sampled")), ("sampling", ("sampled",))):
        if key in data and model not in needs:
            raise ConfigError(f"{key}: needs noise_model = {' or '.join(repr(n) for n in needs)}")
    if model == "siso":
        return model, None, None
    table = config_table("sensors", data.get("sensors", {}), ("observer_gain", "derivative_corner", "velocity_corner"))
    values = {k: config_range(f"sensors.{k}", v, k) for k, v in table.items()}
    for k in ("derivative_corner", "velocity_corner"):
        values.setdefault(k, _CORNER)
    sensors = Sensors(**values)
    if model == "miso":
        return model, sensors, None
    table = config_table("sampling", data.get("sampling", {}), ("rate", "delay", "discretisation"))
    rate = config_range("sampling.rate", table.get("rate", 3000.0), "rate")
    sampling = Sampling(rate, table.get("delay", 0), table.get("discretisation", "tustin"))
    try:
        check_sampling(sampling, sensors, variants)
    except InputError as e:
        field = next((f for f in ("rate", "delay", "discretisation") if f"sampling.{f}" in str(e)), "rate")
        raise ConfigError(f"sampling.{field}: {e}") from None
    return model, sensors, sampling


def noise_model_canonical(model: str, sensors: Sensors | None, sampling: Sampling | None) -> dict:
    """The manifest's entries of a noise model: none for siso (a config without one keeps its hash)."""
    if model == "siso":
        return {}
    out = {"noise_model": model, "sensors": sensors._asdict()}
    if sampling is not None:
        out["sampling"] = sampling._asdict()
    return out
