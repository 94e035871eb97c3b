"""Tunable controller blocks and the parameters they read.

A block is a transfer function (proper, unless its ``excess`` says otherwise) whose coefficients are rational in named
parameters. Each block realises itself as ``(A, B, C, D)`` nested lists written with the
four arithmetic operators only, so one description serves both arithmetics: JAX floats
(traced, vmapped, differentiated) for the optimiser and the certificate, and
`fractions.Fraction` for the exact proof (which never runs the float code).

A controller is a sum of blocks, each reading one signal or several (`Feedback`)::

    u = Σ_b Σ_i K_bi(s) e_bi,   e_bi = r - y_bi (reference=True) or e_bi = -y_bi (reference=False)

with y_bi the measured output input i of block b reads (measurement noise ``n_<y>`` added), or
``e = r`` for a pure feedforward (measure=None). A 3-DoF or MISO controller is several blocks
on several measurements, or one block of several inputs over one denominator (`EspiBlock`).
"""

from __future__ import annotations

import copy
import math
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
    """A tunable parameter: its start box ``(lo, hi)`` (where the random starts are drawn; the
    descent may leave it), a log scale (positive quantities, the default) or a linear one,
    ``fixed`` (a value: the parameter is not tuned) and ``bounds`` (``(lo, hi)``, hard limits the
    descent, the polish and the certificate keep: a point outside them is never certified; either
    end may be ±inf; None: unbounded).

    Parameters
    ----------
    name : str
        The parameter's name (letters, digits, _), as the blocks use it.
    box : tuple of float
        The start box (lo, hi), lo < hi (default (0.01, 100)); positive where log-scaled.
    log : bool
        Log scale (default True: positive quantities) or linear.
    fixed : float or None
        A value: the parameter is not tuned (default None).
    bounds : tuple of float or None
        Hard limits (lo, hi), lo < hi, either end ±inf (default None: unbounded); the box must overlap them.

    Raises
    ------
    InputError
        A bad name, a box that is not finite with lo < hi (or not positive on a log scale), a fixed value
        that is not finite, bounds that are not (lo, hi) with lo < hi, miss the box or exclude the fixed value.
    """

    name: str
    box: tuple[float, float] = (1e-2, 1e2)
    log: bool = True
    fixed: float | None = None
    bounds: tuple[float, float] | None = None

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
        if self.bounds is not None:
            b = tuple(float(x) for x in self.bounds)
            if len(b) != 2 or not b[0] < b[1] or b[0] != b[0] or b[1] != b[1]:
                raise InputError(f"Param {self.name}: bounds must be (lo, hi) with lo < hi, got {self.bounds}")
            if self.log and b[0] < 0:
                raise InputError(f"Param {self.name}: a log-scaled parameter's bounds must be ≥ 0, got {self.bounds}")
            if not max(lo, b[0]) < min(hi, b[1]):
                raise InputError(f"Param {self.name}: the box {self.box} must overlap the bounds {self.bounds}")
            if self.fixed is not None and not b[0] <= float(self.fixed) <= b[1]:
                raise InputError(f"Param {self.name}: fixed {self.fixed} lies outside the bounds {self.bounds}")
            object.__setattr__(self, "bounds", b)

    def within(self, value: float) -> bool:
        """Whether a value lies in the bounds (closed; True without bounds)."""
        return self.bounds is None or self.bounds[0] <= value <= self.bounds[1]

    def z_limits(self) -> tuple[float, float]:
        """The bounds in decision units (log or linear): ``(-inf, inf)`` without bounds."""
        lo, hi = self.bounds if self.bounds is not None else (-float("inf"), float("inf"))
        if self.log:
            return (math.log(lo) if lo > 0 else -float("inf"), math.log(hi) if hi < float("inf") else float("inf"))
        return lo, hi


