"""The open-loop plant test: the joint held by a weak PD, driven by a multisine (periodic, so H1 has no
leakage) or band-limited noise on the torque, q and θ recorded with sensor noise: the time series that
`espijax identify` fits (`testbed --signal plant`).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .._aot import kernel
from .._errors import InputError
from ..model import Plant, check_number, check_problem, check_seed
from ._discrete import plant_matrices, zoh
from ._experiment import _check_duration
from ._multisine import multisine, periodic_start
from ._sampled import RATE

#: the weak PD that keeps the rigid-body mode of an open-loop plant test in place: ω0 [rad/s], ζ
PLANT_TEST_PD = (1.0, 0.7)
#: the excitation of a plant test: std of the band-limited torque noise [N m]
PLANT_TEST_TORQUE = 5.0
#: sensor noise on the recorded q and θ of a plant test [W/Hz] (an encoder of ~5e-5 rad at 3 kHz)
PLANT_TEST_SENSOR_PSD = 1e-15
#: the excitations of a plant test; the longest multisine period [s] (its bins 2π/5 rad/s apart) and
#: the fewest periods: H1's coherence from 3 periods is too rough for the fit's weights (they follow
#: the noise, and the residuals of the true plant fail the whiteness test: p = 1e-109 and 4e-10 in two
#: 30 s records, measured), from 6 it is not (p = 0.23, 0.55; 15 periods: 0.65, 0.44)
PLANT_TEST_EXCITATIONS = ("multisine", "noise")
PLANT_TEST_PERIOD = 5.0
PLANT_TEST_PERIODS = 6


def multisine_periods(samples: int, rate: float) -> tuple[int, int]:
    """``(period, periods)`` [samples] of a plant test's multisine over ``samples`` at ``rate``: the fewest
    periods, at least `PLANT_TEST_PERIODS`, none longer than `PLANT_TEST_PERIOD`, that divide the
    samples exactly, if one up to twice that least count does (30 s at 3 kHz: 6 periods of 5 s; 8 s
    at 500 Hz: 8 of 1 s); else that least count, the record cut to ``period · periods`` samples (up to
    periods - 1 fewer than asked).

    Parameters
    ----------
    samples : int
        Samples of the record.
    rate : float
        Sampling rate [Hz].

    Returns
    -------
    tuple of int
        ``(period, periods)``.

    Raises
    ------
    Nothing.
    """
    least = max(PLANT_TEST_PERIODS, math.ceil(samples / (PLANT_TEST_PERIOD * rate) - 1e-9))
    periods = next((p for p in range(least, 2 * least + 1) if samples % p == 0), least)
    return samples // periods, periods


class PlantTest(NamedTuple):
    """An open-loop plant test: samples (n,) of time [s], the motor torque u [N m] and the
    measured q, θ [rad] (sensor noise added), and the PD gains that held the joint.

    Parameters
    ----------
    time, u, q, theta : numpy.ndarray (n,)
        Time [s], motor torque [N m], measured link and motor angles [rad].
    pd : tuple of float
        The PD gains (K_p [N m/rad], K_d [N m s/rad]).

    Raises
    ------
    Nothing.
    """

    time: np.ndarray
    u: np.ndarray
    q: np.ndarray
    theta: np.ndarray
    pd: tuple[float, float]


def plant_test(
    plant: Plant = Plant(),
    seconds: float = 30.0,
    rate: float = RATE,
    torque: float = PLANT_TEST_TORQUE,
    sensor_psd: float = PLANT_TEST_SENSOR_PSD,
    seed: int = 0,
    excitation: str = "multisine",
) -> PlantTest:
    """A torque excitation of the plant without the ESπ controller (``--signal plant``).

    ``excitation``: "multisine" (the default), a random-phase multisine (`multisine`) of standard
    deviation ``torque`` repeated over the record (`multisine_periods`: e.g. 6 periods of 5 s in
    30 s), the joint started in its periodic steady state (`periodic_start`), so every period is the
    same up to the sensor noise and the DFT of a period is leakage-free (identify's H1 of a periodic
    record takes one period per segment, unwindowed); or "noise", white torque noise of that
    standard deviation, band-limited by the sampling, from rest.

    The joint has a rigid-body mode (a pole at s = 0), so a weak PD on the motor angle holds
    it: ``u = r - K_p θ - K_d θ̇`` with ``K_p = (M + B) ω0²``, ``K_d = 2 ζ ω0 (M + B)`` (ω0 =
    1 rad/s, ζ = 0.7: `PLANT_TEST_PD`), far below the joint's resonance. The PD reads the
    true angle (a drive's own loop); the recorded u is the torque applied, so q/u and θ/u
    are the plant's own responses, and the recorded q, θ carry sensor noise of ``sensor_psd``.
    The plant is discretised by zero-order hold at ``rate``.

    Parameters
    ----------
    plant : Plant
        The plant simulated (default: the thesis's).
    seconds : float
        Simulated time [s] (default 30).
    rate : float
        Sampling rate [Hz] (default 3000).
    torque : float
        Standard deviation of the torque noise r [N m], white at the rate (default 5).
    sensor_psd : float
        Sensor noise on the recorded q and θ [W/Hz] (default 1e-15).
    seed : int
        Seed of the noise (default 0).
    excitation : str
        "multisine" (periodic, the default: a leakage-free H1) or "noise" (white).

    Returns
    -------
    PlantTest
        time [s], u [N m], q, θ [rad] (n,) each, and the PD gains (K_p, K_d).

    Raises
    ------
    InputError
        A duration or rate that is not positive, more than `MAX_SAMPLES` samples, a negative ``torque`` or
        ``sensor_psd``, a bad seed or plant.
    """
    check_problem(plant)
    _check_duration(seconds, rate)
    for name, value in (("torque", torque), ("sensor_psd", sensor_psd)):
        if not (np.isfinite(check_number(name, value)) and value >= 0):
            raise InputError(f"{name} must be a non-negative finite number, got {value!r}")
    check_seed(seed)
    if excitation not in PLANT_TEST_EXCITATIONS:
        raise InputError(f"excitation must be one of {', '.join(PLANT_TEST_EXCITATIONS)}, got {excitation!r}")
    n = int(round(seconds * rate))
    inertia = float(plant.M) + float(plant.B)
    w0, zeta = PLANT_TEST_PD
    kp, kd = inertia * w0**2, 2.0 * zeta * w0 * inertia
    phi, gamma = zoh(*plant_matrices(plant), 1.0 / rate)
    rng = np.random.default_rng(seed)
    gain = np.array([0.0, 0.0, kp, kd])
    args = (jnp.asarray(phi), jnp.asarray(gamma[:, 0]), jnp.asarray(gain))
    x0 = np.zeros(phi.shape[0])
    if excitation == "noise":
        r = rng.standard_normal(n) * torque
    else:
        period, periods = multisine_periods(n, rate)
        if period < 4:
            raise InputError(f"seconds: {seconds:g} s at {rate:g} Hz holds no two multisine periods of 4 samples")
        r = multisine(rng, period, periods, torque)
        n = r.size
        closed = phi - np.outer(gamma[:, 0], gain)  # x_{n+1} = (Φ - Γ gᵀ) x_n + Γ r_n
        x_one = x0.copy()
        for rk in r[:period]:  # one period from rest (numpy: no second compiled length)
            x_one = closed @ x_one + gamma[:, 0] * rk
        x0 = periodic_start(closed, x_one, period)
    u, x = _pd_run(*args, jnp.asarray(x0), jnp.asarray(r))
    x = np.asarray(x)
    sensor = np.sqrt(sensor_psd * rate)
    q = x[:, 0] + rng.standard_normal(n) * sensor
    theta = x[:, 2] + rng.standard_normal(n) * sensor
    return PlantTest(np.arange(n) / rate, np.asarray(u), q, theta, (kp, kd))


@kernel
def _pd_run(phi, gamma_u, gain, x0, r):
    """The PD-held plant from ``x0`` under ``r`` (n,): the torques u (n,) and the states (n, 4) before each."""

    def step(x, rk):
        u = rk - gain @ x
        return phi @ x + gamma_u * u, (u, x)

    _, (u, x) = jax.lax.scan(step, x0, r)
    return u, x
