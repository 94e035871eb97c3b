"""Tunable controller blocks and the parameters they read.

A block is a proper SISO transfer function whose coefficients are rational in named
parameters. Each block realises itself as ``(A, B, C, D)`` nested lists written with the
four arithmetic operators only, so one description serves both arithmetics: JAX floats
(traced, vmapped, differentiated) for the optimiser and the certificate, and
`fractions.Fraction` for the exact proof (which never runs the float code).

A controller is a sum of blocks, each reading one signal (`Feedback`)::

    u = Σ_b K_b(s) e_b,   e_b = r - y_b (reference=True) or e_b = -y_b (reference=False)

with y_b the measured output the block reads (measurement noise ``n_<y>`` added), or
``e_b = r`` for a pure feedforward block (measure=None). A 3-DoF or MISO controller is
several blocks on several measurements.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

from .._errors import InputError

__all__ = [
    "Block",
    "Feedback",
    "Gain",
    "LeadLag",
    "Param",
    "PID",
    "RationalBlock",
    "TransferFunctionBlock",
]


@dataclass(frozen=True)
class Param:
    """A tunable parameter: its start box ``(lo, hi)``, a log scale (positive quantities, the
    default) or a linear one, and ``fixed`` (a value: the parameter is not tuned)."""

    name: str
    box: tuple[float, float] = (1e-2, 1e2)
    log: bool = True
    fixed: float | None = None

    def __post_init__(self):
        lo, hi = (float(x) for x in self.box)
        if not self.name.isidentifier():
            raise InputError(f"Param {self.name!r}: a name (letters, digits, _) is needed")
        if not (lo < hi) or not all(abs(x) < float("inf") for x in (lo, hi)):
            raise InputError(f"Param {self.name}: box must be finite with lo < hi, got {self.box}")
        if self.log and lo <= 0:
            raise InputError(f"Param {self.name}: a log-scaled box must be positive, got {self.box}")
        if self.fixed is not None and not abs(float(self.fixed)) < float("inf"):
            raise InputError(f"Param {self.name}: fixed must be finite, got {self.fixed}")


def canonical(num: Sequence, den: Sequence):
    """Controllable canonical ``(A, B, C, D)`` of ``num(s)/den(s)`` (descending coefficients,
    len(num) ≤ len(den)), in operator-only arithmetic: floats, JAX arrays or Fractions."""
    n = len(den) - 1
    num = [0] * (n + 1 - len(num)) + list(num)
    a0 = den[0]
    b = [x / a0 for x in num]
    a = [x / a0 for x in den]
    A = [[(1 if j == i + 1 else 0) for j in range(n)] for i in range(n - 1)]
    if n:
        A.append([-a[n - j] for j in range(n)])
    B = [[1 if i == n - 1 else 0] for i in range(n)]
    C = [[b[n - j] - b[0] * a[n - j] for j in range(n)]]
    return A, B, C, [[b[0]]]


@dataclass(frozen=True)
class Block:
    """A proper SISO transfer function ``num(s)/den(s)`` in the parameters ``params``.

    ``coefficients(p)`` returns ``(num, den)`` in descending powers from a mapping of
    parameter values, with the arithmetic operators only. Subclasses fix the form.
    """

    params: tuple[str, ...]
    order: int

    def coefficients(self, p: Mapping):
        raise NotImplementedError

    def realise(self, p: Mapping):
        """``(A, B, C, D)`` nested lists (order × order, order × 1, 1 × order, 1 × 1)."""
        num, den = self.coefficients(p)
        return canonical(num, den)


class Gain(Block):
    """``K(s) = k``."""

    def __init__(self, k: str = "k"):
        super().__init__((k,), 0)

    def coefficients(self, p):
        return [p[self.params[0]]], [1]


class PID(Block):
    """``K(s) = kp + ki/s + kd s/(tf s + 1)``: PID with a first-order derivative filter (time
    constant tf [s]); ``ki=None`` makes it a PD with filter."""

    def __init__(self, kp: str = "kp", ki: str | None = "ki", kd: str = "kd", tf: str = "tf"):
        names = (kp, kd, tf) if ki is None else (kp, ki, kd, tf)
        super().__init__(names, 1 if ki is None else 2)

    def coefficients(self, p):
        if self.order == 1:
            kp, kd, tf = (p[x] for x in self.params)
            return [kp * tf + kd, kp], [tf, 1]
        kp, ki, kd, tf = (p[x] for x in self.params)
        # (kp s (tf s + 1) + ki (tf s + 1) + kd s²) / (s (tf s + 1))
        return [kp * tf + kd, kp + ki * tf, ki], [tf, 1, 0]


class LeadLag(Block):
    """``K(s) = k (s + z) / (s + p)``: a lead for z < p, a lag for z > p."""

    def __init__(self, k: str = "k", zero: str = "z", pole: str = "p"):
        super().__init__((k, zero, pole), 1)

    def coefficients(self, p):
        k, z, q = (p[x] for x in self.params)
        return [k, k * z], [1, q]


class TransferFunctionBlock(Block):
    """A fixed-order ``(b_n s^n + ... + b_0) / (s^n + a_{n-1} s^{n-1} + ... + a_0)`` with free
    coefficients named ``{prefix}b0..b{n}`` and ``{prefix}a0..a{n-1}`` (log-scaled parameters
    keep them positive; give a linear `Param` for a coefficient that may change sign)."""

    def __init__(self, order: int, prefix: str = ""):
        if not (isinstance(order, int) and 0 <= order <= 6):
            raise InputError(f"TransferFunctionBlock: order must be an integer in 0..6, got {order!r}")
        names = tuple(f"{prefix}b{i}" for i in range(order + 1)) + tuple(f"{prefix}a{i}" for i in range(order))
        super().__init__(names, order)

    def coefficients(self, p):
        n = self.order
        b = [p[f"{self.params[0][:-2]}b{i}"] for i in range(n, -1, -1)]
        a = [1] + [p[f"{self.params[0][:-2]}a{i}"] for i in range(n - 1, -1, -1)]
        return b, a


@dataclass(frozen=True, init=False)
class RationalBlock(Block):
    """A block whose coefficients are a user expression rational in the parameters:
    ``coefficients(p) -> (num, den)`` (descending powers), written with ``+ - * /`` and
    numbers only (no ``math``/``numpy`` calls), so it runs on floats, JAX arrays and Fractions."""

    function: Callable = field(default=None, compare=False)

    def __init__(self, params: Sequence[str], order: int, coefficients: Callable):
        object.__setattr__(self, "params", tuple(params))
        object.__setattr__(self, "order", int(order))
        object.__setattr__(self, "function", coefficients)

    def coefficients(self, p):
        num, den = self.function(p)
        num, den = list(num), list(den)
        if len(den) != self.order + 1 or len(num) > len(den):
            raise InputError(
                f"RationalBlock: order {self.order} needs {self.order + 1} denominator coefficients and at most as "
                f"many numerator ones, got {len(num)} and {len(den)}"
            )
        return num, den


@dataclass(frozen=True)
class Feedback:
    """One block of the controller and the signal it reads (module docstring).

    ``measure``: the plant output the block reads (None: a feedforward of r alone);
    ``reference``: the block reads ``r - y`` (True) or ``-y`` (False).
    """

    block: Block
    measure: str | None = None
    reference: bool = True

    def __post_init__(self):
        if self.measure is None and not self.reference:
            raise InputError("Feedback: a block must read a measurement, the reference, or both")
