"""Frequency responses of closed-loop `Rational`s, and the thesis's frequency grid.

``H(jω)`` is evaluated in the scaled variable ``t = s/ω_ref`` (ω_ref the
geometric mean of the denominator's root moduli, `reference_frequency`) with
`poly.ratio`, so nothing overflows from 1e-3 to 1e7 rad/s and beyond.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from .._aot import kernel, outside_trace, strong_jit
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


#: concrete grids are padded to ``max(GRID_BUCKET, 2^k)`` points: one compiled program serves every
#: grid up to that length (the studies' grids of 800-1200 points compiled 7 programs)
GRID_BUCKET = 2048


def float64_fields(t):
    """A NamedTuple (`Controller`, `Plant`, ...) with every field a float64 array (None stays None):
    one kernel signature for every caller, whatever number types it passes."""
    return type(t)(*(None if x is None else np.asarray(x, np.float64) for x in t))


def _bucketed(omega) -> tuple[np.ndarray, tuple[int, ...], int]:
    """ω flattened and padded with its last value to a bucketed length; its shape and size."""
    w = np.asarray(omega, dtype=np.float64)
    flat = w.reshape(-1)
    size = max(GRID_BUCKET, 1 << max(flat.size - 1, 0).bit_length())
    fill = flat[-1] if flat.size else 1.0
    return np.concatenate([flat, np.full(size - flat.size, fill)]), w.shape, flat.size


def _unbucketed(h, shape: tuple[int, ...], n: int) -> np.ndarray:
    """A response on a bucketed grid (..., N) back on the caller's grid (..., *shape)."""
    h = np.asarray(h)
    return h[..., :n].reshape(h.shape[:-1] + shape)


def freqresp(tf: Rational, omega: Array) -> Array:
    """``H(jω) = num(jω)/den(jω)`` on a grid, evaluated in the scaled variable jω/ω_ref (ω_ref from the
    denominator's coefficients, `reference_frequency`) so that high-degree polynomials do not overflow.

    Called with concrete arrays it evaluates on ω padded to a bucketed length (`GRID_BUCKET`,
    one compilation for every grid up to it) and returns numpy; inside a trace it is inlined.

    Parameters
    ----------
    tf : Rational
        num (L,) for a SISO function or (r, L) for a 1×r row, den (L,), ascending coefficients.
    omega : array (...,)
        Frequencies [rad/s].

    Returns
    -------
    array
        Complex H(jω): shape (...,) for a SISO function, (r, ...) for a row.

    Raises
    ------
    Nothing of its own: a denominator root on the grid gives inf or NaN there.
    """
    if outside_trace(tf, omega):
        padded, shape, n = _bucketed(omega)
        return _unbucketed(_freqresp(tf, padded), shape, n)
    return _freqresp(tf, omega)


@strong_jit  # also when called eagerly: one compilation per shape, not one per primitive
def _freqresp(tf: Rational, omega: Array) -> Array:
    w_ref = reference_frequency(tf.den)
    den = poly.scale_variable(tf.den, w_ref)
    t = 1j * jnp.asarray(omega) / w_ref
    if tf.num.ndim == 1:
        return poly.ratio(poly.scale_variable(tf.num, w_ref), den, t)
    return jax.vmap(lambda n: poly.ratio(poly.scale_variable(n, w_ref), den, t))(tf.num)


def frequency_responses(
    variant, c: Controller, omega: Array, plant: Plant = Plant(), ref: Reference = Reference()
) -> dict[str, Array]:
    """Every closed-loop function of the SISO loop (3.19) at s = jω (jitted; the variant may be traced).

    Parameters
    ----------
    variant : int or traced int
        The ESπ variant 0..4.
    c : Controller
        The physical parameters.
    omega : array (...,)
        Frequencies [rad/s].
    plant : Plant
        The plant (default: the thesis's).
    ref : Reference
        The ESπV reference (default Kv = 200 N m/rad, ζ = 0.7).

    Returns
    -------
    dict of str to array
        Complex responses of shape (...,) by name: S, T (sensitivity, complementary sensitivity), N, D
        (noise and disturbance to the motor torque), R, Z (link impedance), L, G, Gd, Z_V, R_V, Z_over_ZV
        (`espijax.transfer_functions`).

    Raises
    ------
    InputError
        Concrete input only: a variant outside 0..4, a controller element, plant or reference value that is
        not positive and finite. Traced values are not checked.
    """
    variant = check_variant(variant)
    check_problem(plant, ref)
    check_controller(variant, c)
    if outside_trace(variant, c, omega, plant, ref):  # a bucketed grid, float64 leaves: one program
        padded, shape, n = _bucketed(omega)
        f64 = float64_fields
        out = _frequency_responses(np.int64(variant), f64(c), padded, f64(plant), f64(ref))
        return {k: _unbucketed(h, shape, n) for k, h in out.items()}
    return _frequency_responses(variant, c, omega, plant, ref)


@kernel  # the variant is traced: one program serves ESπ0-4, shared between processes
def _frequency_responses(variant, c: Controller, omega: Array, plant: Plant, ref: Reference) -> dict[str, Array]:
    return {k: freqresp(tf, omega) for k, tf in transfer_functions(variant, c, plant, ref).items()}


def miso_responses(
    variant: int, c: Controller, plant: Plant, omega: np.ndarray, sensors: Sensors = Sensors()
) -> dict[str, np.ndarray]:
    """Closed-loop responses of the MISO implementation loop (Section 3.4) at s = jω.

    Parameters
    ----------
    variant : int
        The ESπ variant 0..4.
    c : Controller
        The physical parameters.
    plant : Plant
        The plant.
    omega : numpy.ndarray (n,)
        Frequencies [rad/s].
    sensors : Sensors
        The sensor set (default: a torque sensor, ideal derivatives).

    Returns
    -------
    dict of str to numpy.ndarray
        Complex (n,) each: ``u_nq`` (u/n_q), ``u_ntheta`` (u/n_θ), ``u_tau`` (u/τ_ext, the MISO D),
        ``Z`` (τ_ext/(s q), the link impedance).

    Raises
    ------
    InputError
        A variant outside 0..4, a controller element or plant value that is not positive and finite.
    """
    variant = check_variant(variant)
    check_problem(plant)
    check_controller(variant, c)
    tfs = miso_transfer_functions(variant, c, plant, Reference(), sensors)
    w = jnp.asarray(omega, dtype=jnp.float64)
    keys = {"u_nq": "u_nq", "u_ntheta": "u_ntheta", "u_tau": "D", "Z": "Z"}
    return {k: np.asarray(freqresp(tfs[name], w)) for k, name in keys.items()}