def canonical(nums: Sequence[Sequence], den: Sequence):
    """Observable canonical ``(A, B, C, D)`` of the row ``[num_1, ..., num_k]/den`` (descending
    coefficients, each numerator no longer than den), in operator-only arithmetic: floats, JAX
    arrays or Fractions. ``A`` (n, n), ``B`` (n, k), ``C`` (1, n), ``D`` (1, k), n = len(den) - 1.

    Parameters
    ----------
    nums : sequence of sequence
        The k numerators, descending.
    den : sequence
        The denominator, descending, monic or not.

    Returns
    -------
    tuple
        (A, B, C, D) as nested lists of the input's number type.

    Raises
    ------
    Nothing of its own: a zero leading coefficient of den divides by zero.
    """
    n = len(den) - 1
    a0 = den[0]
    a = [x / a0 for x in den]
    D, B = [], []
    for num in nums:
        b = [0] * (n + 1 - len(num)) + [x / a0 for x in num]
        D.append(b[0])
        B.append([b[i + 1] - b[0] * a[i + 1] for i in range(n)])  # the strictly proper part, s^(n-1) first
    A = [[-a[i + 1] if j == 0 else (1 if j == i + 1 else 0) for j in range(n)] for i in range(n)]
    return A, [[B[k][i] for k in range(len(nums))] for i in range(n)], [[1 if j == 0 else 0 for j in range(n)]], [D]


@dataclass(frozen=True)
class Block:
    """A proper transfer function from ``inputs`` signals to u, ``[num_1, ..., num_k](s)/den(s)``,
    in the parameters ``params``; ``order`` = deg den.

    ``coefficients(p)`` returns ``(num, den)`` (one input) or ``([num_1, ...], den)`` in
    descending powers from a mapping of parameter values; ``exact_coefficients`` is the same in
    `Fraction`s (by default the same operator-only code). Subclasses fix the form.

    Parameters
    ----------
    params : tuple of str
        The parameter names the block reads.
    order : int
        deg den.
    inputs : int
        The signals it reads (default 1).
    excess : int
        How far the numerators' degree may exceed ``order`` (default 0: proper). An improper block
        (ideal derivatives, `EspiSisoBlock`) has no state space: the loop and its proof form it as
        polynomials, on plants whose measured outputs it reads have relative degree ≥ ``excess``.

    Raises
    ------
    Nothing on construction; ``coefficients`` is the subclass's (NotImplementedError here).
    """

    params: tuple[str, ...]
    order: int
    inputs: int = 1
    excess: int = 0

    def coefficients(self, p: Mapping):
        raise NotImplementedError

    def constants(self) -> dict:
        """The block's numbers that are data, not parameters, by their problem-file key (``model`` (M, B, K),
        ``Kv``, a filter corner): what the KKT sensitivity differentiates in (`with_constants`). None here."""
        return {}

    def with_constants(self, values: Mapping) -> Block:
        """A copy of the block whose `constants` are ``values`` (a subset of its keys; floats or traced
        scalars, a sequence for ``model``): for the float path only (no checks, no exact law)."""
        unknown = set(values) - set(self.constants())
        if unknown:
            raise InputError(f"{type(self).__name__}: no constant(s) {', '.join(sorted(unknown))}")
        new = copy.copy(self)
        for k, v in values.items():
            object.__setattr__(new, k, tuple(v) if k == "model" else v)
        return new

    def exact_coefficients(self, p: Mapping):
        return self.coefficients(p)

    def row(self, p: Mapping, exact: bool = False):
        """``([num_1, ...], den)`` whatever the number of inputs."""
        nums, den = self.exact_coefficients(p) if exact else self.coefficients(p)
        return (list(nums) if self.inputs > 1 else [nums]), den

    def realise(self, p: Mapping):
        """``(A, B, C, D)`` nested lists (order × order, order × inputs, 1 × order, 1 × inputs) in
        exact arithmetic (`exact_coefficients`): what the proof reads."""
        return canonical(*self.row(p, exact=True))


class Gain(Block):
    """``K(s) = k``.

    Parameters
    ----------
    k : str
        The gain's parameter name (default "k").

    Raises
    ------
    Nothing.
    """

    def __init__(self, k: str = "k"):
        super().__init__((k,), 0)

    def coefficients(self, p):
        return [p[self.params[0]]], [1]


