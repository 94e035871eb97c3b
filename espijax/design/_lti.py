"""Plants of a general design problem: linear time-invariant systems with named inputs and outputs.

A plant is a state space ``x' = A x + B w,  y = C x + D w`` (float64 numpy arrays) whose
inputs and outputs carry names. One input is the actuator (``u`` by default); the others
are exogenous (external torques, disturbances). Outputs are what can be measured or
weighted: positions, velocities, spring torques, accelerations.

The closed loop keeps every state of the plant (its characteristic polynomial is
``det(sI - A)`` times the controller's, minus the feedback terms), so an uncontrollable or
unobservable unstable mode is never cancelled away.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .._errors import InputError

__all__ = ["LTI", "as_lti", "flexible_joint", "mass_chain", "rigid_joint", "state_space", "transfer_function"]

#: largest plant order a design problem takes (the closed loop's polynomials stay accurate in float64)
MAX_PLANT_ORDER = 12


@dataclass(frozen=True, eq=False)
class LTI:
    """A state-space plant with named signals.

    ``A`` (n, n), ``B`` (n, m), ``C`` (p, n), ``D`` (p, m), float64; ``inputs`` (m names) and
    ``outputs`` (p names), each unique. Units are the user's (SI throughout espijax's
    built-ins: rad, rad/s, N m, kg m²).

    Parameters
    ----------
    A, B, C, D : numpy.ndarray
        The matrices, float64.
    inputs, outputs : tuple of str
        The signal names.

    Raises
    ------
    Nothing on construction; the builders (`state_space`, ...) check their input.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]

    @property
    def order(self) -> int:
        """n, the number of states."""
        return self.A.shape[0]

    def input_index(self, name: str) -> int:
        """Column of the input ``name`` (`InputError` naming the known inputs otherwise)."""
        if name not in self.inputs:
            raise InputError(f"plant input {name!r} unknown: the plant's inputs are {', '.join(self.inputs)}")
        return self.inputs.index(name)

    def output_index(self, name: str) -> int:
        """Row of the output ``name`` (`InputError` naming the known outputs otherwise)."""
        if name not in self.outputs:
            raise InputError(f"plant output {name!r} unknown: the plant's outputs are {', '.join(self.outputs)}")
        return self.outputs.index(name)


def _names(names, count: int, what: str) -> tuple[str, ...]:
    names = tuple(str(x) for x in names)
    if len(names) != count:
        raise InputError(f"{what}: {count} names needed, got {len(names)}")
    if len(set(names)) != len(names):
        raise InputError(f"{what}: names must be unique, got {', '.join(names)}")
    for x in names:
        if not x.isidentifier():
            raise InputError(f"{what}: {x!r} is not a name (letters, digits and _, not starting with a digit)")
    return names


def _matrix(x, shape: tuple[int, int], what: str) -> np.ndarray:
    try:
        a = np.array(x, dtype=np.float64).reshape(shape) if np.size(x) else np.zeros(shape)
    except (TypeError, ValueError):
        raise InputError(f"plant {what}: a real matrix of shape {shape} is needed") from None
    if not np.all(np.isfinite(a)):
        raise InputError(f"plant {what}: every entry must be finite")
    return a


