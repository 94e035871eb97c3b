"""The run's checks of concrete input, before any work: the variants, the starts and seed, the working
memory of one batch, the sensor settings (each an `InputError` naming what is wrong)."""

from __future__ import annotations

import numpy as np

from .._errors import InputError
from ..model import Sensors, Variant, check_positive, check_seed


def check_variants(variants) -> list[int]:
    """The variants as ints; an unknown variant or ESπ0 (whose objective is infinite) is an `InputError`.

    Parameters
    ----------
    variants : sequence of int
        The variants.

    Returns
    -------
    list of int
        The same, as ints.

    Raises
    ------
    InputError
        An unknown variant, or ESπ0 (its D is improper: ‖[w_N N, D]‖∞ = ∞).
    """
    try:
        variants = [int(Variant(v)) for v in variants]
    except (ValueError, TypeError):
        raise InputError(f"variants must be among 1, 2, 3, 4, got {list(variants)!r}") from None
    if 0 in variants:
        raise InputError(
            "ESπ0 cannot be optimised: its disturbance response D is improper, so ‖[w_N N, D]‖∞ = ∞ "
            "for every parameter set"
        )
    return variants


def check_run(starts, seed) -> None:
    """``starts`` a whole number ≥ 1 and ``seed`` a whole number in [0, 2⁶³); else `InputError`."""
    if isinstance(starts, bool) or not isinstance(starts, int | np.integer) or starts < 1:
        raise InputError(f"starts must be a whole number of at least 1, got {starts!r}")
    check_seed(seed)


#: working memory of one start in one compiled batch, per plant of the set [bytes] (measured: README)
BYTES_PER_START = 64 * 1024
#: the most working memory a batch may ask for [bytes]
MAX_BATCH_BYTES = 8 * 2**30


def check_memory(variants: int, starts: int, plants: int = 1) -> None:
    """`InputError` if ``variants × starts`` starts over ``plants`` plants need more than `MAX_BATCH_BYTES`.

    Parameters
    ----------
    variants : int
        Variants.
    starts : int
        Starts per variant.
    plants : int
        Plants of the set (default 1).

    Raises
    ------
    InputError
        More than `MAX_BATCH_BYTES` of working memory, with the most starts that fit.
    """
    need = variants * starts * plants * BYTES_PER_START
    if need > MAX_BATCH_BYTES:
        most = MAX_BATCH_BYTES // (variants * plants * BYTES_PER_START)
        raise InputError(
            f"about {need / 2**30:.3g} GiB of working memory for {variants} variant(s) × {starts} starts"
            f" × {plants} plant(s), more than the {MAX_BATCH_BYTES / 2**30:g} GiB limit: at most {most} starts"
        )


def check_sensors(sensors: Sensors) -> None:
    """Every given sensor setting (observer gain, filter corners) positive and finite."""
    for name in ("observer_gain", "derivative_corner", "velocity_corner"):
        if getattr(sensors, name) is not None:
            check_positive(f"sensors.{name}", getattr(sensors, name))
