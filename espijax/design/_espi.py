"""The ESπ controller family as a built-in block of a design problem: the implementation law.

`EspiBlock` is the law (2.16)–(2.19) of ESπ0–4 as implemented (Section 3.4, `espijax.miso_loop`):
it reads the link and motor encoders q and θ and an external-torque measurement (a torque sensor),
or estimates τ_ext with a momentum observer of gain K_O or from a link accelerometer, differentiates through first-order
filters ``ω_v s/(s + ω_v)`` (and ``ω_f s/(s + ω_f)`` for τ̇̂), and has the virtual spring, damper
and mass of its variant. Cleared of its internal signals (q_m, τ̂) it is one row over one
denominator, ``u = (r_q q_n + r_θ θ_n + c τ_meas)/d`` with ``d = L g o`` (filters, virtual
coordinate, observer), exactly as the MISO loop forms it:

- float path: `espijax.model`'s MISO law (the polynomials the MISO noise model uses);
- exact path: the proof stage's law over Q(s) (the same equations, written independently),
  q_m and τ̂ eliminated, every coefficient brought to the same ``d``.

The parameters are the physical (free) set, named ``Kq, Km, Dq, Deta, m`` (those the variant
uses); the controller's model of the joint (M, B, K) is data of the block, not tuned. The law
must be proper (a finite velocity corner; ESπ0 also needs the τ̇̂ corner): ideal derivatives are
refused.
"""

from __future__ import annotations

from fractions import Fraction

import jax
import jax.numpy as jnp
import numpy as np

from .._errors import InputError
from ..model import Controller, Plant, Sensors, sensor_arrays
from ..model import poly as fpoly
from ..model._miso import _miso_law
from ..proof._loops import _filter, _law
from ..proof._poly import RationalFunction as RF
from ..proof._poly import divmod_poly, mul, poly, trim
from ._blocks import Block

__all__ = ["EspiBlock"]

_USES = {0: ("Kq", "Dq", "Deta"), 1: ("Kq", "Km", "Dq", "Deta"), 3: ("Kq", "Km", "Dq", "Deta")}