class PID(Block):
    """``K(s) = kp + ki/s + kd s/(tf s + 1)``: PID with a first-order derivative filter (time
    constant tf [s]); ``ki=None`` makes it a PD with filter.

    Parameters
    ----------
    kp, ki, kd, tf : str or None
        The parameter names (defaults "kp", "ki", "kd", "tf"); ``ki=None``: no integral term.

    Raises
    ------
    Nothing.
    """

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
    """``K(s) = k (s + z) / (s + p)``: a lead for z < p, a lag for z > p.

    Parameters
    ----------
    k, zero, pole : str
        The parameter names of k, z, p (defaults "k", "z", "p").

    Raises
    ------
    Nothing.
    """

    def __init__(self, k: str = "k", zero: str = "z", pole: str = "p"):
        super().__init__((k, zero, pole), 1)

    def coefficients(self, p):
        k, z, q = (p[x] for x in self.params)
        return [k, k * z], [1, q]


class TransferFunctionBlock(Block):
    """A fixed-order ``(b_n s^n + ... + b_0) / (s^n + a_{n-1} s^{n-1} + ... + a_0)`` with free
    coefficients named ``{prefix}b0..b{n}`` and ``{prefix}a0..a{n-1}`` (log-scaled parameters
    keep them positive; give a linear `Param` for a coefficient that may change sign).

    Parameters
    ----------
    order : int
        n, in 0..6.
    prefix : str
        The coefficient names' prefix (default "").

    Raises
    ------
    InputError
        An order outside 0..6.
    """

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
    numbers only (no ``math``/``numpy`` calls), so it runs on floats, JAX arrays and Fractions.

    Parameters
    ----------
    params : sequence of str
        The parameter names the expression reads.
    order : int
        deg den.
    coefficients : callable
        p -> (num, den), descending, operators only.
    source : object or None
        Plain data that defines ``coefficients`` (a problem file's expression texts): problems with equal
        sources share their compiled programs, across processes too. None (default): the function is
        opaque, and a problem holding the block compiles its own programs.

    Raises
    ------
    InputError
        Not on construction: ``coefficients(p)``, where the expression gives the wrong number of
        coefficients for ``order``.
    """

    function: Callable = field(default=None, compare=False)
    source: object = field(default=None, compare=False)

    def __init__(self, params: Sequence[str], order: int, coefficients: Callable, source=None):
        object.__setattr__(self, "params", tuple(params))
        object.__setattr__(self, "order", int(order))
        object.__setattr__(self, "inputs", 1)
        object.__setattr__(self, "function", coefficients)
        object.__setattr__(self, "source", source)

    def content(self):
        """What defines the block, as plain data (None: an opaque function); see ``source``."""
        return None if self.source is None else (self.params, self.order, self.source)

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
    """One block of the controller and the signals it reads (module docstring).

    ``measure``: the plant output the block reads (None: a feedforward of r alone), or one per
    input of a block with several; ``reference``: the block reads ``r - y`` (True) or ``-y``
    (False), one flag for all inputs or one per input.

    Parameters
    ----------
    block : Block
        The block.
    measure : str or None or tuple
        As above (default None).
    reference : bool or tuple of bool
        As above (default True).

    Raises
    ------
    InputError
        Counts that do not match the block's inputs, an input reading neither a measurement nor the
        reference, a reference flag that is not a bool.
    """

    block: Block
    measure: str | None | tuple = None
    reference: bool | tuple = True

    def __post_init__(self):
        k = self.block.inputs
        meas = self.measure if isinstance(self.measure, tuple | list) else (self.measure,) * (1 if k == 1 else 0)
        refs = self.reference if isinstance(self.reference, tuple | list) else (self.reference,) * k
        if len(meas) != k or len(refs) != k:
            raise InputError(f"Feedback: the block reads {k} signals: give {k} measurements and reference flags")
        for m, r in zip(meas, refs, strict=True):
            if m is None and not r:
                raise InputError("Feedback: a block input must read a measurement, the reference, or both")
            if not isinstance(r, bool):
                raise InputError(f"Feedback: reference must be true or false, got {r!r}")
        object.__setattr__(self, "measure", tuple(meas) if k > 1 else meas[0])
        object.__setattr__(self, "reference", tuple(refs) if k > 1 else refs[0])

    @property
    def reads(self) -> tuple[tuple[str | None, bool], ...]:
        """``(measurement, reads r)`` of each input of the block."""
        if self.block.inputs == 1:
            return ((self.measure, self.reference),)
        return tuple(zip(self.measure, self.reference, strict=True))
