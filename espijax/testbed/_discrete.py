"""Discretisation: the joint by exact zero-order hold, the implemented controller by Tustin (or its hold equivalent).

Plant. The joint (2.12), (2.13) with state ``x_p = (q, q̇, θ, θ̇)`` and inputs
``(u, τ_ext)``: ``Φ = e^{A T}``, ``Γ = ∫_0^T e^{A t} dt B`` (one matrix exponential of
the block matrix ``[[A, B], [0, 0]] T``).

Controller. Written in the time domain as the implementation computes it, not
from the transfer functions of the MISO model: filtered derivatives
``q̇_f = ω_v q_n - ω_v² x_q`` with ``ẋ_q = -ω_v x_q + q_n`` (and θ̇_f alike), the
momentum observer ``τ̂ = K_O (M q̇_f - ξ)``, ``ξ̇ = K(θ_n - q_n) + τ̂``, the τ̇̂
filter, the virtual coordinate q_m and the law (2.16)-(2.19) with q̈, q⃛ from
(3.14), (3.15). This continuous LTI system (inputs ``(q_n, θ_n, τ_meas)``, output
u) is discretised by Tustin's rule ``s = (2/T)(z - 1)/(z + 1)`` in the state-space
form with feedthrough (scipy's ``cont2discrete(method="bilinear")``), or by its zero-order-hold
equivalent (`zoh_controller`: the inputs held over a sample, scipy's ``method="zoh"``).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .._errors import InputError
from ..model import Controller, Plant, Sensors


class Discrete(NamedTuple):
    """A discrete-time LTI system ``w' = A w + B y``, ``u = C w + D y``.

    Parameters
    ----------
    A, B, C, D : numpy.ndarray
        The matrices: (n, n), (n, k), (1, n), (1, k) for k inputs.

    Raises
    ------
    Nothing.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray


def plant_matrices(plant: Plant) -> tuple[np.ndarray, np.ndarray]:
    """Continuous ``(A, B)`` of the joint with its dampers (`Plant`), state (q, q̇, θ, θ̇), inputs (u, τ_ext).

    Parameters
    ----------
    plant : Plant
        The plant.

    Returns
    -------
    tuple of numpy.ndarray
        (A (4, 4), B (4, 2)).

    Raises
    ------
    Nothing: the plant is not checked (a zero inertia gives non-finite entries).
    """
    M, B, K, dK, dth, dq = (float(x) for x in plant)
    A = np.array(
        [
            [0, 1, 0, 0],
            [-K / M, -(dK + dq) / M, K / M, dK / M],
            [0, 0, 0, 1],
            [K / B, dK / B, -K / B, -(dK + dth) / B],
        ],
        dtype=float,
    )
    Bm = np.array([[0, 0], [0, 1 / M], [0, 0], [1 / B, 0]], dtype=float)
    return A, Bm


