"""The sampled loop: the joint (ZOH) with the Tustin controller at 3 kHz (Section 4.2).

The controller reads the sensors at sample k and applies u_k over [kT, (k+1)T)
(no computational delay); ``u`` is saturated at ±100 N m. The sampled closed
loop is linear without saturation, so its exact frequency response
(`sampled_response`) is what an estimator must recover; it tends to the
continuous MISO response as the rate grows (tested).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .._aot import kernel
from .._errors import InputError, NumericalError
from ..model import Controller, Plant, Sensors, check_controller, check_number, check_problem, check_variant
from ._discrete import Discrete, controller_matrices, plant_matrices, tustin, zoh

Array = jax.Array

#: the testbed's controller rate [Hz] (Section 4.2)
RATE = 3000.0
#: motor torque limit [N m]
SATURATION = 100.0
#: default filters of the virtual testbed [rad/s] (assumptions: the thesis names no corner)
TESTBED_SENSORS = Sensors(velocity_corner=500.0, derivative_corner=500.0)


class Testbed(NamedTuple):
    """The sampled loop: plant ``(Φ, Γ)`` (inputs u, τ_ext) and the Tustin controller.

    Parameters
    ----------
    phi, gamma : numpy.ndarray
        The plant's ZOH matrices Φ (4, 4), Γ (4, 2).
    controller : Discrete
        The Tustin controller.
    rate : float
        [Hz].
    saturation : float
        The torque limit [N m].

    Raises
    ------
    Nothing.
    """

    phi: np.ndarray
    gamma: np.ndarray
    controller: Discrete
    rate: float
    saturation: float


def make_testbed(
    variant: int,
    c: Controller,
    plant: Plant = Plant(),
    sensors: Sensors = TESTBED_SENSORS,
    rate: float = RATE,
    saturation: float = SATURATION,
) -> Testbed:
    """Discretise plant (ZOH) and controller (Tustin) at ``rate`` [Hz]; concrete input checked (`InputError`).

    Parameters
    ----------
    variant : int
        The ESπ variant 0..4.
    c : Controller
        The physical parameters.
    plant : Plant
        The plant simulated, whose M, B, K the law also reads (default: the thesis's).
    sensors : Sensors
        The sensor set (default `TESTBED_SENSORS`); a velocity filter is needed.
    rate : float
        The sampling and controller rate [Hz] (default 3000).
    saturation : float
        The torque limit [N m] on the applied u (default 100; inf: none).

    Returns
    -------
    Testbed
        Φ, Γ of the plant (inputs u, τ_ext), the discrete controller, the rate and the saturation.

    Raises
    ------
    InputError
        Bad variant, controller, plant or sensors, a rate or saturation that is not positive.
    NumericalError
        Matrices that overflow float64.
    """
    variant = check_variant(variant)
    check_controller(variant, c)
    check_problem(plant)
    if not (np.isfinite(check_number("rate", rate)) and rate > 0):
        raise InputError(f"rate must be a positive number of Hz, got {rate!r}")
    if not check_number("saturation", saturation) > 0:
        raise InputError(f"saturation must be a positive torque [N m] (inf: none), got {saturation!r}")
    T = 1.0 / rate
    with np.errstate(all="ignore"):  # an overflow is reported below, as what it is
        phi, gamma = zoh(*plant_matrices(plant), T)
        ctrl = tustin(*controller_matrices(variant, c, plant, sensors), T)
    if not all(np.all(np.isfinite(m)) for m in (phi, gamma, *ctrl)):
        raise NumericalError(
            f"ESπ{variant}: the sampled loop's matrices overflow float64 at {rate:g} Hz; "
            "these parameters cannot be simulated in double precision"
        )
    return Testbed(phi, gamma, ctrl, float(rate), saturation)


def closed_loop_matrices(tb: Testbed):
    """Discrete closed loop, state (x_p, w), inputs (n_q, n_θ, τ_ext), output u (no saturation).

    Parameters
    ----------
    tb : Testbed
        The sampled loop.

    Returns
    -------
    tuple of numpy.ndarray
        (A, B, C, D) of the discrete closed loop.

    Raises
    ------
    Nothing.
    """
    # the controller reads y = Cm x_p + (n_q, n_θ, τ_ext): the inputs enter y one to one
    Cm = np.array([[1.0, 0, 0, 0], [0, 0, 1.0, 0], [0, 0, 0, 0]])  # (q, θ, 0) of x_p
    A, Bc, C, D = tb.controller
    Gu, Gt = tb.gamma[:, :1], tb.gamma[:, 1:]
    A_cl = np.block([[tb.phi + Gu @ D @ Cm, Gu @ C], [Bc @ Cm, A]])
    B_cl = np.vstack([Gu @ D + np.hstack([np.zeros((4, 2)), Gt]), Bc])
    C_cl = np.hstack([D @ Cm, C])
    return A_cl, B_cl, C_cl, D


def sampled_response(tb: Testbed, omega: np.ndarray) -> dict[str, np.ndarray]:
    """Exact frequency responses of the sampled loop at ``z = e^{jωT}``: u/n_q, u/n_θ, u/τ_ext.

    Parameters
    ----------
    tb : Testbed
        The sampled loop.
    omega : numpy.ndarray (n,)
        Frequencies [rad/s], below the Nyquist frequency π·rate.

    Returns
    -------
    dict of str to numpy.ndarray
        Complex (n,) responses ``u_nq``, ``u_ntheta``, ``u_tau``.

    Raises
    ------
    Nothing.
    """
    A, B, C, D = closed_loop_matrices(tb)
    z = np.exp(1j * np.asarray(omega, dtype=float) / tb.rate)
    n = A.shape[0]
    H = np.stack([C @ np.linalg.solve(zk * np.eye(n) - A, B) + D for zk in z])[:, 0, :]
    return {"u_nq": H[:, 0], "u_ntheta": H[:, 1], "u_tau": H[:, 2]}


def is_stable(tb: Testbed) -> bool:
    """All closed-loop eigenvalues strictly inside the unit circle.

    Parameters
    ----------
    tb : Testbed
        The sampled loop.

    Returns
    -------
    bool
        Whether the spectral radius of the closed loop is < 1.

    Raises
    ------
    Nothing.
    """
    return bool(np.max(np.abs(np.linalg.eigvals(closed_loop_matrices(tb)[0]))) < 1.0)


@kernel
def _run(phi, gamma, ctrl: Discrete, saturation, n_q, n_theta, tau):
    Gu, Gt = gamma[:, 0], gamma[:, 1]

    def step(carry, inp):
        xp, w = carry
        nq, nth, tk = inp
        y = jnp.stack([xp[0] + nq, xp[2] + nth, tk])
        u = ctrl.C @ w + ctrl.D @ y
        ua = jnp.clip(u[0], -saturation, saturation)
        return (phi @ xp + Gu * ua + Gt * tk, ctrl.A @ w + ctrl.B @ y), (u[0], ua, xp[0], xp[2])

    carry0 = (jnp.zeros(phi.shape[0]), jnp.zeros(ctrl.A.shape[0]))
    _, (u, ua, q, theta) = jax.lax.scan(step, carry0, (n_q, n_theta, tau))
    return u, ua, q, theta


class Run(NamedTuple):
    """Sampled signals (n,): commanded u, applied (saturated) u, link angle q, motor angle θ
    (the controller read ``(q + n_q, θ + n_θ, τ_ext)`` at each sample).

    Parameters
    ----------
    u, u_applied, q, theta : numpy.ndarray (n,)
        Commanded and applied torque [N m], link and motor angle [rad].

    Raises
    ------
    Nothing.
    """

    u: np.ndarray
    u_applied: np.ndarray
    q: np.ndarray
    theta: np.ndarray


def simulate(tb: Testbed, n_q: np.ndarray, n_theta: np.ndarray | None = None, tau_ext: np.ndarray | None = None) -> Run:
    """Run the sampled loop from rest for the given input samples (each (n,)).

    Parameters
    ----------
    tb : Testbed
        The sampled loop.
    n_q : numpy.ndarray (n,)
        Noise on the measured q [rad].
    n_theta : numpy.ndarray or None
        Noise on the measured θ [rad] (None: 0).
    tau_ext : numpy.ndarray or None
        External torque on the link [N m] (None: 0).

    Returns
    -------
    Run
        The signals.

    Raises
    ------
    Nothing.
    """
    n_q = np.asarray(n_q, dtype=float)
    zeros = np.zeros_like(n_q)
    n_theta = zeros if n_theta is None else np.asarray(n_theta, dtype=float)
    tau_ext = zeros if tau_ext is None else np.asarray(tau_ext, dtype=float)
    ctrl = Discrete(*(jnp.asarray(x) for x in tb.controller))
    out = _run(jnp.asarray(tb.phi), jnp.asarray(tb.gamma), ctrl, tb.saturation, n_q, n_theta, tau_ext)
    return Run(*(np.asarray(x) for x in out))
