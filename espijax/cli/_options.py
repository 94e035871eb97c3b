"""Option parsing shared by the verbs: numbers, ``KEY=VALUE`` lists, the problem, sensors, parameters.

Every failure is an `InputError` whose message names the flag (exit code 2).
"""

from __future__ import annotations

import argparse
import math
import sys
from typing import NamedTuple

from .._errors import InputError
from .._limits import RANGES, check_range
from .._plot import DPI, FORMATS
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
from ._outputs import (  # noqa: F401 - the verbs reach the output paths through this module
    OUT_HELP,
    RESULT_FILE,
    new_folder,
    not_an_input,
    out_folder,
    output_file,
    output_folder,
    result_path,
)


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


#: ``--band``'s default [dB]: the thesis's ±6 dB
DEFAULT_BAND = 6.0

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
    return plant, ref, weight, band(DEFAULT_BAND if args.band is None else args.band)


SENSOR_FLAGS = {
    "observer_gain": "--observer-gain",
    "derivative_corner": "--derivative-corner",
    "velocity_corner": "--velocity-corner",
}

#: the filter corners of the implemented loop [rad/s], the same default in every verb (evaluate and optimize
#: with ``--noise-model miso``, testbed, export): the testbed's (`espijax.TESTBED_SENSORS`, 500 rad/s)
DEFAULT_CORNER = float(TESTBED_SENSORS.velocity_corner)
assert TESTBED_SENSORS.derivative_corner == DEFAULT_CORNER

#: the value of ``--velocity-corner``/``--derivative-corner`` for an ideal derivative (continuous loop only)
IDEAL = "ideal"


def corner(text: str) -> float | str:
    """A filter corner [rad/s] of ``--velocity-corner``/``--derivative-corner``: a number, or ``ideal``."""
    if text == IDEAL:
        return IDEAL
    try:
        return float(text)
    except ValueError:
        raise InputError(f"invalid corner {text!r} (a number of rad/s, or ideal)") from None


