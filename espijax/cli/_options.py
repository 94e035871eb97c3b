"""Option parsing shared by the verbs: numbers, ``KEY=VALUE`` lists, the problem, sensors, parameters.

Every failure is an `InputError` whose message names the flag (exit code 2).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
from pathlib import Path
from typing import NamedTuple

from .._errors import InputError
from .._limits import RANGES, check_range
from ..identification import read_plant_file
from ..model import (
    DAMPERS,
    FREE_NAMES,
    MAX_DELAY,
    PLANT_KEYS,
    THESIS_NAMES,
    Controller,
    Plant,
    Reference,
    Sampling,
    Sensors,
    Weight,
    check_sampling,
    check_seed,
    free_controller,
    from_thesis,
    thesis_named,
    thesis_vector,
)
from ..testbed import TESTBED_SENSORS


class Parser(argparse.ArgumentParser):
    """argparse with one-line errors: a usage error is an `InputError`, not a usage dump."""

    def error(self, message):
        raise InputError(message)


def positive(name: str, value: float) -> float:
    """``value`` if positive and finite, else an `InputError` naming ``name``."""
    if not math.isfinite(value) or value <= 0:
        raise InputError(f"{name} must be a positive finite number, got {value!r}")
    return value


def number(name: str, text: str) -> float:
    """``float(text)``, or an `InputError` naming ``name``."""
    try:
        return float(text)
    except ValueError:
        raise InputError(f"{name}: {text!r} is not a number") from None


def keyvals(
    option: str, text: str | None, allowed: tuple[str, ...], nonnegative: tuple[str, ...] = ()
) -> dict[str, float]:
    """Parse ``A=1,B=2`` (keys case-sensitive, as in the thesis), every value positive and finite
    (the keys in ``nonnegative`` may also be 0).

    An empty item (``,,``), a repeated key or an option given with no item at all is refused.
    """
    if text is None:
        return {}
    items = [t.strip() for t in text.split(",")]
    if not any(items) or "" in items:
        raise InputError(f"{option}: empty item in {text!r} (expected NAME=VALUE[,NAME=VALUE...])")
    out = {}
    for item in items:
        if "=" not in item:
            raise InputError(f"{option}: expected NAME=VALUE, got {item!r}")
        k, v = (t.strip() for t in item.split("=", 1))
        if k not in allowed:
            raise InputError(f"{option}: unknown key {k!r} (allowed: {', '.join(allowed)})")
        if k in out:
            raise InputError(f"{option}: {k} given twice")
        value = number(f"{option} {k}", v)
        if k in RANGES:  # the one table of ranges (`espijax._limits`)
            out[k] = check_range(k, value, f"{option} {k}")
        elif k in nonnegative:
            if not (math.isfinite(value) and value >= 0):
                raise InputError(f"{option} {k} must be non-negative and finite, got {v}")
            out[k] = value
        else:
            out[k] = positive(f"{option} {k}", value)
    return out


#: the widest impedance band accepted [dB] (`espijax._limits.RANGES`): ±60 dB is a factor of 1000 in
#: |Z/Z_V|, past which the constraint no longer shapes the loop
MAX_BAND_DB = RANGES["band"].hi


def band(value: float) -> float:
    """``--band`` in (0, `MAX_BAND_DB`] dB."""
    positive("--band", value)
    if value > MAX_BAND_DB:
        raise InputError(f"--band {value:g} dB is beyond ±{MAX_BAND_DB:g} dB, where the band no longer constrains Z")
    return value


def ranged(name: str, option: str, value: float) -> float:
    """``value`` of ``option`` in the range of quantity ``name`` (`espijax._limits.RANGES`), else `InputError`."""
    return check_range(name, value, option)


def seed(value: int) -> int:
    """``--seed`` in [0, 2⁶³)."""
    return check_seed(value, "--seed")


def physics(args) -> tuple[Plant, Reference, Weight, float]:
    """The problem's plant, reference, weight and band from ``--plant``, ``--reference``, ``--weight``, ``--band``."""
    if getattr(args, "plant_file", None) is not None:
        if args.plant is not None:
            raise InputError("give --plant or --plant-file, not both")
        plant = read_plant_file(args.plant_file)[0]
    else:
        plant = Plant(**keyvals("--plant", args.plant, PLANT_KEYS, DAMPERS))
    ref = Reference(**keyvals("--reference", args.reference, ("Kv", "zeta")))
    weight = Weight(**keyvals("--weight", args.weight, ("KN", "wc")))
    return plant, ref, weight, band(args.band)