def state_space(A, B, C, D, inputs: Sequence[str], outputs: Sequence[str]) -> LTI:
    """The plant ``x' = A x + B w, y = C x + D w`` with named inputs and outputs.

    Raises `InputError` for shapes that do not fit, non-finite entries, more than
    `MAX_PLANT_ORDER` states, or names that are not unique identifiers.

    Parameters
    ----------
    A, B, C, D : array_like
        (n, n), (n, m), (p, n), (p, m) matrices.
    inputs : sequence of str
        m input names.
    outputs : sequence of str
        p output names.

    Returns
    -------
    LTI
        The plant.

    Raises
    ------
    InputError
        Shapes that do not fit, non-finite entries, more than `MAX_PLANT_ORDER` states, names that are not
        unique identifiers.
    """
    A = np.asarray(A, dtype=np.float64) if np.size(A) else np.zeros((0, 0))
    n = A.shape[0] if A.ndim == 2 and A.shape[0] == A.shape[1] else -1
    if n < 0:
        raise InputError(f"plant A: a square matrix is needed, got shape {np.shape(A)}")
    if n > MAX_PLANT_ORDER:
        raise InputError(f"plant A: at most {MAX_PLANT_ORDER} states, got {n}")
    m, p = len(inputs), len(outputs)
    lti = LTI(
        _matrix(A, (n, n), "A"),
        _matrix(B, (n, m), "B"),
        _matrix(C, (p, n), "C"),
        _matrix(D, (p, m), "D"),
        _names(inputs, m, "plant inputs"),
        _names(outputs, p, "plant outputs"),
    )
    return lti


def _positive(name: str, x) -> float:
    x = float(x)
    if not (np.isfinite(x) and x > 0):
        raise InputError(f"plant {name}: a positive finite number is needed, got {x!r}")
    return x


def _nonnegative(name: str, x) -> float:
    x = float(x)
    if not (np.isfinite(x) and x >= 0):
        raise InputError(f"plant {name}: a non-negative finite number is needed, got {x!r}")
    return x


def flexible_joint(
    M: float = 1.0, B: float = 0.598, K: float = 374.0, dK: float = 0.0, dtheta: float = 0.0, dq: float = 0.0
) -> LTI:
    """The thesis's flexible joint (`espijax.Plant`'s equations), states (q, q', θ, θ')::

        M q'' = K (θ - q) + dK (θ' - q') - dq q' + τ_ext
        B θ'' = u - K (θ - q) - dK (θ' - q') - dtheta θ'

    Inputs ``u`` (motor torque [N m]) and ``tau_ext`` (external torque on the link [N m]).
    Outputs ``q``, ``theta`` [rad], ``dq_dt``, ``dtheta_dt`` [rad/s], ``tau`` (the spring torque
    ``K (θ - q) + dK (θ' - q')`` a torque sensor reads [N m]) and ``ddq`` (the link acceleration an
    accelerometer reads [rad/s²], which has a feedthrough from ``tau_ext``) and ``tau_ext_measured``
    (τ_ext itself, as the thesis's torque-sensor model of the MISO law reads it).

    Parameters
    ----------
    M, B : float
        Link and motor inertia [kg m²] (default 1, 0.598).
    K : float
        Joint stiffness [N m/rad] (default 374).
    dK, dtheta, dq : float
        Dampers [N m s/rad]: parallel to the spring, motor, link (default 0).

    Returns
    -------
    LTI
        Four states, inputs (u, tau_ext), the outputs above.

    Raises
    ------
    InputError
        Matrices that are not finite (a zero inertia), through `state_space`; values are not range-checked.
    """
    M, B, K = _positive("M", M), _positive("B", B), _positive("K", K)
    dK, dtheta, dq = _nonnegative("dK", dK), _nonnegative("dtheta", dtheta), _nonnegative("dq", dq)
    A = [
        [0, 1, 0, 0],
        [-K / M, -(dK + dq) / M, K / M, dK / M],
        [0, 0, 0, 1],
        [K / B, dK / B, -K / B, -(dK + dtheta) / B],
    ]
    Bm = [[0, 0], [0, 1 / M], [0, 0], [1 / B, 0]]
    C = [[1, 0, 0, 0], [0, 0, 1, 0], [0, 1, 0, 0], [0, 0, 0, 1], [-K, -dK, K, dK], A[1], [0, 0, 0, 0]]
    D = [[0, 0]] * 5 + [[0, 1 / M], [0, 1]]
    outputs = ("q", "theta", "dq_dt", "dtheta_dt", "tau", "ddq", "tau_ext_measured")
    return state_space(A, Bm, C, D, ("u", "tau_ext"), outputs)


