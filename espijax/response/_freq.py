"""Frequency responses of closed-loop `Rational`s, and the thesis's frequency grid.

``H(jω)`` is evaluated in the scaled variable ``t = s/ω_ref`` (ω_ref the
geometric mean of the denominator's root moduli, `reference_frequency`) with
`poly.ratio`, so nothing overflows from 1e-3 to 1e7 rad/s and beyond.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from ..model import (
    Controller,
    Plant,
    Rational,
    Reference,
    Sensors,
    check_controller,
    check_problem,
    check_variant,
    miso_transfer_functions,
    poly,
    transfer_functions,
)
from ._peak import reference_frequency

Array = jax.Array

#: ω = 0.1:0.1:10 ∪ 11:1:1000 rad/s (the thesis's MATLAB grid, 1090 points)
THESIS_GRID = np.concatenate([np.arange(1, 101) * 0.1, np.arange(11.0, 1001.0)])
#: the continuous constraint interval [rad/s]
CONSTRAINT_INTERVAL = (0.1, 1000.0)


@jax.jit  # also when called eagerly: one compilation per shape, not one per primitive
def freqresp(tf: Rational, omega: Array) -> Array:
    """``H(jω)`` for ω (...,) [rad/s]; num (L,) -> (...,) complex, or (r, L) -> (r, ...)."""
    w_ref = reference_frequency(tf.den)
    den = poly.scale_variable(tf.den, w_ref)
    t = 1j * jnp.asarray(omega) / w_ref
    if tf.num.ndim == 1:
        return poly.ratio(poly.scale_variable(tf.num, w_ref), den, t)
    return jax.vmap(lambda n: poly.ratio(poly.scale_variable(n, w_ref), den, t))(tf.num)


def frequency_responses(
    variant, c: Controller, omega: Array, plant: Plant = Plant(), ref: Reference = Reference()
) -> dict[str, Array]:
    """Every function of `transfer_functions` at ω (...,) rad/s (jitted; the variant may be traced).

    Concrete input is checked (`InputError`): the controller's elements, the plant and
    the reference positive and finite, ω finite. Traced values are not checked.
    """
    variant = check_variant(variant)
    check_problem(plant, ref)
    check_controller(variant, c)
    return _frequency_responses(variant, c, omega, plant, ref)


@jax.jit  # the variant is traced: one compilation serves ESπ0-4
def _frequency_responses(variant, c: Controller, omega: Array, plant: Plant, ref: Reference) -> dict[str, Array]:
    return {k: freqresp(tf, omega) for k, tf in transfer_functions(variant, c, plant, ref).items()}


def miso_responses(
    variant: int, c: Controller, plant: Plant, omega: np.ndarray, sensors: Sensors = Sensors()
) -> dict[str, np.ndarray]:
    """Closed-loop responses at s = jω (ω (n,) rad/s), each complex (n,).

    Keys: ``u_nq`` (u/n_q), ``u_ntheta`` (u/n_θ), ``u_tau`` (u/τ_ext, the MISO D),
    ``Z`` (τ_ext/(s q), the link impedance).
    """
    variant = check_variant(variant)
    check_problem(plant)
    check_controller(variant, c)
    tfs = miso_transfer_functions(variant, c, plant, Reference(), sensors)
    w = jnp.asarray(omega, dtype=jnp.float64)
    keys = {"u_nq": "u_nq", "u_ntheta": "u_ntheta", "u_tau": "D", "Z": "Z"}
    return {k: np.asarray(freqresp(tfs[name], w)) for k, name in keys.items()}