SENSOR_FLAGS = {
    "observer_gain": "--observer-gain",
    "derivative_corner": "--derivative-corner",
    "velocity_corner": "--velocity-corner",
}


def sensor_options(args, defaults: Sensors) -> Sensors:
    """`Sensors` from ``--observer-gain``, ``--derivative-corner``, ``--velocity-corner``
    (``defaults`` where one is not given), every value checked positive and finite."""
    values = {k: getattr(defaults, k) if getattr(args, k) is None else getattr(args, k) for k in SENSOR_FLAGS}
    return Sensors(**{k: None if v is None else check_range(k, v, SENSOR_FLAGS[k]) for k, v in values.items()})


def noise_model_sensors(args) -> Sensors | None:
    """The `Sensors` of ``--noise-model miso`` or ``sampled`` and its options (None: the SISO model).

    The sampled model's law must be proper: its filters default to the testbed's
    (`espijax.TESTBED_SENSORS`, 500 rad/s), the MISO model's to ideal derivatives."""
    sampling_flags = [f for f in ("rate", "delay", "discretisation") if getattr(args, f, None) is not None]
    if sampling_flags and args.noise_model != "sampled":
        raise InputError(f"--{sampling_flags[0]} needs --noise-model sampled")
    if args.noise_model == "siso":
        given = [flag for k, flag in SENSOR_FLAGS.items() if getattr(args, k) is not None]
        if given:
            raise InputError(f"{given[0]} needs --noise-model miso or sampled (the SISO model has no sensors)")
        return None
    return sensor_options(args, TESTBED_SENSORS if args.noise_model == "sampled" else Sensors())


def noise_model_sampling(args, sensors: Sensors | None, variants) -> Sampling | None:
    """The `Sampling` of ``--noise-model sampled`` (``--rate`` Hz, default 3000; ``--delay`` samples,
    default 0; ``--discretisation``, default tustin), checked against ``sensors`` and ``variants``."""
    if args.noise_model != "sampled":
        return None
    rate = 3000.0 if args.rate is None else args.rate
    if not math.isfinite(rate) or rate <= 0:
        raise InputError(f"--rate must be a positive finite number of Hz, got {rate!r}")
    delay = 0 if args.delay is None else args.delay
    if not 0 <= delay <= MAX_DELAY:
        raise InputError(f"--delay must be a whole number of samples 0..{MAX_DELAY}, got {delay!r}")
    sampling = Sampling(float(rate), int(delay), args.discretisation or "tustin")
    try:
        check_sampling(sampling, sensors, variants)
    except InputError as e:
        flag = "--rate" if "rate" in str(e) else "--velocity-corner" if "velocity" in str(e) else "--derivative-corner"
        raise InputError(f"{flag}: {e}") from None
    return sampling


def variant(text: str) -> int:
    """A variant 0..4 from ``--variant``."""
    try:
        v = int(text)
    except ValueError:
        raise InputError(f"unknown variant {text!r} (choose 0, 1, 2, 3 or 4)") from None
    if v not in range(5):
        raise InputError(f"unknown variant {text!r} (choose 0, 1, 2, 3 or 4)")
    return v


def optimize_variants(text: str) -> list[int]:
    """The variants of ``optimize --variant``: 1..4 or ``all``."""
    if text == "all":
        return [1, 2, 3, 4]
    v = variant(text)
    if v == 0:
        raise InputError("ESπ0 cannot be optimised: its D is improper, so its objective is infinite")
    return [v]