class EspiBlock(Block):
    """ESπ``variant`` (0..4) as implemented: reads (q, θ, τ_meas) with a torque sensor, (q, θ)
    with an observer (``observer_gain`` K_O [1/s]), or (q, θ, q̈_meas) with an accelerometer
    (``accelerometer=True``: ``τ̂ = M q̈_meas - K (θ_n - q_n)``, the estimate Chapter 5 proposes);
    ``velocity_corner`` ω_v and ``derivative_corner`` ω_f [rad/s]; ``model`` (M, B, K) the
    controller's joint model [kg m², kg m², N m/rad].

    Parameters
    ----------
    variant : int
        0..4.
    velocity_corner : float
        ω_v [rad/s].
    derivative_corner : float or None
        ω_f [rad/s] (ESπ0; None: none).
    observer_gain : float or None
        K_O [1/s] (None: a torque sensor or the accelerometer).
    model : tuple of float
        (M, B, K) (default the thesis's).
    accelerometer : bool
        Estimate τ_ext from q̈_meas (default False).

    Raises
    ------
    InputError
        A variant outside 0..4, a value that is not positive and finite, no velocity corner (an ideal
        derivative makes the law improper), ESπ0 without ω_f, an observer together with the accelerometer.
    """

    def __init__(
        self,
        variant: int,
        velocity_corner: float,
        derivative_corner: float | None = None,
        observer_gain: float | None = None,
        model: tuple[float, float, float] = (1.0, 0.598, 374.0),
        accelerometer: bool = False,
    ):
        if variant not in range(5) or isinstance(variant, bool):
            raise InputError(f"EspiBlock: variant must be 0..4, got {variant!r}")
        for name, x in (("velocity_corner", velocity_corner), ("derivative_corner", derivative_corner),
                        ("observer_gain", observer_gain), *zip(("M", "B", "K"), model, strict=True)):  # fmt: skip
            if x is not None and not (isinstance(x, int | float) and np.isfinite(x) and x > 0):
                raise InputError(f"EspiBlock {name}: a positive finite number is needed, got {x!r}")
        if accelerometer and observer_gain is not None:
            raise InputError("EspiBlock: the torque estimate comes from an observer or an accelerometer, not both")
        if velocity_corner is None:
            raise InputError("EspiBlock: an ideal derivative makes the law improper: give velocity_corner")
        jerk = derivative_corner is not None
        if variant == 0 and not jerk:
            raise InputError("EspiBlock: ESπ0 differentiates the torque estimate: give derivative_corner")
        g_order = {0: 0, 1: 1, 3: 1}.get(variant, 2)
        order = 1 + int(jerk) + g_order + (1 + 1 if observer_gain is not None else 0)
        params = _USES.get(variant, ("Kq", "Km", "Dq", "Deta", "m"))
        super().__init__(params, order, 2 if observer_gain is not None else 3)
        object.__setattr__(self, "variant", int(variant))
        object.__setattr__(self, "sensors", Sensors(observer_gain, derivative_corner, velocity_corner))
        object.__setattr__(self, "model", tuple(float(x) for x in model))
        object.__setattr__(self, "accelerometer", bool(accelerometer))
        self._check_proper()

    def constants(self) -> dict:
        """``model`` (M, B, K) and the corners and observer gain it has (file keys), the block's data."""
        corners = {k: getattr(self.sensors, k) for k in ("velocity_corner", "derivative_corner", "observer_gain")}
        return {"model": self.model} | {k: v for k, v in corners.items() if v is not None}

    def with_constants(self, values) -> EspiBlock:
        """A copy with ``values`` for some of its `constants` (traced or not): the float law only."""
        new = super().with_constants({k: v for k, v in values.items() if k not in self.sensors._fields})
        given = {k: v for k, v in values.items() if k in self.sensors._fields}
        if set(given) - set(self.constants()):  # a corner the block does not have (None: static structure)
            raise InputError(f"EspiBlock: no constant(s) {', '.join(sorted(set(given) - set(self.constants())))}")
        object.__setattr__(new, "sensors", self.sensors._replace(**given))
        return new

    def _controller(self, p, zero):
        get = lambda k: p[k] if k in self.params else zero  # noqa: E731
        return Controller(get("Kq"), get("Km"), get("Dq"), get("Deta"), get("m"))

    def coefficients(self, p):
        c = self._controller(p, 0.0)
        r_q, r_th, c_tau, d = _miso_law(self.variant, c, Plant(*self.model), sensor_arrays(self.sensors))
        n = self.order
        desc = lambda x: [x[k] for k in range(n, -1, -1)]  # noqa: E731 - ascending padded -> descending
        nums = [r_q, r_th] if self.inputs == 2 else [r_q, r_th, c_tau]
        if self.accelerometer:  # τ̂ = M a - K (θ - q): the torque row recombined
            M, _, K = self.model
            nums = [fpoly.add(r_q, K * c_tau), fpoly.add(r_th, -K * c_tau), M * c_tau]
        return [desc(-x) for x in nums], desc(d)  # each input reads -y: u = Σ r_i y_i / d

    def exact_coefficients(self, p):
        c = {k: Fraction(p[k]) if k in self.params else Fraction(0) for k in ("Kq", "Km", "Dq", "Deta", "m")}
        M, B, K = (Fraction(x) for x in self.model)
        obs, jerk, vel = self.sensors.observer_gain, self.sensors.derivative_corner, self.sensors.velocity_corner
        V, F = _filter(Fraction(vel)), _filter(None if jerk is None else Fraction(jerk))
        form = _law(self.variant, c, (M, B, K), V, F)
        series = self.variant in (1, 2)
        g = poly(1) if self.variant == 0 else poly(c["Km"] + (c["Kq"] if series else 0), c["Dq"],
                                                     c["m"] if self.variant in (2, 4) else 0)  # fmt: skip
        zero = RF.of(())
        a_q, a_th = form.get("qn", zero), form.get("thn", zero)
        if self.variant:
            a_q = a_q + form.get("qm", zero) * RF.of(poly(c["Km"]), g)  # g q_m = K_m q_n
        tau = form.get("tauhat", zero)
        if self.accelerometer:  # τ̂ = M a - K (θ - q)
            row = [a_q + tau * RF.of(poly(K)), a_th + tau * RF.of(poly(-K)), tau * RF.of(poly(M))]
            o = poly(1)
        elif obs is None:
            row = [a_q, a_th, tau]
            o = poly(1)
        else:  # (s + K_O) τ̂ = K_O (M s V q_n + K q_n - K θ_n)
            KO = Fraction(obs)
            est = RF.of(poly(KO), poly(KO, 1))
            row = [a_q + tau * est * (RF.of(poly(0, M)) * V + RF.of(poly(K))), a_th + tau * est * RF.of(poly(-K))]
            o = mul(poly(KO, 1), V.den)
        d = mul(V.den, F.den if jerk is not None else poly(1), g, o)
        nums = []
        for f in row:
            q, r = divmod_poly(mul(f.num, d), f.den)
            if r:
                raise ArithmeticError("EspiBlock: a coefficient's denominator does not divide d")
            nums.append(q)
        top = max(self.order, *(len(trim(x)) - 1 for x in nums))  # above the order only if improper
        desc = lambda x: [x[k] if k < len(x) else Fraction(0) for k in range(top, -1, -1)]  # noqa: E731
        return [[-c for c in desc(trim(x))] for x in nums], desc(trim(d))  # each input reads -y

    def _check_proper(self):
        unit = {k: 1.0 + i for i, k in enumerate(self.params)}
        nums, den = self.exact_coefficients(unit)
        if len(den) > self.order + 1:
            raise InputError("EspiBlock: the law is improper with these sensors: give the filter corners")
        if den[0] == 0:
            raise InputError(f"EspiBlock: the law's denominator has degree below {self.order}: use another sensor set")
        # one compiled program per law's structure, its numbers arguments: op by op, the first block of a process
        # took ~5 s of tiny compiles, and a program per block ~5 s more for each block built (a changed problem)
        float_nums, float_den = _float_law(self, {k: jnp.float64(v) for k, v in unit.items()})
        if not np.allclose(np.asarray(float_den, dtype=float), [float(x) for x in den], rtol=1e-12):
            raise ArithmeticError("EspiBlock: the float and exact laws disagree")


#: the float law's programs by structure (`_float_law`)
_PROGRAMS: dict = {}


def _float_law(block: EspiBlock, p: dict):
    """``block.coefficients(p)`` by one compiled program per structure (variant, accelerometer, which corners
    and observer it has), the block's constants (`EspiBlock.constants`) and ``p`` its arguments."""
    key = (block.variant, block.accelerometer, block.sensors.observer_gain is None,
           block.sensors.derivative_corner is None)  # fmt: skip
    program = _PROGRAMS.get(key)
    if program is None:  # the first block of the structure: every number it holds is replaced by an argument
        program = _PROGRAMS[key] = jax.jit(lambda c, q, b=block: b.with_constants(c).coefficients(q))
    consts = {k: jnp.asarray(v, dtype=jnp.float64) for k, v in block.constants().items()}
    return program(consts, p)
