"""The one place that picks the noise model: the SISO loop (3.19), the MISO implementation loop, or the sampled loop.

Every stage above the model (surrogate, exact objective, certificate, polish,
evaluation of a plant set) asks for a `Loop` and never branches on the noise
model itself. A `Loop` is built once per (controller, plant) and holds the
three things those stages read:

- ``row``: the objective row over one denominator, ``σ̄² = Σ_i |num_i|² / |den|²``:
  ``[w_N N, D]`` (SISO, length `LENGTH`) or ``[w_N u/n_q, w_N u/n_θ, u/τ_ext]``
  (MISO, length `MISO_LENGTH`; sampled: the same row in w, length `SAMPLED_LENGTH`);
- ``characteristic``: the closed-loop characteristic polynomial, P (SISO) or χ (MISO; sampled:
  χ in w, Hurwitz iff the discrete loop is Schur stable);
- ``z_over_zv``: the link impedance over the ESπV reference, ``Z/Z_V``, with the
  factor s cancelled by hand (sampled: over the reference evaluated at w; the band
  reads it at ``ν_k = (2/T) tan(ω_k T/2)`` with `band_correction_db`).
"""

from __future__ import annotations

from typing import NamedTuple

import jax

from ._miso import SensorArrays, Sensors, miso_loop, miso_row, miso_z_over_zv
from ._sampled import SAMPLED_LENGTH, Sampling, SamplingArrays, sampled_loop, sampled_z_over_zv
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
    sampling: Sampling | SamplingArrays | None = None,
) -> Loop:
    """The `Loop` of ESπ``variant`` on ``plant``: SISO for ``sensors=None``, else the MISO loop,
    and with ``sampling`` the sampled loop (the MISO law discretised, the hold-equivalent plant).

    ``variant`` and every array may be traced; ``sensors is None`` and ``sampling is None``
    are static structure (the sampled loop needs sensors: its law is the MISO law).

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
    sampling : Sampling or None
        None, or the sampled model (`Sampling`: rate, delay, discretisation; needs sensors).

    Returns
    -------
    Loop
        The objective row, the characteristic polynomial and Z/Z_V.

    Raises
    ------
    Nothing: the input is not checked here (traceable).
    """
    if sampling is not None:
        if sensors is None:
            raise ValueError("the sampled loop runs the MISO law: give sensors")
        lp = sampled_loop(variant, c, plant, sensors, sampling)
        return Loop(miso_row(lp, weight, SAMPLED_LENGTH), lp.chi, sampled_z_over_zv(lp, plant, ref))
    if sensors is None:
        cl = closed_loop(variant, c, plant)
        return Loop(siso_row(cl, weight), cl.P, siso_z_over_zv(cl, plant, ref))
    lp = miso_loop(variant, c, plant, sensors)
    return Loop(miso_row(lp, weight), lp.chi, miso_z_over_zv(lp, plant, ref))