def controller_from_args(
    variant: int, params: list[str], param_set: str | None, plant, ref
) -> tuple[Controller, dict, str]:
    """The controller of ``--param NAME=VALUE ...``, its named thesis parameters, and the set (thesis or free)."""
    named = {}
    for item in params:
        if "=" not in item:
            raise InputError(f"--param: expected NAME=VALUE, got {item!r}")
        k, v = (t.strip() for t in item.split("=", 1))
        if k in named:
            raise InputError(f"--param {k} given twice")
        # no range: a controller past float64 (X=1e300) is a numerical failure of that point, exit 1
        named[k] = positive(f"--param {k}", number(f"--param {k}", v))
    free_only = {"Kq", "Dq", "Deta"}
    if param_set is None:
        param_set = "free" if free_only & set(named) else "thesis"
    if param_set == "thesis":
        allowed = THESIS_NAMES[variant]
        unknown = sorted(set(named) - set(allowed))
        if unknown:
            raise InputError(
                f"unknown parameter {unknown[0]!r} for ESπ{variant} "
                f"(thesis set: {', '.join(allowed) or 'none'}; free set: {', '.join(FREE_NAMES)})"
            )
        theta = thesis_vector(variant, named)
        return from_thesis(variant, theta, plant, ref), thesis_named(variant, theta), "thesis"
    unknown = sorted(set(named) - set(FREE_NAMES))
    if unknown:
        raise InputError(f"unknown parameter {unknown[0]!r} (free set: {', '.join(FREE_NAMES)})")
    return free_controller(variant, named, plant, ref), {}, "free"


class OneController(NamedTuple):
    """The problem and controller of a verb that takes ``--variant`` and ``--param``."""

    variant: int
    plant: Plant
    ref: Reference
    weight: Weight
    band: float
    controller: Controller
    named: dict
    param_set: str


def one_controller(args) -> OneController:
    """``--variant``, the problem options and ``--param``/``--params``, checked."""
    v = variant(args.variant)
    plant, ref, weight, band_db = physics(args)
    c, named, param_set = controller_from_args(v, args.param or [], args.params, plant, ref)
    return OneController(v, plant, ref, weight, band_db, c, named, param_set)


def add_problem_options(p: argparse.ArgumentParser) -> None:
    """``--plant``, ``--reference``, ``--weight``, ``--band``, ``--json``."""
    p.add_argument(
        "--plant",
        help="the plant M=..,B=..,K=.. [kg m², kg m², N m/rad] (default M=1,B=0.598,K=374, the thesis's) and its "
        "dampers dK=.. (parallel to the spring), dtheta=.. (motor), dq=.. (link) [N m s/rad] (default 0); keys not "
        "given keep their defaults",
    )
    p.add_argument(
        "--plant-file", help="the plant from a plant.json that `espijax identify` wrote (instead of --plant)"
    )
    p.add_argument(
        "--reference",
        help="the ESπV reference, the spring-mass-damper impedance Z_V that the band is about: Kv=.. [N m/rad], "
        "zeta=.. (damping ratio) (default Kv=200,zeta=0.7)",
    )
    p.add_argument("--weight", help="the noise weight w_N = KN/(s+wc)³: KN=..,wc=.. [rad/s] (default KN=150,wc=100)")
    p.add_argument(
        "--band",
        type=float,
        default=6.0,
        help="the impedance band: |20 log10 |Z/Z_V|| <= BAND [dB] on the thesis grid (default 6)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object instead of text")


def add_noise_options(p: argparse.ArgumentParser) -> None:
    """``--noise-model`` and the MISO sensor options."""
    p.add_argument(
        "--noise-model",
        choices=("siso", "miso", "sampled"),
        default="siso",
        help="siso (the default): the thesis model (3.19), u from q and its derivatives; miso: the implementation's "
        "loop, q and θ measured separately (Section 3.4); sampled: that law discretised (Tustin) at --rate with "
        "--delay samples of computational delay, around the zero-order-hold joint, up to Nyquist",
    )
    p.add_argument("--rate", type=float, help="sampled: the controller's rate [Hz] (default: 3000, the testbed's)")
    p.add_argument(
        "--delay", type=int, help=f"sampled: whole samples of computational delay, 0..{MAX_DELAY} (default: 0)"
    )
    p.add_argument(
        "--discretisation",
        choices=("tustin",),
        help="sampled: the controller's discretisation (default: tustin, as export writes it)",
    )
    p.add_argument(
        "--observer-gain",
        type=float,
        help="miso: gain K_O [1/s] of the momentum observer that estimates τ_ext (default: a torque sensor "
        "measures it)",
    )
    p.add_argument(
        "--derivative-corner",
        type=float,
        help="miso, sampled: corner of the τ̇_ext filter [rad/s] (default: ideal derivative; sampled: 500)",
    )
    p.add_argument(
        "--velocity-corner",
        type=float,
        help="miso, sampled: corner of the q̇, θ̇ filter [rad/s] (default: ideal derivative; sampled: 500)",
    )


