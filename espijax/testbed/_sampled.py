"""The sampled loop: the joint (ZOH) with the Tustin controller at 3 kHz (Section 4.2).

The controller reads the sensors at sample k and computes the command u_k; the motor
applies it, saturated at ``±saturation`` (default 100 N m), over ``[(k+d)T, (k+d+1)T)``:
``d`` whole samples of computational delay (default 0), d registers of the loop's state.
The sensors may be quantised (`Quantisation`): the encoders round q and θ to the nearest
of ``counts`` levels per revolution, the torque sensor τ_ext to multiples of its
resolution; the injected noise is added after the sensor, as on the testbed (Section 4.2.2).
An optional set point q_d passes a step limiter (at most ``setpoint_step`` rad a sample)
before the controller reads it.

Without saturation, quantisation and limiter the sampled closed loop is linear, so its
exact frequency response (`sampled_response`) is what an estimator must recover; it
tends to the continuous MISO response as the rate grows (tested). `quantisation_noise`
predicts the quantisers' share of u by the white-noise model (variance Δ²/12 a sample).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .._aot import kernel
from .._errors import InputError, NumericalError
from ..model import Controller, Plant, Sensors, check_controller, check_number, check_problem, check_variant
from ._discrete import Discrete, controller_discretisation, controller_matrices, plant_matrices, zoh

Array = jax.Array

#: the testbed's controller rate [Hz] (Section 4.2)
RATE = 3000.0
#: motor torque limit [N m]
SATURATION = 100.0
#: the longest computational delay of the testbed [samples]
MAX_DELAY = 1000
#: default filters of the virtual testbed [rad/s] (assumptions: the thesis names no corner)
TESTBED_SENSORS = Sensors(velocity_corner=500.0, derivative_corner=500.0)


class Quantisation(NamedTuple):
    """Sensor resolution: encoder counts per revolution of q and of θ (link side), and the torque
    sensor's step [N m]; None: not quantised. `levels` gives the steps Δ (0: none).

    Parameters
    ----------
    q_counts, theta_counts : int or None
        Encoder counts per revolution of q and of θ (None: not quantised).
    torque_resolution : float or None
        The torque sensor's step [N m] (None: not quantised).

    Raises
    ------
    Nothing.
    """

    q_counts: int | None = None
    theta_counts: int | None = None
    torque_resolution: float | None = None

    def levels(self) -> np.ndarray:
        """``(Δ_q, Δ_θ, Δ_τ)``: 2π/counts [rad] and the torque step [N m]; 0 where not quantised."""
        enc = [0.0 if n is None else 2 * math.pi / n for n in (self.q_counts, self.theta_counts)]
        return np.array([*enc, 0.0 if self.torque_resolution is None else float(self.torque_resolution)])


class Testbed(NamedTuple):
    """The sampled loop: plant ``(Φ, Γ)`` (inputs u, τ_ext), the Tustin controller (inputs q_n, θ_n,
    τ_meas), its set-point column ``(b, d)`` (q_d's column of B and D), the delay and the quantisers.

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
    delay : int
        Computational delay [samples].
    quantisation : Quantisation
        The sensors' resolutions.
    setpoint : tuple of numpy.ndarray
        q_d's columns ``(b, d)`` of the controller's B and D.

    Raises
    ------
    Nothing.
    """

    phi: np.ndarray
    gamma: np.ndarray
    controller: Discrete
    rate: float
    saturation: float
    delay: int = 0
    quantisation: Quantisation = Quantisation()
    setpoint: tuple[np.ndarray, float] | None = None


def _check_options(rate, saturation, delay, quantisation: Quantisation) -> None:
    """The sampled loop's settings: `InputError` naming the first bad one."""
    if not (np.isfinite(check_number("rate", rate)) and rate > 0):
        raise InputError(f"rate must be a positive number of Hz, got {rate!r}")
    if not check_number("saturation", saturation) > 0:
        raise InputError(f"saturation must be a positive torque [N m] (inf: none), got {saturation!r}")
    if isinstance(delay, bool) or not isinstance(delay, int | np.integer) or not 0 <= delay <= MAX_DELAY:
        raise InputError(f"delay must be a whole number of samples in [0, {MAX_DELAY}], got {delay!r}")
    for name in ("q_counts", "theta_counts"):
        n = getattr(quantisation, name)
        if n is not None and (isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1):
            raise InputError(f"{name} must be a positive whole number of counts per revolution, got {n!r}")
    r = quantisation.torque_resolution
    if r is not None and not (np.isfinite(check_number("torque_resolution", r)) and r > 0):
        raise InputError(f"torque_resolution must be a positive finite torque [N m], got {r!r}")


def make_testbed(
    variant: int,
    c: Controller,
    plant: Plant = Plant(),
    sensors: Sensors = TESTBED_SENSORS,
    rate: float = RATE,
    saturation: float = SATURATION,
    delay: int = 0,
    quantisation: Quantisation = Quantisation(),
    discretisation: str = "tustin",
) -> Testbed:
    """Discretise plant (ZOH) and controller (Tustin or ZOH) at ``rate`` [Hz]; concrete input checked (`InputError`).

    ``saturation`` [N m] (inf: none), ``delay`` [samples, 0..`MAX_DELAY`], ``quantisation`` of the sensors.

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
    delay : int
        Computational delay [samples], 0..`MAX_DELAY` (default 0).
    quantisation : Quantisation
        The sensors' resolutions (default: exact sensors).
    discretisation : str
        The controller's: "tustin" (default) or "zoh", its zero-order-hold (step-invariant) equivalent
        ``(e^{A_c T}, ∫_0^T e^{A_c t} dt B_c, C_c, D_c)`` of the time-domain law (`zoh_controller`).

    Returns
    -------
    Testbed
        Φ, Γ of the plant (inputs u, τ_ext), the discrete controller, the rate, the saturation, the delay,
        the quantisers and the set-point columns.

    Raises
    ------
    InputError
        Bad variant, controller, plant or sensors, a rate or saturation that is not positive, a delay out
        of range, an unknown discretisation.
    NumericalError
        Matrices that overflow float64.
    """
    variant = check_variant(variant)
    check_controller(variant, c)
    check_problem(plant)
    _check_options(rate, saturation, delay, quantisation)
    discretise = controller_discretisation(discretisation)
    T = 1.0 / rate
    with np.errstate(all="ignore"):  # an overflow is reported below, as what it is
        phi, gamma = zoh(*plant_matrices(plant), T)
        ctrl = discretise(*controller_matrices(variant, c, plant, sensors), T)
        full = discretise(*controller_matrices(variant, c, plant, sensors, setpoint=True), T)
    if not all(np.all(np.isfinite(m)) for m in (phi, gamma, *ctrl, *full)):
        raise NumericalError(
            f"ESπ{variant}: the sampled loop's matrices overflow float64 at {rate:g} Hz; "
            "these parameters cannot be simulated in double precision"
        )
    setpoint = (full.B[:, 0].copy(), float(full.D[0, 0]))
    return Testbed(phi, gamma, ctrl, float(rate), float(saturation), int(delay), quantisation, setpoint)


def _loop(tb: Testbed):
    """``(A, E, F, C, D)``: the linear loop, state (x_p, w, r_1..r_d), with E the columns of an
    error added to the measurements y = (q, θ, τ_meas), F the column of τ_ext at the link
    (plant only) and u = C x + D e the command."""
    Cm = np.array([[1.0, 0, 0, 0], [0, 0, 1.0, 0], [0, 0, 0, 0]])  # (q, θ, 0) of x_p
    A, Bc, C, D = tb.controller
    Gu, Gt = tb.gamma[:, :1], tb.gamma[:, 1:]
    d, nw = tb.delay, A.shape[0]
    command = np.hstack([D @ Cm, C, np.zeros((1, d))])  # u_k as a row of the state
    if d == 0:
        A_cl = np.block([[tb.phi + Gu @ D @ Cm, Gu @ C], [Bc @ Cm, A]])
        E = np.vstack([Gu @ D, Bc])
    else:  # x_p driven by r_1 (the command of d samples ago); r_i' = r_{i+1}, r_d' = u_k
        shift = np.hstack([np.zeros((d, 4 + nw)), np.eye(d, k=1)])
        shift[-1] = command[0]
        top = np.hstack([tb.phi, np.zeros((4, nw)), Gu, np.zeros((4, d - 1))])
        mid = np.hstack([Bc @ Cm, A, np.zeros((nw, d))])
        A_cl = np.vstack([top, mid, shift])
        E = np.vstack([np.zeros((4, 3)), Bc, np.zeros((d - 1, 3)), D])
    F = np.vstack([Gt, np.zeros((nw + d, 1))])
    return A_cl, E, F, command, D


def closed_loop_matrices(tb: Testbed):
    """Discrete closed loop, state (x_p, w, r_1..r_d), inputs (n_q, n_θ, τ_ext), output the command u
    (no saturation, no quantisation).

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
    A, E, F, C, D = _loop(tb)
    B = E + np.hstack([np.zeros((A.shape[0], 2)), F])
    return A, B, C, D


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
    resolvent = z[:, None, None] * np.eye(n) - A  # (k, n, n): one batched solve
    H = (C @ np.linalg.solve(resolvent, np.broadcast_to(B, (z.size, *B.shape))) + D)[:, 0, :]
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


def quantisation_noise(tb: Testbed) -> dict[str, float]:
    """The white-noise model of the quantisers: the RMS of u they cause [N m].

    Each quantiser's error is white noise of variance Δ²/12 a sample, i.e. of power spectral
    density Δ²/(12 f_s) in `NOISE_PSD`'s convention (variance = PSD × rate: the two-sided
    density on ±f_s/2, half the one-sided one). Its share of u has variance
    ``Δ²/12 · Σ_k h_k²`` (h the loop's impulse response from that measurement to u), the sum
    from the discrete Lyapunov equation ``P = A P Aᵀ + e eᵀ`` (doubling). Returns the RMS per
    sensor (``q``, ``theta``, ``tau``) and ``total`` (independent errors: variances add).

    Parameters
    ----------
    tb : Testbed
        The sampled loop and its quantisers.

    Returns
    -------
    dict of str to float
        RMS of u [N m] per sensor (``q``, ``theta``, ``tau``; 0 where not quantised) and ``total``.

    Raises
    ------
    Nothing.
    """
    A, E, _, C, D = _loop(tb)
    W, Ak = C.T @ C, A.copy()
    for _ in range(64):  # doubling: W = Σ_{k<2^i} A^kᵀ CᵀC A^k; converges since ρ(A) < 1
        step = Ak.T @ W @ Ak
        W, Ak = W + step, Ak @ Ak
        if np.max(np.abs(step)) <= 1e-17 * np.max(np.abs(W)):
            break
    else:
        raise NumericalError("quantisation_noise: the loop's impulse response does not decay (unstable loop)")
    # h_0 = D_j, h_k = C A^(k-1) E_j: Σ h_k² = D_j² + E_jᵀ W E_j
    energy = D[0] ** 2 + np.einsum("ij,ik,kj->j", E, W, E)
    var = tb.quantisation.levels() ** 2 / 12 * energy
    rms = np.sqrt(var)
    return {"q": float(rms[0]), "theta": float(rms[1]), "tau": float(rms[2]), "total": float(np.sqrt(var.sum()))}


@kernel
def _run(phi, gamma, ctrl: Discrete, setpoint, limits, levels, registers, signals):
    """The loop's recursion; ``limits = (saturation, setpoint step)``, ``registers`` (d,) zeros,
    ``signals = (q_d, n_q, n_θ, τ_ext)`` each (n,)."""
    Gu, Gt = gamma[:, 0], gamma[:, 1]
    b_sp, d_sp = setpoint
    saturation, max_step = limits
    safe = jnp.where(levels > 0, levels, 1.0)

    def read(x):  # the sensor: the nearest level (Δ > 0) or the value itself
        return jnp.where(levels > 0, safe * jnp.round(x / safe), x)

    def step(carry, inp):
        xp, w, ref, regs = carry
        qd, nq, nth, tk = inp
        ref = ref + jnp.clip(qd - ref, -max_step, max_step)
        sensed = read(jnp.stack([xp[0], xp[2], tk]))
        y = sensed + jnp.stack([nq, nth, 0.0])
        u = ctrl.C @ w + ctrl.D @ y + d_sp * ref
        queue = jnp.concatenate([regs, jnp.clip(u, -saturation, saturation)])
        ua = queue[0]
        carry = (phi @ xp + Gu * ua + Gt * tk, ctrl.A @ w + ctrl.B @ y + b_sp * ref, ref, queue[1:])
        return carry, (u[0], ua, xp[0], xp[2], y[0], y[1], y[2], ref)

    carry0 = (jnp.zeros(phi.shape[0]), jnp.zeros(ctrl.A.shape[0]), jnp.zeros(()), registers)
    _, out = jax.lax.scan(step, carry0, signals)
    return out


class Run(NamedTuple):
    """Sampled signals (n,): the command u, the torque applied over the sample (saturated, d samples
    late), link angle q, motor angle θ, what the controller read (``q_read``, ``theta_read``,
    ``tau_read``: quantised sensor plus injected noise) and the limited set point.

    Parameters
    ----------
    u, u_applied, q, theta : numpy.ndarray (n,)
        Commanded and applied torque [N m], link and motor angle [rad].
    q_read, theta_read, tau_read : numpy.ndarray (n,)
        What the controller read: quantised sensor plus injected noise [rad, rad, N m].
    q_d : numpy.ndarray (n,)
        The limited set point [rad].

    Raises
    ------
    Nothing.
    """

    u: np.ndarray
    u_applied: np.ndarray
    q: np.ndarray
    theta: np.ndarray
    q_read: np.ndarray
    theta_read: np.ndarray
    tau_read: np.ndarray
    q_d: np.ndarray


def simulate(
    tb: Testbed,
    n_q: np.ndarray,
    n_theta: np.ndarray | None = None,
    tau_ext: np.ndarray | None = None,
    q_d: np.ndarray | None = None,
    setpoint_step: float = math.inf,
) -> Run:
    """Run the sampled loop from rest for the given input samples (each (n,)).

    ``q_d`` the desired link position [rad] (default 0), limited to ``setpoint_step`` [rad] of change
    a sample (inf: a step passes whole); the saturation, delay and quantisers are ``tb``'s.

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
    q_d : numpy.ndarray or None
        The desired link position [rad] (None: 0).
    setpoint_step : float
        The largest change of the set point a sample [rad] (default inf: a step passes whole).

    Returns
    -------
    Run
        The signals.

    Raises
    ------
    InputError
        A signal of another length than ``n_q``.
    """
    n_q = np.asarray(n_q, dtype=float)
    zeros = np.zeros_like(n_q)
    signals = [zeros if s is None else np.asarray(s, dtype=float) for s in (q_d, None, n_theta, tau_ext)]
    signals[1] = n_q
    names = ("q_d", "n_q", "n_theta", "tau_ext")
    for name, sig in zip(names, signals, strict=True):
        if sig.ndim != 1 or sig.shape != n_q.shape:
            raise InputError(f"{name} must be a 1-D array of n_q's {n_q.size} samples, got shape {sig.shape}")
    if not check_number("setpoint_step", setpoint_step) > 0:
        raise InputError(f"setpoint_step must be a positive angle [rad] (inf: none), got {setpoint_step!r}")
    ctrl = Discrete(*(np.asarray(x) for x in tb.controller))
    b, d = tb.setpoint if tb.setpoint is not None else (np.zeros(ctrl.A.shape[0]), 0.0)
    limits = np.array([tb.saturation, float(setpoint_step)])
    out = _run(
        tb.phi,
        tb.gamma,
        ctrl,
        (np.asarray(b), np.float64(d)),
        limits,
        tb.quantisation.levels(),
        np.zeros(tb.delay),
        tuple(signals),
    )
    return Run(*(np.asarray(x) for x in out))


def time_at_limit(run: Run, tb: Testbed) -> dict:
    """The samples whose command exceeds the torque limit (|u| > saturation): count, fraction and seconds.

    Parameters
    ----------
    run : Run
        The simulated signals.
    tb : Testbed
        The loop that ran (its saturation and rate).

    Returns
    -------
    dict
        ``samples`` (count), ``fraction`` (of the run) and ``seconds``.

    Raises
    ------
    Nothing.
    """
    n = int(np.sum(np.abs(run.u) > tb.saturation))
    return {"samples": n, "fraction": n / max(run.u.size, 1), "seconds": n / tb.rate}
