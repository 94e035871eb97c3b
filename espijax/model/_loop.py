"""The one place that picks the noise model: the SISO loop (3.19) or the MISO implementation loop.

Every stage above the model (surrogate, exact objective, certificate, polish,
evaluation of a plant set) asks for a `Loop` and never branches on the noise
model itself. A `Loop` is built once per (controller, plant) and holds the
three things those stages read:

- ``row``: the objective row over one denominator, ``σ̄² = Σ_i |num_i|² / |den|²``:
  ``[w_N N, D]`` (SISO, length `LENGTH`) or ``[w_N u/n_q, w_N u/n_θ, u/τ_ext]``
  (MISO, length `MISO_LENGTH`);
- ``characteristic``: the closed-loop characteristic polynomial, P (SISO) or χ (MISO);
- ``z_over_zv``: the link impedance over the ESπV reference, ``Z/Z_V``, with the
  factor s cancelled by hand.
"""

from __future__ import annotations

from typing import NamedTuple

import jax

from ._miso import SensorArrays, Sensors, miso_loop, miso_row, miso_z_over_zv
from ._siso import closed_loop, siso_row, siso_z_over_zv
from ._types import Controller, Plant, Rational, Reference, Weight

Array = jax.Array


class Loop(NamedTuple):
    """What the optimiser and the certificate read of one closed loop (module docstring).

    Parameters
    ----------
    row : Rational
        The objective row ([w_N N, D], or the MISO row).
    characteristic : array
        The characteristic polynomial.
    z_over_zv : Rational
        Z/Z_V.

    Raises
    ------
    Nothing.
    """

    row: Rational
    characteristic: Array
    z_over_zv: Rational


def build_loop(
    variant,
    c: Controller,
    plant: Plant,
    ref: Reference,
    weight: Weight,
    sensors: Sensors | SensorArrays | None = None,
) -> Loop:
    """The `Loop` of ESπ``variant`` on ``plant``: SISO for ``sensors=None``, else the MISO loop.

    ``variant`` and every array may be traced; ``sensors is None`` is static structure.

    Parameters
    ----------
    variant : int or traced int
        The ESπ variant 0..4.
    c : Controller
        The physical parameters.
    plant : Plant
        The plant.
    ref : Reference
        The ESπV reference.
    weight : Weight
        The noise weight.
    sensors : Sensors or SensorArrays or None
        None: the SISO loop (3.19); else the MISO loop of these sensors.

    Returns
    -------
    Loop
        The objective row, the characteristic polynomial and Z/Z_V.

    Raises
    ------
    Nothing: the input is not checked here (traceable).
    """
    if sensors is None:
        cl = closed_loop(variant, c, plant)
        return Loop(siso_row(cl, weight), cl.P, siso_z_over_zv(cl, plant, ref))
    lp = miso_loop(variant, c, plant, sensors)
    return Loop(miso_row(lp, weight), lp.chi, miso_z_over_zv(lp, plant, ref))