#: the longest output path, and the longest name in it (Linux's PATH_MAX and NAME_MAX)
MAX_PATH, MAX_NAME = 4096, 255


def _output_path(option: str, path: str) -> Path:
    """``path`` within `MAX_PATH` and `MAX_NAME` (a 100,000-character ``--out`` is refused, not an OSError)."""
    size = len(os.fsencode(path))
    if size > MAX_PATH:
        raise InputError(f"{option}: a path of {size} bytes, longer than the limit of {MAX_PATH}")
    longest = max((len(os.fsencode(part)) for part in Path(path).parts), default=0)
    if longest > MAX_NAME:
        raise InputError(f"{option}: a name of {longest} bytes in the path, longer than the limit of {MAX_NAME}")
    return Path(path)


def output_file(option: str, path: str) -> Path:
    """``path`` as a file this process can write, tried by writing before any work (an existing file is replaced).

    Trying is the only sure test: permission bits do not bind root, and folders such as /proc refuse files.
    An existing ``path`` must be a regular file (``/dev/full`` or a FIFO is refused: the result is written
    to a temporary file and renamed over it, which would replace the device).
    """
    p = _output_path(option, path)
    if p.is_dir():
        raise InputError(f"{option} {path}: is a folder, not a file")
    if p.exists() and not p.is_file():
        raise InputError(f"{option} {path}: exists and is not a regular file")
    existed = p.exists()
    try:
        with open(p, "a"):
            pass
    except OSError as e:
        raise InputError(f"{option} {path}: cannot write there ({e.strerror})") from None
    if not existed:
        p.unlink()
    return p


def output_folder(option: str, path: str, create: bool = True) -> Path:
    """``path`` as a folder this process can write into, tried by writing before any work; a missing one is
    created, or with ``create=False`` left to the writer (its nearest existing ancestor is tried instead,
    so nothing is made before the input is accepted)."""
    p = _output_path(option, path)
    if p.exists() and not p.is_dir():
        raise InputError(f"{option} {path}: exists and is not a folder")
    probe_in = p
    if not create:
        while not probe_in.exists():
            probe_in = probe_in.parent
        if not probe_in.is_dir():
            raise InputError(f"{option} {path}: {probe_in} is not a folder")
    try:
        if create:
            p.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=probe_in, prefix=".espijax-write-test-")
        os.close(fd)
        os.unlink(probe)
    except OSError as e:
        raise InputError(f"{option} {path}: cannot write there ({e.strerror})") from None
    return p


def new_folder(base: str) -> Path:
    """The first of ``base``, ``base-2``, ``base-3``, ... that does not exist (never an existing folder).

    Not created here (the writer creates it); its nearest existing ancestor is tried by writing.
    """
    p, k = Path(base), 2
    while p.exists():
        p, k = Path(f"{base}-{k}"), k + 1
    return output_folder("--out", str(p), create=False)


#: the arguments of a verb that name a file it reads
INPUT_ARGS = ("data", "config", "file", "plant_file", "plant_set")


def not_an_input(option: str, outputs, args) -> None:
    """`InputError` if an output path is one of the files ``args`` reads (``optimize --plant-file p.json
    --out p.json``; a time series named frf.csv in identify's ``--out``): an input is never overwritten."""
    inputs = [getattr(args, name, None) for name in INPUT_ARGS]
    inputs = [os.path.realpath(x) for x in inputs if isinstance(x, str)]
    for out in outputs:
        if os.path.realpath(out) in inputs:
            raise InputError(f"{option}: {out} is an input of this command; it would be overwritten")


def add_progress_option(p: argparse.ArgumentParser) -> None:
    """``--progress auto|always|never``: progress lines on stderr (auto: only on a terminal)."""
    p.add_argument(
        "--progress",
        choices=("auto", "always", "never"),
        default="auto",
        help="progress lines on stderr: auto (only on a terminal, the default), always, never",
    )


def progress_enabled(args, quiet: bool = False) -> bool:
    """Whether ``--progress`` asks for progress lines (auto: stderr is a terminal and the output is not JSON)."""
    if args.progress == "auto":
        return sys.stderr.isatty() and not quiet
    return args.progress == "always"