def rigid_joint(J: float = 1.598, d: float = 0.0) -> LTI:
    """A rigid joint ``J q'' = u + τ_ext - d q'`` (inertia J [kg m²], viscous friction d [N m s/rad]).

    Inputs ``u``, ``tau_ext``; outputs ``q``, ``dq_dt`` and ``ddq``.

    Parameters
    ----------
    J : float
        Inertia [kg m²] (default 1.598, the thesis's M + B).
    d : float
        Viscous friction [N m s/rad] (default 0).

    Returns
    -------
    LTI
        Two states (q, q').

    Raises
    ------
    InputError
        Matrices that are not finite (a zero inertia), through `state_space`.
    """
    J, d = _positive("J", J), _nonnegative("d", d)
    A = [[0, 1], [0, -d / J]]
    return state_space(
        A, [[0, 0], [1 / J, 1 / J]], [[1, 0], [0, 1], A[1]], [[0, 0], [0, 0], [1 / J, 1 / J]],
        ("u", "tau_ext"), ("q", "dq_dt", "ddq"),
    )  # fmt: skip


def mass_chain(masses: Sequence[float], springs: Sequence[float], dampers: Sequence[float] | None = None) -> LTI:
    """N inertias in a chain, joined by N - 1 springs (and parallel dampers); states (q_i, q_i').

    The actuator ``u`` drives the first inertia, ``tau_ext`` acts on the last. Outputs
    ``q1``..``qN`` and ``dq1``..``dqN``. ``flexible_joint(M, B, K)`` is ``mass_chain([B, M], [K])``
    with its signals renamed.

    Parameters
    ----------
    masses : sequence of float
        The N inertias [kg m²].
    springs : sequence of float
        The N - 1 stiffnesses [N m/rad].
    dampers : sequence of float or None
        The N - 1 parallel dampers [N m s/rad] (None: 0).

    Returns
    -------
    LTI
        2N states.

    Raises
    ------
    InputError
        Lengths that do not fit; matrices that are not finite, through `state_space`.
    """
    ms = [_positive(f"masses[{i}]", x) for i, x in enumerate(masses)]
    ks = [_positive(f"springs[{i}]", x) for i, x in enumerate(springs)]
    ds = [0.0] * len(ks) if dampers is None else [_nonnegative(f"dampers[{i}]", x) for i, x in enumerate(dampers)]
    N = len(ms)
    if N < 1 or len(ks) != N - 1 or len(ds) != N - 1:
        raise InputError(f"mass_chain: N masses need N - 1 springs and dampers, got {N}, {len(ks)}, {len(ds)}")
    stiff, damp = np.zeros((N, N)), np.zeros((N, N))
    for i, (k, d) in enumerate(zip(ks, ds, strict=True)):
        for mat, v in ((stiff, k), (damp, d)):
            mat[i, i] += v
            mat[i + 1, i + 1] += v
            mat[i, i + 1] -= v
            mat[i + 1, i] -= v
    inv_m = np.diag(1.0 / np.asarray(ms))
    A = np.zeros((2 * N, 2 * N))
    A[0::2, 1::2] = np.eye(N)
    A[1::2, 0::2] = -inv_m @ stiff
    A[1::2, 1::2] = -inv_m @ damp
    Bm = np.zeros((2 * N, 2))
    Bm[1, 0] = 1 / ms[0]
    Bm[2 * N - 1, 1] = 1 / ms[-1]
    C = np.eye(2 * N)[np.r_[0 : 2 * N : 2, 1 : 2 * N : 2]]
    names = tuple(f"q{i + 1}" for i in range(N)) + tuple(f"dq{i + 1}" for i in range(N))
    return state_space(A, Bm, C, np.zeros((2 * N, 2)), ("u", "tau_ext"), names)


