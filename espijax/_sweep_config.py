"""The sweep's config (TOML): `SweepConfig`, `parse_config`, `load_config` (`_sweep` runs it).

Every key optional except ``variants`` and ``starts``; see `_sweep`'s docstring for the keys and their
defaults. Each value is checked with the key and file named (`ConfigError`), before any work.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json

from ._config import config_number, config_range, config_table, read_toml, shown
from ._errors import ConfigError, InputError
from ._limits import MAX_SEED, check_plants
from ._robust import plant_rows, plant_set_from_table
from ._sweep_model import noise_model_canonical, noise_model_of
from .model import DAMPERS, PLANT_KEYS, Plant, Reference, Sampling, Sensors, Weight
from .tuning import (
    FREE_BOX,
    THESIS_BOX,
    OptimizeConfig,
    check_memory,
)

__all__ = ["SweepConfig", "load_config", "parse_config"]

#: the most batches a sweep may have (its progress is kept per batch)
MAX_BATCHES = 10**6
#: record format: 2 writes non-finite numbers by the JSON number policy (`_json`)
FORMAT = 2
_TOP_KEYS = {
    "seed",
    "variants",
    "starts",
    "batch_starts",
    "param_set",
    "band",
    "plant",
    "reference",
    "weight",
    "box",
    "optimizer",
    "plants",
    "noise_model",
    "sensors",
    "sampling",
}
_OPTIMIZER_KEYS = {"name": str, "steps": int, "learning_rate": float, "polish_steps": int, "max_clusters": int}


@dataclasses.dataclass(frozen=True)
class SweepConfig:
    """A parsed, validated sweep config (module docstring); ``plants`` is a `Plant` set or None.

    Parameters
    ----------
    variants : tuple of int
        1..4, each once.
    starts : int
        Starts per variant.
    batch_starts : int
        Starts per batch (a divisor of ``starts``).
    seed : int
        The seed.
    free : bool
        The free parameter set.
    band : float
        The band [dB].
    plant : Plant
        The design plant.
    ref : Reference
        The ESπV reference.
    weight : Weight
        The noise weight.
    box : dict
        Overrides of the start box.
    optimizer : OptimizeConfig
        The surrogate stage's settings.
    plants : Plant or None
        The plant set.
    noise_model : str
        siso (default), miso or sampled (`_sweep_model`).
    sensors : Sensors or None
        The law's sensors (miso, sampled).
    sampling : Sampling or None
        The sampled model's rate, delay and discretisation.

    Raises
    ------
    Nothing on construction; `parse_config` checks.
    """

    variants: tuple[int, ...]
    starts: int
    batch_starts: int
    seed: int
    free: bool
    band: float
    plant: Plant
    ref: Reference
    weight: Weight
    box: dict
    optimizer: OptimizeConfig
    plants: Plant | None
    noise_model: str = "siso"
    sensors: Sensors | None = None
    sampling: Sampling | None = None

    @property
    def batches(self) -> int:
        return self.starts // self.batch_starts

    def canonical(self) -> dict:
        """Plain-JSON form (the manifest's content; its hash identifies the sweep)."""
        return {
            "format": FORMAT,
            "variants": list(self.variants),
            "starts": self.starts,
            "batch_starts": self.batch_starts,
            "seed": self.seed,
            "param_set": "free" if self.free else "thesis",
            "band": self.band,
            # dampers only where set: an undamped config keeps the hash it had before them
            "plant": {k: float(v) for k, v in zip(PLANT_KEYS, self.plant, strict=True) if k not in DAMPERS or v},
            "reference": {"Kv": float(self.ref.Kv), "zeta": float(self.ref.zeta)},
            "weight": {"KN": float(self.weight.KN), "wc": float(self.weight.wc)},
            "box": {k: list(v) for k, v in sorted(self.box.items())},
            "optimizer": dataclasses.asdict(self.optimizer),
            "plants": None if self.plants is None else plant_rows(self.plants),
            **noise_model_canonical(self.noise_model, self.sensors, self.sampling),
        }

    def digest(self) -> str:
        return hashlib.sha256(json.dumps(self.canonical(), sort_keys=True).encode()).hexdigest()


def _variants(variants) -> list[int]:
    if not isinstance(variants, list) or not variants:
        raise ConfigError(f"variants: expected a non-empty list of 1..4, got {variants!r}")
    for i, v in enumerate(variants):
        if isinstance(v, bool) or not isinstance(v, int) or v not in (1, 2, 3, 4):
            raise ConfigError(f"variants[{i}]: expected 1, 2, 3 or 4 (ESπ0's objective is infinite), got {v!r}")
    if len(set(variants)) != len(variants):
        raise ConfigError("variants: repeated variant")
    return variants


def _box(table, allowed: dict) -> dict[str, tuple[float, float]]:
    box = {}
    for k, v in config_table("box", table, sorted(allowed)).items():
        if not isinstance(v, list) or len(v) != 2:
            raise ConfigError(f"box.{k}: expected [lo, hi], got {v!r}")
        lo, hi = config_number(f"box.{k}[0]", v[0]), config_number(f"box.{k}[1]", v[1])
        if hi < lo:
            raise ConfigError(f"box.{k}: hi {hi:g} is below lo {lo:g}")
        box[k] = (lo, hi)
    return box


def _optimizer(table, free: bool) -> OptimizeConfig:
    settings = {}
    for k, v in config_table("optimizer", table, sorted(_OPTIMIZER_KEYS)).items():
        if k == "name":
            if v not in ("adam", "lbfgs"):
                raise ConfigError(f"optimizer.name: expected 'adam' or 'lbfgs', got {v!r}")
            settings["optimizer"] = v
        else:
            settings[k] = config_range(f"optimizer.{k}", v, k, _OPTIMIZER_KEYS[k])  # `_limits.RANGES`
    return OptimizeConfig(free=free, **settings)


def parse_config(data: dict, where: str = "config") -> SweepConfig:
    """`SweepConfig` from a parsed TOML document; `ConfigError` names the bad key.

    Parameters
    ----------
    data : dict
        The parsed TOML.
    where : str
        How errors name it (default "config").

    Returns
    -------
    SweepConfig
        The config.

    Raises
    ------
    ConfigError
        A missing or bad key: variants, box, optimizer, starts not a multiple of batch_starts or past
        `MAX_BATCHES` batches, a seed past 2⁶³ − 1, an unknown param_set, a bad plant or plant set.
    """
    config_table(where, data, sorted(_TOP_KEYS))
    for key in ("variants", "starts"):
        if key not in data:
            raise ConfigError(f"{key}: missing")
    variants = _variants(data["variants"])
    starts = config_number("starts", data["starts"], int)
    batch = config_number("batch_starts", data.get("batch_starts", min(starts, 256)), int)
    if starts % batch:
        raise ConfigError(f"batch_starts: starts ({starts}) must be a multiple of batch_starts ({batch})")
    if starts // batch > MAX_BATCHES:
        raise ConfigError(f"starts: {starts // batch} batches of {batch}, more than {MAX_BATCHES}; raise batch_starts")
    seed = config_number("seed", data.get("seed", 0), int, positive=False)
    if seed > MAX_SEED:
        raise ConfigError(f"seed: must be at most {MAX_SEED} (2⁶³ - 1), got {shown(seed)}")
    param_set = data.get("param_set", "thesis")
    if param_set not in ("thesis", "free"):
        raise ConfigError(f"param_set: expected 'thesis' or 'free', got {param_set!r}")
    free = param_set == "free"
    band = config_range("band", data.get("band", 6.0), "band")

    def physics(key, cls, names):
        table = config_table(key, data.get(key, {}), names)
        return cls(**{k: config_range(f"{key}.{k}", v, k) for k, v in table.items()})  # `_limits.RANGES`

    plant = physics("plant", Plant, PLANT_KEYS)
    ref = physics("reference", Reference, ("Kv", "zeta"))
    weight = physics("weight", Weight, ("KN", "wc"))

    box = _box(data.get("box", {}), FREE_BOX if free else THESIS_BOX)
    optimizer = _optimizer(data.get("optimizer", {}), free)
    noise_model, sensors, sampling = noise_model_of(data, variants)
    plants = plant_set_from_table(data["plants"], plant, where="plants") if "plants" in data else None
    if plants is not None:
        try:
            check_plants(plant_rows(plants), "plants")
        except InputError as e:
            raise ConfigError(str(e)) from None
    try:
        check_memory(len(variants), batch, 1 if plants is None else len(plants.K))
    except InputError as e:
        raise ConfigError(f"batch_starts: {e}") from None
    return SweepConfig(
        variants=tuple(variants),
        starts=starts,
        batch_starts=batch,
        seed=seed,
        free=free,
        band=band,
        plant=plant,
        ref=ref,
        weight=weight,
        box=box,
        optimizer=optimizer,
        plants=plants,
        noise_model=noise_model,
        sensors=sensors,
        sampling=sampling,
    )


def load_config(path: str) -> SweepConfig:
    """`parse_config` of a TOML file; `ConfigError` names the file and the key.

    Parameters
    ----------
    path : str
        The TOML file.

    Returns
    -------
    SweepConfig
        The config.

    Raises
    ------
    ConfigError
        An unreadable file or a bad key, naming the file.
    """
    data = read_toml(path)
    try:
        return parse_config(data)
    except ConfigError as e:
        raise ConfigError(f"{path}: {e}") from None