def zoh(A: np.ndarray, B: np.ndarray, T: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation ``(Φ, Γ)`` via one block matrix exponential.

    Parameters
    ----------
    A, B : numpy.ndarray
        A continuous (A (n, n), B (n, m)).
    T : float
        The sample period [s].

    Returns
    -------
    tuple of numpy.ndarray
        (Φ, Γ) = (e^{AT}, ∫₀^T e^{Aτ} dτ B).

    Raises
    ------
    Nothing.
    """
    n, m = B.shape
    block = np.zeros((n + m, n + m))
    block[:n, :n], block[:n, n:] = A, B
    e = np.asarray(jax.scipy.linalg.expm(jnp.asarray(block * T)))
    return e[:n, :n], e[:n, n:]


def tustin(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, T: float) -> Discrete:
    """Bilinear (Tustin) discretisation with feedthrough: the map ``s = (2/T)(z-1)/(z+1)``.

    Parameters
    ----------
    A, B, C, D : numpy.ndarray
        A continuous state space.
    T : float
        The sample period [s].

    Returns
    -------
    Discrete
        The bilinear discretisation, no pre-warping.

    Raises
    ------
    numpy.linalg.LinAlgError
        I − (T/2) A singular (a pole at s = 2/T).
    """
    ima = np.eye(A.shape[0]) - 0.5 * T * A
    Bd = np.linalg.solve(ima, T * B)
    return Discrete(
        A=np.linalg.solve(ima, np.eye(A.shape[0]) + 0.5 * T * A),
        B=Bd,
        C=np.linalg.solve(ima.T, C.T).T,
        D=D + 0.5 * C @ Bd,
    )


def zoh_controller(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, T: float) -> Discrete:
    """The zero-order-hold (step-invariant) equivalent with feedthrough: the inputs held over a sample,
    ``(e^{AT}, ∫_0^T e^{At} dt B, C, D)``.

    Parameters
    ----------
    A, B, C, D : numpy.ndarray
        A continuous state space.
    T : float
        The sample period [s].

    Returns
    -------
    Discrete
        Its hold equivalent (`zoh`).

    Raises
    ------
    Nothing.
    """
    phi, gamma = zoh(A, B, T)
    return Discrete(A=phi, B=gamma, C=np.asarray(C, dtype=float), D=np.asarray(D, dtype=float))


#: the controller's discretisations, by name
CONTROLLER_DISCRETISATIONS = {"tustin": tustin, "zoh": zoh_controller}


def controller_discretisation(name: str):
    """The discretisation ``(A, B, C, D, T) -> Discrete`` called ``name`` ("tustin" or "zoh").

    Parameters
    ----------
    name : str
        "tustin" or "zoh".

    Returns
    -------
    callable
        `tustin` or `zoh_controller`.

    Raises
    ------
    InputError
        Another name.
    """
    if name not in CONTROLLER_DISCRETISATIONS:
        raise InputError(f"discretisation must be one of {', '.join(CONTROLLER_DISCRETISATIONS)}, got {name!r}")
    return CONTROLLER_DISCRETISATIONS[name]


def controller_matrices(variant: int, c: Controller, plant: Plant, sensors: Sensors, setpoint: bool = False):
    """Continuous ``(A, B, C, D)`` of the implemented controller (module docstring).

    Inputs ``(q_n, θ_n, τ_meas)`` (τ_meas unused with an observer), output u; with
    ``setpoint`` the desired link position q_d comes first, ``(q_d, q_n, θ_n, τ_meas)``:
    it enters the springs to the set point, ``-K_q (q_n - q_d)`` (ESπ0, 3, 4) or the
    virtual coordinate, ``g q_m = K_m q_n + K_q q_d`` (ESπ1, 2), which is K1 of Table 3.3,
    and its derivatives are omitted as the implementation omits them (q_d constant,
    Section 3.5.1). The state layout depends on the variant and the sensors; the
    matrices are the Jacobians of the (linear) time-domain law.

    Parameters
    ----------
    variant : int
        The ESπ variant 0..4.
    c : Controller
        The physical parameters.
    plant : Plant
        The plant whose M, B, K the law reads (its dampers are not in the law).
    sensors : Sensors
        The sensor set; ``velocity_corner`` is required, and ``derivative_corner`` for ESπ0.
    setpoint : bool
        Whether q_d is the first input (default False).

    Returns
    -------
    tuple of numpy.ndarray
        (A, B, C, D), continuous.

    Raises
    ------
    InputError
        No velocity filter, or ESπ0 without a τ̇_ext filter.
    """
    v = int(variant)
    M, B, K = (float(x) for x in plant[:3])  # the controller's model: the plant's dampers are not in the law
    Kq, Km, Dq, Deta, m = (float(x) for x in c)
    if sensors.velocity_corner is None:
        raise InputError(
            "the testbed needs a velocity filter: give velocity_corner (an ideal derivative cannot be sampled)"
        )
    if v == 0 and sensors.derivative_corner is None:
        raise InputError("ESπ0 needs the jerk: give derivative_corner for the τ̇_ext filter")
    wv = float(sensors.velocity_corner)
    observer = sensors.observer_gain is not None
    massive = v in (2, 4)
    names = ["vq", "vth"] + (["xi"] if observer else []) + (["tf"] if v == 0 else [])
    names += [] if v == 0 else (["qm", "dqm"] if massive else ["qm"])

    def law(x, y):
        X = dict(zip(names, x, strict=True))
        qd, qn, thn, tm = y if setpoint else (0.0, *y)
        dq = wv * qn - wv**2 * X["vq"]
        dth = wv * thn - wv**2 * X["vth"]
        dx = {"vq": -wv * X["vq"] + qn, "vth": -wv * X["vth"] + thn}
        if observer:
            KO = float(sensors.observer_gain)
            tau_hat = KO * (M * dq - X["xi"])
            dx["xi"] = K * (thn - qn) + tau_hat
        else:
            tau_hat = tm
        qdd = (K * (thn - qn) + tau_hat) / M  # (3.14)
        if v == 0:
            wf = float(sensors.derivative_corner)
            dtau = wf * tau_hat - wf**2 * X["tf"]
            dx["tf"] = -wf * X["tf"] + tau_hat
            qddd = (K * (dth - dq) + dtau) / M  # (3.15)
            u1, du1, ddu1 = -Kq * (qn - qd) - Dq * dq, -Kq * dq - Dq * qdd, -Kq * qdd - Dq * qddd
        else:
            direct = 0.0 if v in (1, 2) else Kq
            stiff = Km + Kq if v in (1, 2) else Km
            pull = Kq * qd if v in (1, 2) else 0.0  # the set point through K_q on q_m (ESπ1/2)
            qm = X["qm"]
            if massive:
                dqm = X["dqm"]
                ddqm = (Km * qn + pull - stiff * qm - Dq * dqm) / m
                dx["qm"], dx["dqm"] = dqm, ddqm
            else:
                dqm = (Km * qn + pull - stiff * qm) / Dq
                ddqm = (Km * dq - stiff * dqm) / Dq  # q̇_d omitted (q_d constant)
                dx["qm"] = dqm
            u1 = -direct * (qn - qd) - Km * (qn - qm)
            du1 = -direct * dq - Km * (dq - dqm)
            ddu1 = -direct * qdd - Km * (qdd - ddqm)
        u = u1 - Deta * (dth - du1 / K) + (B / K) * ddu1  # (2.16)-(2.19)
        return np.array([dx[k] for k in names], dtype=float), float(u)

    # the law is linear with no constant term, so its Jacobians' columns are its values at unit
    # vectors: the same float operations as forward-mode differentiation, in numpy (an eager
    # jacfwd compiled a small program for each of its operations, ~0.15 s a call)
    n, k = len(names), 4 if setpoint else 3
    at_states = [law(e, np.zeros(k)) for e in np.eye(n)]
    at_inputs = [law(np.zeros(n), e) for e in np.eye(k)]
    A = np.column_stack([dx for dx, _ in at_states])
    Bc = np.column_stack([dx for dx, _ in at_inputs])
    C = np.array([[u for _, u in at_states]])
    D = np.array([[u for _, u in at_inputs]])
    return A, Bc, C, D