def _descending_trimmed(c, what: str) -> np.ndarray:
    c = np.atleast_1d(np.asarray(c, dtype=np.float64))
    if c.ndim != 1 or not np.all(np.isfinite(c)):
        raise InputError(f"{what}: a finite coefficient vector is needed")
    nz = np.flatnonzero(c)
    if not nz.size:
        raise InputError(f"{what}: the zero polynomial")
    return c[nz[0] :]


def transfer_function(num, den, inputs=("u",), outputs=("y",)) -> LTI:
    """The controllable canonical realisation of one SISO ``num(s)/den(s)`` (numpy's descending
    coefficients, as scipy.signal and python-control give them). Proper only.

    Parameters
    ----------
    num, den : array_like
        Descending coefficients; deg num ≤ deg den.
    inputs, outputs : sequence of str
        One name each (default ("u",) and ("y",)).

    Returns
    -------
    LTI
        The realisation.

    Raises
    ------
    InputError
        An improper function, non-finite coefficients, names that are not unique identifiers.
    """
    num = _descending_trimmed(num, "transfer_function num")
    den = _descending_trimmed(den, "transfer_function den")
    n = den.size - 1
    if num.size - 1 > n:
        raise InputError("transfer_function: the numerator's degree exceeds the denominator's (improper)")
    num, den = np.concatenate([np.zeros(n + 1 - num.size), num]) / den[0], den / den[0]
    A = np.zeros((n, n))
    if n:
        A[:-1, 1:] = np.eye(n - 1)
        A[-1] = -den[:0:-1]
    Bm = np.zeros((n, 1))
    if n:
        Bm[-1, 0] = 1.0
    d = num[0]
    C = (num[:0:-1] - d * den[:0:-1])[None, :]
    return state_space(A, Bm, C, [[d]], inputs, outputs)


def as_lti(system, inputs: Sequence[str] | None = None, outputs: Sequence[str] | None = None) -> LTI:
    """An `LTI` from a python-control or scipy.signal object, duck-typed (neither is imported).

    Anything with ``A, B, C, D`` matrices (``control.StateSpace``, ``scipy.signal.StateSpace``)
    is taken as a state space; a SISO object with ``num``/``den`` (``scipy.signal.TransferFunction``,
    ``control.TransferFunction``) is realised (`transfer_function`). Signal names default to
    ``u``, ``w1``, ... and ``y1``, ...: name them to use them in goals.

    Parameters
    ----------
    system : object
        A state space (attributes A, B, C, D) or a SISO transfer function (num, den).
    inputs, outputs : sequence of str or None
        Signal names (None: u, w1, ... and y1, ...).

    Returns
    -------
    LTI
        The plant.

    Raises
    ------
    InputError
        An object that is neither, or whose matrices do not fit (`state_space`).
    """
    if isinstance(system, LTI):
        return system
    if all(hasattr(system, k) for k in "ABCD"):
        A, B, C, D = (np.asarray(getattr(system, k), dtype=np.float64) for k in "ABCD")
        m, p = np.atleast_2d(B).shape[1] if np.size(B) else D.shape[1], np.atleast_2d(C).shape[0]
        ins = inputs or ("u",) + tuple(f"w{i}" for i in range(1, m))
        outs = outputs or tuple(f"y{i + 1}" for i in range(p))
        return state_space(A, B, C, D, ins, outs)
    num, den = getattr(system, "num", None), getattr(system, "den", None)
    if num is None or den is None:
        raise InputError("as_lti: a state space (A, B, C, D) or a transfer function (num, den) is needed")
    while isinstance(num, list | tuple) and len(num) == 1 and isinstance(num[0], list | tuple | np.ndarray):
        num = num[0]  # python-control's nested [[array]] of a SISO system
    while isinstance(den, list | tuple) and len(den) == 1 and isinstance(den[0], list | tuple | np.ndarray):
        den = den[0]
    return transfer_function(num, den, inputs or ("u",), outputs or ("y",))