def whole_samples(text: str) -> int:
    """A delay [samples] of a verb that runs the loop sample by sample (testbed, export): a whole number."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"a whole number of samples, got {text!r}") from None
    if not (math.isfinite(value) and value.is_integer()):
        raise argparse.ArgumentTypeError(
            f"whole samples only, got {text!r} (a fractional delay is evaluated and tuned by --noise-model sampled)"
        )
    return int(value)


def delay_samples(args) -> int:
    """``--delay`` of a verb that runs the loop sample by sample (testbed, export): whole samples, range-checked
    (default 0)."""
    return 0 if args.delay is None else int(ranged("delay_samples", "--delay", args.delay))


def sensor_options(args, sampled: bool = False) -> Sensors:
    """`Sensors` from ``--observer-gain``, ``--derivative-corner``, ``--velocity-corner``: a torque sensor
    where no observer gain is given, `DEFAULT_CORNER` where no corner is, ``ideal`` an ideal derivative
    (refused where the loop is ``sampled``: an ideal derivative cannot be sampled); values checked."""
    values = {}
    for k, flag in SENSOR_FLAGS.items():
        v = getattr(args, k)
        if v is None:
            v = None if k == "observer_gain" else DEFAULT_CORNER
        if v == IDEAL:
            if sampled:
                raise InputError(f"{flag} ideal: the sampled controller needs a filter (give a corner in rad/s)")
            v = None
        values[k] = None if v is None else check_range(k, v, flag)
    return Sensors(**values)


def noise_model_sensors(args) -> Sensors | None:
    """The `Sensors` of ``--noise-model miso`` or ``sampled`` and its options (None: the SISO model, the
    default, which ``args.noise_model`` is then set to); the sampled model's law must be proper (an ideal
    derivative is refused there)."""
    if args.noise_model is None:
        args.noise_model = "siso"
    sampling_flags = [f for f in ("rate", "delay", "discretisation") if getattr(args, f, None) is not None]
    if sampling_flags and args.noise_model != "sampled":
        raise InputError(f"--{sampling_flags[0]} needs --noise-model sampled")
    if args.noise_model == "siso":
        given = [flag for k, flag in SENSOR_FLAGS.items() if getattr(args, k) is not None]
        if given:
            raise InputError(f"{given[0]} needs --noise-model miso or sampled (the SISO model has no sensors)")
        return None
    return sensor_options(args, sampled=args.noise_model == "sampled")


def noise_model_sampling(args, sensors: Sensors | None, variants) -> Sampling | None:
    """The `Sampling` of ``--noise-model sampled`` (``--rate`` Hz, default 3000; ``--delay`` samples,
    default 0; ``--discretisation``, default tustin), checked against ``sensors`` and ``variants``."""
    if args.noise_model != "sampled":
        return None
    rate = 3000.0 if args.rate is None else args.rate
    if not math.isfinite(rate) or rate <= 0:
        raise InputError(f"--rate must be a positive finite number of Hz, got {rate!r}")
    delay = 0 if args.delay is None else args.delay
    if not (math.isfinite(delay) and 0 <= delay <= MAX_DELAY):
        raise InputError(f"--delay must be a number of samples in [0, {MAX_DELAY}], got {delay!r}")
    delay = int(delay) if float(delay).is_integer() else float(delay)  # a whole delay stays an integer
    sampling = Sampling(float(rate), delay, args.discretisation or "tustin")
    try:
        check_sampling(sampling, sensors, variants)
    except InputError as e:
        flag = "--rate" if "rate" in str(e) else "--velocity-corner" if "velocity" in str(e) else "--derivative-corner"
        raise InputError(f"{flag}: {e}") from None
    return sampling


#: the variants in words, for every verb's ``--variant`` help (Table 3.3)
VARIANT_WORDS = (
    "ESπ0 the ESπ controller, ESπ1-4 its enhanced variants (Table 3.3): a virtual spring K_m "
    "to a virtual coordinate q_m (ESπ1, ESπ3), with a virtual mass m (ESπ2, ESπ4)"
)


def variant(text: str, zero: bool = True) -> int:
    """A variant 0..4 of ``--variant`` (1..4 with ``zero=False``: ESπ0 has no parameter to tune)."""
    choices = "0, 1, 2, 3 or 4" if zero else "1, 2, 3 or 4"
    try:
        v = int(text)
    except ValueError:
        raise InputError(f"--variant: unknown variant {text!r} (choose {choices})") from None
    if v not in range(5):
        raise InputError(f"--variant: unknown variant {text!r} (choose {choices})")
    if v == 0 and not zero:
        raise InputError("--variant 0: ESπ0 has no virtual parameter (choose 1, 2, 3 or 4)")
    return v


def optimize_variants(text: str) -> list[int]:
    """The variants of ``optimize --variant``: 1..4 or ``all``."""
    if text == "all":
        return [1, 2, 3, 4]
    v = variant(text)
    if v == 0:
        raise InputError(
            "--variant 0: ESπ0 cannot be optimised: its disturbance response D is improper, so its objective "
            "‖[w_N N, D]‖∞ is infinite for every parameter"
        )
    return [v]


def add_variant_option(p: argparse.ArgumentParser, several: bool, zero: bool, note: str = "") -> None:
    """``--variant``, spelled the same in every verb: 0..4 where ESπ0 makes sense, ``all`` where several do."""
    choices = ("0, 1, 2, 3 or 4" if zero else "1, 2, 3 or 4") if not several else "1, 2, 3, 4 or all (1-4)"
    why = "" if zero else "; not 0: ESπ0's D is improper, its objective infinite"
    p.add_argument("--variant", help=f"ESπ variant {choices}{why}: {VARIANT_WORDS}" + (f"; {note}" if note else ""))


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


def add_param_options(p: argparse.ArgumentParser) -> None:
    """``--param NAME=VALUE`` (repeatable) and ``--params thesis|free``."""
    p.add_argument(
        "--param",
        action="append",
        metavar="NAME=VALUE",
        help="a controller parameter (repeatable; default: the Table 3.4 start point X = 10, K_m = 10 K_q, "
        "m = 0.1 M). Thesis set: X, m (= m/M) for ESπ1/2, Km, m for ESπ3/4; free set: Kq, Km [N m/rad], "
        "Dq, Deta [N m s/rad], m [kg m²]",
    )
    p.add_argument(
        "--params",
        choices=("thesis", "free"),
        help="the parameter set. thesis: X (ESπ1/2) or Km (ESπ3/4) and m/M, the rest by the thesis's rules "
        "D_η = 0.3·2√(KB) (3.26), D_q = 0.7·2√(K_q M) (3.27), K_q = K_V(X+1)/X, K_m = K_V(X+1) (ESπ1/2) or "
        "K_q = K_V (ESπ3/4); free: Kq, Km, Dq, Deta, m directly (default: thesis, or free if Kq, Dq or Deta "
        "is given)",
    )


def add_problem_options(p: argparse.ArgumentParser) -> None:
    """``--plant``, ``--reference``, ``--weight``, ``--band``, ``--json``."""
    p.add_argument(
        "--plant",
        help="the plant M=..,B=..,K=.. [kg m², kg m², N m/rad] (default M=1,B=0.598,K=374, the thesis's) and its "
        "dampers dK=.. (parallel to the spring), dtheta=.. (motor), dq=.. (link) [N m s/rad] (default 0); keys not "
        "given keep their defaults",
    )
    p.add_argument(
        "--plant-file",
        metavar="FILE",
        help="the plant from a plant.json that `espijax identify` wrote (instead of --plant; default: none)",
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
        help="the impedance band: |20 log10 |Z/Z_V|| <= BAND [dB] on the thesis grid "
        "ω = 0.1:0.1:10 ∪ 11:1:1000 rad/s (default 6)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object instead of text")


def add_noise_options(p: argparse.ArgumentParser, sampled: bool = False) -> None:
    """``--noise-model`` with the sampled model's ``--rate``, ``--delay`` and ``--discretisation`` (not where
    the loop is ``sampled``: the testbed and the export always run the implementation's sampled loop and have
    their own ``--rate`` and ``--delay``), and the sensor options, with the same defaults in every verb."""
    if not sampled:
        p.add_argument(
            "--noise-model",
            choices=("siso", "miso", "sampled"),
            help="siso (the default): the thesis model (3.19), u from q and its derivatives; miso: the "
            "implementation's loop, q and θ measured separately (Section 3.4), with the sensors below; sampled: "
            "that law discretised (Tustin) at --rate with --delay samples of computational delay, around the "
            "zero-order-hold joint, up to Nyquist",
        )
        p.add_argument("--rate", type=float, help="sampled: the controller's rate [Hz] (default 3000, the testbed's)")
        p.add_argument(
            "--delay",
            type=float,
            help=f"sampled: samples of computational delay in [0, {MAX_DELAY}], a fraction allowed (1.5: the "
            "command acts from 1.5 samples after its reading) (default 0)",
        )
        p.add_argument(
            "--discretisation",
            choices=("tustin", "zoh"),
            help="sampled: the controller's discretisation, tustin (the default) or zoh (its zero-order-hold "
            "equivalent); export and testbed take the same --discretisation",
        )
    where = "" if sampled else "miso, sampled: "
    ideal = "" if sampled else "; ideal: an ideal derivative, miso only"
    p.add_argument(
        "--observer-gain",
        type=float,
        metavar="K_O",
        help=f"{where}gain K_O [1/s] of the momentum observer that estimates τ_ext from q and θ "
        "(default: none, a torque sensor measures τ_ext)",
    )
    p.add_argument(
        "--derivative-corner",
        type=corner,
        metavar="RAD_S",
        help=f"{where}corner of the first-order filter of τ̇_ext, used by ESπ0 only [rad/s] "
        f"(default {DEFAULT_CORNER:g}{ideal})",
    )
    p.add_argument(
        "--velocity-corner",
        type=corner,
        metavar="RAD_S",
        help=f"{where}corner of the first-order filter that differentiates q and θ [rad/s] "
        f"(default {DEFAULT_CORNER:g}{ideal})",
    )


def add_progress_option(p: argparse.ArgumentParser) -> None:
    """``--progress auto|always|never``: progress lines on stderr (auto: only on a terminal)."""
    p.add_argument(
        "--progress",
        choices=("auto", "always", "never"),
        default="auto",
        help="progress lines on stderr: auto (only on a terminal, the default), always, never",
    )


def add_format_option(p: argparse.ArgumentParser) -> None:
    """``--figure-format png|svg|pdf``: the file format of the figures a verb draws (named apart from
    export's ``--format json|c``, the format of its output, so one flag has one meaning)."""
    p.add_argument(
        "--figure-format",
        dest="format",
        choices=FORMATS,
        default="png",
        help=f"figure file format: png ({DPI} dpi, the default), svg or pdf (vector)",
    )


def progress_enabled(args, quiet: bool = False) -> bool:
    """Whether ``--progress`` asks for progress lines (auto: stderr is a terminal and the output is not JSON)."""
    if args.progress == "auto":
        return sys.stderr.isatty() and not quiet
    return args.progress == "always"
