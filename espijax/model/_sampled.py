"""The sampled loop: the implemented MISO law, discretised, closed around the zero-order-hold joint.

What runs on the joint: at rate 1/T the controller reads ``(q_n, θ_n, τ_meas)`` at the
sampling instants and its output is held over a sample (zero-order hold), ``delay``
samples after the reading (computational delay: ``z^{-D}`` for a whole D; a fraction of a sample
moves the hold within the sample, `_hold.hold_plant`); τ_ext is held as well
(as the testbed holds it). The controller is the MISO law (`_miso`) discretised by
Tustin's rule ``s = (2/T)(z - 1)/(z + 1)`` or by its zero-order-hold (step-invariant)
equivalent; the joint (2.12), (2.13) by its exact
zero-order-hold equivalent ``Φ = e^{AT}``, ``Γ = ∫_0^T e^{At} dt B``.

Exact map to the imaginary axis. With ``w = (2/T)(z - 1)/(z + 1)`` the unit circle
``z = e^{jωT}`` is the imaginary axis ``w = jν``, ``ν = (2/T) tan(ωT/2)`` (ν ≈ ω at low
frequency; Nyquist ω = π/T ↦ ν = ∞), and |z| < 1 is Re w < 0. Every transfer function
of the loop, rational in z, is rational in w:

- the Tustin controller is the continuous law evaluated at w, ``u = (r_q q_n + r_θ θ_n
  + c τ)/d`` with the polynomials of `_miso_law` unchanged; its zero-order-hold equivalent
  (``discretisation="zoh"``) is `_hold.zoh_law`'s (a matrix exponential of the law's realisation);
- the delay is ``z^{-c} = ((1 - wT/2)/(1 + wT/2))^c``, c = ⌈D⌉ (modulus 1 on the axis); a fractional D
  also changes the joint's torque column (`hold_plant`: the modified z-transform, rational in z), and u
  is then the command c samples late, the torque applied at the sampling instants;
- the hold-equivalent joint in the delta form ``δ = (z - 1)/T``: ``Φ = I + TΨ``,
  ``Γ = T Γ̂`` with ``Ψ = A φ1(AT)``, ``Γ̂ = φ1(AT) B``, ``φ1(X) = Σ X^k/(k+1)!`` (one
  matrix exponential of ``[[AT, I], [0, 0]]``), so ``G(z) = C (δI - Ψ)^{-1} Γ̂``, whose
  monic denominator ``a(δ)`` and numerators ``N(δ)`` come from Faddeev–LeVerrier; then
  ``δ = w/(1 - wT/2)`` and a polynomial of degree ≤ m in δ becomes
  ``p_w(w) = Σ_k p_k w^k (1 - wT/2)^{m-k}`` (m = 4 for the plant). As T → 0, Ψ → A and
  Γ̂ → B: the continuous plant, without the cancellations of ``z - 1`` at high rates.

The closed loop is then the MISO loop's algebra with the plant ``(a, N)`` and the law
``(p r_q, p r_θ, p c, p̄ d)``, p = (1 - wT/2)^D, p̄ = (1 + wT/2)^D:

    χ     = a p̄ d - p (N_qu r_q + N_θu r_θ)      (Hurwitz in w  ⇔  Schur in z)
    u/n_q = p a r_q / χ,   u/n_θ = p a r_θ / χ,   u/τ = p (r_q N_qτ + r_θ N_θτ + a c) / χ
    q/τ   = (N_qτ p̄ d + p r_θ Δ + p N_qu c) / χ,   Δ = (N_qu N_θτ - N_qτ N_θu)/a

(Δ a polynomial: the plant's 2×2 minors are divisible by a). u is the applied torque.

The objective row is the MISO row ``[w_N u/n_q, w_N u/n_θ, u/τ_ext]`` with the weight
discretised by Tustin as well (w_N evaluated at w): noise on q and θ at the sampling
instants, white in the sampled sense, shaped by the weight filter the implementation
would run; its peak over ν ∈ [0, ∞) is the peak over ω ∈ [0, π/T]. The band compares
the sampled impedance with the continuous reference at the physical frequency:
``|Z(e^{jωT}) / Z_V(jω)|`` at the band's grid points ω_k, i.e. the rational
``Z/Z_V,w`` (the reference evaluated at w) at ``ν_k`` times the per-point factor
``|r_V(jν_k) / r_V(jω_k)|``, ``r_V = M s² + D_V s + K_V`` (`band_correction_db`).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .._aot import strong_jit
from .._errors import InputError
from . import _poly as poly
from ._hold import delta_to_w, hold_plant, law_poles, zoh_law
from ._miso import MISO_LENGTH, MisoLoop, SensorArrays, Sensors, _miso_law, sensor_arrays
from ._siso import reference_polys
from ._types import Controller, Plant, Rational, Reference

Array = jax.Array

#: the most samples of computational delay the padded polynomials carry
MAX_DELAY = 8
#: padded length of the sampled loop's polynomials (the MISO length plus the delay's degree)
SAMPLED_LENGTH = MISO_LENGTH + MAX_DELAY
#: the controller's discretisations
DISCRETISATIONS = ("tustin", "zoh")


class Sampling(NamedTuple):
    """How the controller runs: ``rate`` [Hz], ``delay`` samples of computational delay (0 or more,
    at most `MAX_DELAY`, fractional allowed), the controller's ``discretisation`` ("tustin" or "zoh",
    its zero-order-hold equivalent: `espijax.model._hold.zoh_law`).

    Parameters
    ----------
    rate : float
        The controller's rate [Hz] (default 3000).
    delay : int or float
        Samples of computational delay in [0, `MAX_DELAY`] (default 0); 1.5: the command acts from 1.5
        samples after its reading.
    discretisation : str
        The controller's discretisation: "tustin" (default, s = (2/T)(z-1)/(z+1)) or "zoh" (the
        step-invariant equivalent, its inputs held over a sample).

    Raises
    ------
    Nothing: `check_sampling` checks a concrete one.
    """

    rate: float = 3000.0
    delay: float = 0
    discretisation: str = "tustin"


class SamplingArrays(NamedTuple):
    """`Sampling` as arrays (period T [s], delay as a float count, the discretisation as a flag), so
    Problems vmap.

    Parameters
    ----------
    period : array
        T = 1/rate [s].
    delay : array
        The delay in samples, as a float.
    zoh : array
        1.0: the controller's zero-order-hold equivalent; 0.0 (default): Tustin.

    Raises
    ------
    Nothing.
    """

    period: Array
    delay: Array
    zoh: Array = np.float64(0.0)


def sampling_arrays(sampling: Sampling | SamplingArrays) -> SamplingArrays:
    """Normalise a `Sampling` to `SamplingArrays`; idempotent.

    Parameters
    ----------
    sampling : Sampling or SamplingArrays
        The sampling.

    Returns
    -------
    SamplingArrays
        Its period and delay as arrays.

    Raises
    ------
    Nothing.
    """
    if isinstance(sampling, SamplingArrays):
        return sampling
    return SamplingArrays(
        np.float64(1.0 / float(sampling.rate)),
        np.float64(float(sampling.delay)),
        np.float64(sampling.discretisation == "zoh"),
    )


def check_sampling(sampling: Sampling, sensors: Sensors | None, variants=()) -> None:
    """Refuse a sampling the model cannot run (`InputError`, naming the field): ``rate`` a finite
    number of Hz whose Nyquist frequency π·rate lies above the band's grid (1000 rad/s), ``delay`` a
    whole number 0..`MAX_DELAY`, a known ``discretisation``, and a proper law to discretise: a
    velocity filter (and, with ESπ0 among ``variants``, the jerk filter).

    Parameters
    ----------
    sampling : Sampling
        The sampling to check.
    sensors : Sensors or None
        The law's sensors (its filters must be given).
    variants : sequence of int
        The variants to run (ESπ0 needs the jerk filter).

    Raises
    ------
    InputError
        A rate, delay, discretisation or sensor set the sampled model cannot run, naming the field.
    """
    rate = sampling.rate
    if isinstance(rate, bool) or not isinstance(rate, (int, float, np.floating, np.integer)) or not np.isfinite(rate):
        raise InputError(f"sampling.rate must be a finite number of Hz, got {rate!r}")
    if not np.pi * float(rate) > 1000.0:
        raise InputError(
            f"sampling.rate {float(rate):g} Hz: the Nyquist frequency π·rate must lie above the band's grid "
            "(1000 rad/s), so the rate must exceed 318.31 Hz"
        )
    delay = sampling.delay
    number = isinstance(delay, (int, float, np.integer, np.floating)) and not isinstance(delay, bool)
    if not number or not np.isfinite(delay) or not 0 <= delay <= MAX_DELAY:
        raise InputError(f"sampling.delay must be a number of samples in [0, {MAX_DELAY}], got {delay!r}")
    if sampling.discretisation not in DISCRETISATIONS:
        raise InputError(
            f"sampling.discretisation must be one of {', '.join(DISCRETISATIONS)}, got {sampling.discretisation!r}"
        )
    if sensors is None or sensors.velocity_corner is None:
        raise InputError(
            "the sampled model needs a velocity filter: give velocity_corner (an ideal derivative cannot be sampled)"
        )
    if 0 in [int(v) for v in variants] and sensors.derivative_corner is None:
        raise InputError("the sampled model of ESπ0 needs the jerk filter: give derivative_corner")


def delay_polys(sampling: SamplingArrays) -> tuple[Array, Array]:
    """``(p, p̄) = ((1 - wT/2)^c, (1 + wT/2)^c)``, c = ⌈D⌉, each (MAX_DELAY + 1,); D traced (≤ `MAX_DELAY`)."""
    T, D = sampling.period, sampling.delay
    p = poly.pad(poly.stack(1.0), MAX_DELAY + 1)
    pb = p
    for i in range(MAX_DELAY):
        on = i < D
        p = jnp.where(on, poly.fit(poly.mul(p, poly.stack(1.0, -T / 2)), MAX_DELAY + 1), p)
        pb = jnp.where(on, poly.fit(poly.mul(pb, poly.stack(1.0, T / 2)), MAX_DELAY + 1), pb)
    return p, pb


def sampled_loop(
    variant, c: Controller, plant: Plant, sensors: Sensors | SensorArrays, sampling: Sampling | SamplingArrays
) -> MisoLoop:
    """The sampled closed loop of ESπ``variant`` in w (module docstring), each (SAMPLED_LENGTH,).

    Parameters
    ----------
    variant : int or traced int
        The ESπ variant 0..4.
    c : Controller
        The physical parameters.
    plant : Plant
        The joint (its hold equivalent is formed at the sampling period).
    sensors : Sensors or SensorArrays
        The law's sensors (filters given).
    sampling : Sampling or SamplingArrays
        The rate and delay.

    Returns
    -------
    MisoLoop
        χ and the closed-loop numerators in w, each (SAMPLED_LENGTH,).

    Raises
    ------
    Nothing: the input is not checked here (traceable).
    """
    return _sampled_loop(variant, c, plant, sensor_arrays(sensors), sampling_arrays(sampling))


@strong_jit  # eager callers compile once; inside jit it is inlined (variant, sensors, sampling may be traced)
def _sampled_loop(variant, c: Controller, plant: Plant, sensors: SensorArrays, sampling: SamplingArrays) -> MisoLoop:
    T = sampling.period
    law = _miso_law(variant, c, plant, sensors)
    r_q, r_th, c_tau, d = _discrete_law(law, sampling, law_poles(variant, _controller(c), sensors))
    a, N, delta = hold_plant(plant, T, sampling.delay)
    a, N, delta = delta_to_w(a, T, 4), delta_to_w(N, T, 4), delta_to_w(poly.pad(delta, 5), T, 4)
    p, pb = delay_polys(sampling)
    Ln = SAMPLED_LENGTH
    pr_q, pr_th, pc = poly.mul(p, r_q), poly.mul(p, r_th), poly.mul(p, c_tau)
    pd = poly.mul(pb, d)
    chi = poly.add(poly.mul(a, pd), -poly.mul(N[0, 0], pr_q), -poly.mul(N[1, 0], pr_th), length=Ln)
    return MisoLoop(
        chi=chi,
        u_nq=poly.mul(a, pr_q, length=Ln),
        u_ntheta=poly.mul(a, pr_th, length=Ln),
        u_tau=poly.add(poly.mul(pr_q, N[0, 1]), poly.mul(pr_th, N[1, 1]), poly.mul(a, pc), length=Ln),
        q_tau=poly.add(poly.mul(N[0, 1], pd), poly.mul(pr_th, delta), poly.mul(N[0, 0], pc), length=Ln),
    )


def _controller(c: Controller) -> Controller:
    return Controller(*(jnp.asarray(x, dtype=jnp.float64) for x in c))


def _discrete_law(law, sampling: SamplingArrays, poles):
    """The law in w: Tustin's is the continuous ``(r_q, r_θ, c, d)`` at w; with ``sampling.zoh`` its
    zero-order-hold equivalent (`zoh_law`, fed a harmless law otherwise, so that neither its values nor
    its gradients reach a Tustin loop)."""
    r_q, r_th, c_tau, d = law
    on = sampling.zoh > 0
    L = r_q.shape[-1]
    nums = jnp.stack([r_q, r_th, poly.fit(c_tau, L)])
    dummy = poly.pad(poly.stack(1.0, 1.0), d.shape[-1])
    roots, present = poles
    safe = jnp.where(on, roots, jnp.where(jnp.arange(roots.shape[0]) == 0, -1.0 / sampling.period, 0.0))
    present = jnp.where(on, present, jnp.arange(roots.shape[0]) == 0)
    nz, dz = zoh_law(jnp.where(on, nums, 0.0), jnp.where(on, d, dummy), safe, present, sampling.period)
    nz, dz = poly.fit(nz, L), poly.fit(dz, d.shape[-1])
    return (
        jnp.where(on, nz[0], r_q),
        jnp.where(on, nz[1], r_th),
        jnp.where(on, poly.fit(nz[2], c_tau.shape[-1]), c_tau),
        jnp.where(on, dz, d),
    )


def sampled_transfer_functions(
    variant, c: Controller, plant: Plant, ref: Reference, sensors: Sensors, sampling: Sampling
) -> dict[str, Rational]:
    """The sampled loop's functions as `Rational`s in w (SAMPLED_LENGTH): evaluate them at ``jν``,
    ``ν = sampled_frequency(T, ω)``, for the response at ``z = e^{jωT}``.

    Keys ``u_nq``, ``u_ntheta``, ``D`` (u/τ_ext, u the applied torque), ``q_tau`` (q/τ_ext at the
    sampling instants) and ``Z_over_ZV`` (`sampled_z_over_zv`: the reference evaluated at w).

    Parameters
    ----------
    variant : int
        The ESπ variant 0..4.
    c : Controller
        The physical parameters.
    plant : Plant
        The joint.
    ref : Reference
        The ESπV reference.
    sensors : Sensors
        The law's sensors.
    sampling : Sampling
        The rate and delay.

    Returns
    -------
    dict of str to Rational
        ``u_nq``, ``u_ntheta``, ``D``, ``q_tau``, ``Z_over_ZV``, rational in w.

    Raises
    ------
    Nothing: the input is not checked here.
    """
    lp = sampled_loop(variant, c, plant, sensors, sampling)
    return {
        "u_nq": Rational(lp.u_nq, lp.chi),
        "u_ntheta": Rational(lp.u_ntheta, lp.chi),
        "D": Rational(lp.u_tau, lp.chi),
        "q_tau": Rational(lp.q_tau, lp.chi),
        "Z_over_ZV": sampled_z_over_zv(lp, plant, ref),
    }


def sampled_z_over_zv(lp: MisoLoop, plant: Plant, ref: Reference) -> Rational:
    """``Z/Z_V,w = χ / (q_tau r_V(w))``: the sampled impedance over the reference evaluated at w."""
    refp = reference_polys(Plant(*(jnp.asarray(x, dtype=jnp.float64) for x in plant)), ref)
    return Rational(lp.chi, poly.mul(lp.q_tau, refp, length=SAMPLED_LENGTH))


def sampled_frequency(period, omega) -> Array:
    """``ν = (2/T) tan(ωT/2)``: where the physical frequency ω [rad/s] lies on the w axis.

    Parameters
    ----------
    period : float or array
        T [s].
    omega : array
        Physical frequencies [rad/s], below π/T.

    Returns
    -------
    array
        ν [rad/s] on the w axis.

    Raises
    ------
    Nothing.
    """
    T = jnp.asarray(period, dtype=jnp.float64)
    return 2.0 / T * jnp.tan(jnp.asarray(omega) * T / 2.0)


def physical_frequency(period, nu) -> Array:
    """``ω = (2/T) atan(νT/2)`` [rad/s] of a w-axis frequency ν (∞ ↦ the Nyquist frequency π/T).

    Parameters
    ----------
    period : float or array
        T [s].
    nu : array
        Frequencies on the w axis [rad/s] (inf allowed).

    Returns
    -------
    array
        The physical frequencies ω [rad/s].

    Raises
    ------
    Nothing.
    """
    T = jnp.asarray(period, dtype=jnp.float64)
    return 2.0 / T * jnp.arctan(jnp.asarray(nu) * T / 2.0)


def band_correction_db(period, plant: Plant, ref: Reference, omega) -> Array:
    """``20 log10 |r_V(jν) / r_V(jω)|`` [dB] at ω (...,): turns ``|Z/Z_V,w|(jν)`` into ``|Z(e^{jωT})/Z_V(jω)|``.

    Parameters
    ----------
    period : float or array
        T [s].
    plant : Plant
        The plant (its M enters r_V = M s² + D_V s + K_V).
    ref : Reference
        The ESπV reference.
    omega : array
        Physical frequencies [rad/s].

    Returns
    -------
    array
        The correction [dB], the shape of ``omega``.

    Raises
    ------
    Nothing.
    """
    refp = reference_polys(Plant(*(jnp.asarray(x, dtype=jnp.float64) for x in plant)), ref)
    omega = jnp.asarray(omega)
    nu = sampled_frequency(period, omega)
    return 20.0 * (jnp.log10(jnp.abs(poly.horner(refp, 1j * nu))) - jnp.log10(jnp.abs(poly.horner(refp, 1j * omega))))
