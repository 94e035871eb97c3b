"""``plant.json``, the file `identify` writes and ``--plant-file`` reads: the plant, its standard errors and
the adequacy test's verdict; the ±σ box of the robust tuning, refused where that verdict says the model
does not fit."""

from __future__ import annotations

import math

from .._errors import InputError
from .._limits import RANGES, Range, check_range
from .._read import read_json
from ..model import DAMPERS, PLANT_KEYS, Plant
from ._adequacy import LEVEL


class UntrustedStderr(dict):
    """Standard errors (name -> σ) of a fit whose model failed its adequacy test (`whiteness`): a dict
    like any other, marked so that `sigma_box` refuses to build a box from them. ``source``: the file,
    ``p_value``: the test's.

    Parameters
    ----------
    values : dict
        Name -> σ.
    source : str
        The file they came from.
    p_value : float or None
        The adequacy test's p-value (None: not given).

    Raises
    ------
    Nothing.
    """

    def __init__(self, values: dict, source: str, p_value: float | None):
        super().__init__(values)
        self.source, self.p_value = source, p_value


def _adequacy_keys(doc: dict, path: str) -> tuple[bool, float | None]:
    """``model_adequate`` (a JSON boolean, default true: a file that does not say) and
    ``adequacy_p_value`` (a number in [0, 1], optional) of a plant file."""
    ok = doc.get("model_adequate", True)
    if not isinstance(ok, bool):
        raise InputError(f"--plant-file {path}: model_adequate must be true or false, got {ok!r}")
    p = doc.get("adequacy_p_value")
    if p is not None and not (isinstance(p, (int, float)) and not isinstance(p, bool) and 0.0 <= p <= 1.0):
        raise InputError(f"--plant-file {path}: adequacy_p_value must be a number in [0, 1], got {p!r}")
    return ok, p


def read_plant_file(path: str) -> tuple[Plant, dict]:
    """``plant.json`` as `identify` writes it: the plant and the standard errors given (name -> σ).

    Parameters
    ----------
    path : str
        The ``plant.json``.

    Returns
    -------
    tuple of Plant, dict
        The plant, and the standard errors given (name -> σ; an `UntrustedStderr` where the file says the
        model failed its adequacy test).

    Raises
    ------
    InputError
        A file that is not a regular readable JSON object, an unknown or missing key, a value outside its
        quantity's range, named with ``--plant-file PATH``.

    M, B, K are required and positive; the dampers default to 0 and must be non-negative;
    ``<name>_stderr`` entries are optional and non-negative; ``model_adequate`` (true or false) and
    ``adequacy_p_value`` (in [0, 1]) optional: where the file says the model is not adequate, the
    standard errors come back as an `UntrustedStderr`. Other keys are refused.
    """
    doc = read_json(path, label=f"--plant-file {path}")  # a regular file, capped, shallow, no key twice
    if not isinstance(doc, dict):
        raise InputError(f"--plant-file {path}: expected a JSON object with M, B, K, dK, dtheta, dq")
    allowed = set(PLANT_KEYS) | {f"{k}_stderr" for k in PLANT_KEYS} | {"model_adequate", "adequacy_p_value"}
    unknown = set(doc) - allowed
    if unknown:
        raise InputError(f"--plant-file {path}: unknown key {sorted(unknown)[0]!r}")
    values, stderr = {}, {}
    for k in PLANT_KEYS:
        if k not in doc:
            if k in DAMPERS:
                continue
            raise InputError(f"--plant-file {path}: missing key {k!r}")
        values[k] = check_range(k, doc[k], f"--plant-file {path}: {k}")  # `espijax._limits.RANGES`
        if f"{k}_stderr" in doc:
            where = f"--plant-file {path}: {k}_stderr"
            stderr[k] = check_range(k, doc[f"{k}_stderr"], where, STDERR_RANGES[k])
    adequate, p_value = _adequacy_keys(doc, path)
    return Plant(**values), stderr if adequate else UntrustedStderr(stderr, path, p_value)


#: a standard error: 0 up to its quantity's largest value
STDERR_RANGES = {k: Range(0.0, RANGES[k].hi, RANGES[k].unit) for k in PLANT_KEYS}


def sigma_box(plant: Plant, stderr: dict, sigma: float) -> dict[str, list[float]]:
    """The corners of the ±σ·stderr box per parameter (``plant_grid`` values); dampers clipped at 0.

    Raises `InputError` where ``stderr`` is an `UntrustedStderr` (the model failed its adequacy test:
    the errors do not describe the plant's uncertainty, and a box from them would be a false promise).

    Parameters
    ----------
    plant : Plant
        The fitted plant.
    stderr : dict
        Name -> σ (the same units).
    sigma : float
        The box's half width in standard errors, positive.

    Returns
    -------
    dict of str to list of float
        Per parameter with an error: its two corner values.

    Raises
    ------
    InputError
        A sigma that is not positive and finite, or untrusted standard errors.
    """
    if not (math.isfinite(sigma) and sigma > 0):
        raise InputError(f"--robust-sigma must be positive, got {sigma!r}")
    if isinstance(stderr, UntrustedStderr):
        p = "" if stderr.p_value is None else f" (whiteness p = {stderr.p_value:.3g} < {LEVEL:g})"
        raise InputError(
            f"--robust-sigma: --plant-file {stderr.source}: the identified model failed its adequacy test{p}, "
            "so its standard errors are not trustworthy; refit (identify --hold, --rate) or give the set with "
            "--plant-set or --plant-range"
        )
    if not stderr:
        raise InputError("--robust-sigma: the plant file gives no standard error (<name>_stderr)")
    box = {}
    for k, se in stderr.items():
        p = float(getattr(plant, k))
        lo, hi = p - sigma * se, p + sigma * se
        if k in DAMPERS:
            lo = max(lo, 0.0)
        elif lo <= 0:
            raise InputError(
                f"--robust-sigma {sigma:g}: {k} - {sigma:g}σ = {lo:.4g} is not positive "
                "(the box leaves the physical plants)"
            )
        box[k] = [lo, hi] if hi > lo else [p]
    return box
