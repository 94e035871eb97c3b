"""The thesis's SISO 3-DoF law (3.19) of ESπ0–4 as a block of a design problem.

The controller of Table 3.3 (``K1 = n1/d2``, ``K2 = n2/d2``), transformed by (2.19) into the 3-DoF
law the thesis tunes (Sections 3.4–3.5, `espijax.controller_transfer_functions`)::

    u = K_v q_d - K_y q + K_τ τ_ext,
    K_y = K2 (1 + D_η/K s + B/K s²) + D_η s + D_η M/K s³,   K_v = K1 (B s² + D_η s + K)/K,   K_τ = D_η s/K,

with the controller's joint model (M, B, K). Over the block's one denominator d2 (the Table 3.3
denominator: 1, ``K_m + K_q + D_q s`` (+ m s²), or ``K_m + D_q s`` (+ m s²)) it is the row
``u = (n_v q_d - n_y q - n_τ (-τ_meas)) / d2`` whose numerators exceed d2's degree by three (K_y's
ideal third derivative): an improper block (``excess = 3``). The design loop forms it as polynomials
(never as a state space), which is well posed on a plant whose q has relative degree ≥ 3 from the
motor torque (the thesis joint: 4, or 3 with a spring damper).

Parameter sets:

- ``"free"``: the physical ``Kq, Km, Dq, Deta, m`` (those the variant uses); every coefficient is
  rational in them, so the proof evaluates the law at the point's exact rationals;
- ``"thesis"``: the reduced set of the thesis (``X`` and ``m`` = m/M for ESπ1/2, ``Km`` and ``m``
  for ESπ3/4, none for ESπ0) through the rules (3.26)–(3.31) (`espijax.from_thesis`): D_η =
  0.3·2√(KB), D_q = 0.7·2√(K_q M) take square roots, so the coefficients are not rational in the
  parameters. The rules are evaluated in float64 (as the certificate and the thesis pipeline do);
  the proof proves the loop at the resulting free-set values taken exactly, and says so.

Float path: `espijax.model`'s Table 3.3 terms (`controller_terms`); exact path: the proof stage's
Table 3.3 (`proof._loops._table_3_3`) and the law written out again over Q.
"""

from __future__ import annotations

from fractions import Fraction

import jax.numpy as jnp
import numpy as np

from .._config import config_number
from .._errors import ConfigError, InputError
from ..model import Controller, Plant, Reference
from ..model import poly as fpoly
from ..model._params import THESIS_NAMES, _thesis_controller, thesis_controller
from ..model._siso import controller_terms
from ..proof._loops import _table_3_3
from ..proof._poly import add, divmod_poly, mul, poly, scale, trim
from ._blocks import Block, Feedback

__all__ = ["EspiSisoBlock", "siso_feedback"]

_FREE_USES = {0: ("Kq", "Dq", "Deta"), 1: ("Kq", "Km", "Dq", "Deta"), 3: ("Kq", "Km", "Dq", "Deta")}
#: deg d2 of Table 3.3 per variant
_D2_DEGREE = {0: 0, 1: 1, 2: 2, 3: 1, 4: 2}
#: K_y's ideal derivatives: its numerator over d2 is three degrees above d2
EXCESS = 3


class EspiSisoBlock(Block):
    """ESπ``variant`` (0..4) as the thesis's 3-DoF SISO law (3.19) (module docstring): one block of
    three inputs, the reference q_d (``r``), the link position q and the measured external torque.

    Parameters
    ----------
    variant : int
        0..4.
    parameters : str
        ``"thesis"`` (X, m/M or K_m, m/M, through the rules (3.26)–(3.31)) or ``"free"`` (Kq, Km, Dq,
        Deta, m) (default "thesis").
    model : tuple of float
        The controller's joint model (M, B, K) [kg m², kg m², N m/rad] (default the thesis's).
    Kv : float
        The ESπV stiffness K_V [N m/rad] the thesis rules read (default 200).

    Raises
    ------
    InputError
        A variant outside 0..4, a parameter set other than "thesis" or "free", a model value or K_V that
        is not positive and finite.
    """

    def __init__(
        self,
        variant: int,
        parameters: str = "thesis",
        model: tuple[float, float, float] = (1.0, 0.598, 374.0),
        Kv: float = 200.0,
    ):
        if variant not in range(5) or isinstance(variant, bool):
            raise InputError(f"EspiSisoBlock: variant must be 0..4, got {variant!r}")
        if parameters not in ("thesis", "free"):
            raise InputError(f'EspiSisoBlock: parameters must be "thesis" or "free", got {parameters!r}')
        model = tuple(model)
        if len(model) != 3:
            raise InputError(f"EspiSisoBlock: model must be (M, B, K), got {model!r}")
        for name, x in (*zip(("M", "B", "K"), model, strict=True), ("Kv", Kv)):
            if isinstance(x, bool) or not (isinstance(x, int | float) and np.isfinite(x) and x > 0):
                raise InputError(f"EspiSisoBlock {name}: a positive finite number is needed, got {x!r}")
        free = _FREE_USES.get(variant, ("Kq", "Km", "Dq", "Deta", "m"))
        params = THESIS_NAMES[variant] if parameters == "thesis" else free
        super().__init__(params, _D2_DEGREE[variant], 3, EXCESS)
        object.__setattr__(self, "variant", int(variant))
        object.__setattr__(self, "parameters", parameters)
        object.__setattr__(self, "model", tuple(float(x) for x in model))
        object.__setattr__(self, "Kv", float(Kv))

    def constants(self) -> dict:
        """``model`` (M, B, K) and ``Kv`` (file keys): the block's data, which the thesis rules read."""
        return {"model": self.model, "Kv": self.Kv}

    def feedback(self, q: str = "q", tau: str = "tau_ext_measured") -> Feedback:
        """The block read as (3.19): q_d = r on its own input, ``-q`` and ``-τ_meas`` (plant outputs
        ``q`` and ``tau``, default the flexible joint's ``q`` and ``tau_ext_measured``)."""
        return Feedback(self, (None, q, tau), (True, False, False))

    def free_values(self, p) -> dict:
        """The physical (free-set) values ``Kq, Km, Dq, Deta, m`` of parameter values ``p``: the
        values themselves (free set; unused entries 0), or the thesis rules (3.26)–(3.31) in float64
        (thesis set: numpy for concrete floats, jax.numpy for traced values)."""
        if self.parameters == "free":
            zero = 0.0 * p[self.params[0]]
            return {k: p[k] if k in self.params else zero for k in ("Kq", "Km", "Dq", "Deta", "m")}
        M, B, K = self.model
        theta = [p[k] if k in self.params else 1.0 for k in ("Km" if self.variant in (3, 4) else "X", "m")]
        concrete = all(isinstance(x, float | int | np.floating) for x in theta)
        xp = np if concrete else jnp
        args = (self.variant, xp.stack([xp.asarray(x, dtype=xp.float64) for x in theta]), Plant(M, B, K),
                Reference(self.Kv))  # fmt: skip
        c = _thesis_controller(np, *args) if concrete else thesis_controller(*args)
        return dict(zip(("Kq", "Km", "Dq", "Deta", "m"), (x if xp is jnp else float(x) for x in c), strict=True))

    def coefficients(self, p):
        c = self.free_values(p)
        M, B, K = self.model
        n1, n2, d2 = controller_terms(self.variant, Controller(c["Kq"], c["Km"], c["Dq"], c["Deta"], c["m"]))
        z = 0.0 * jnp.asarray(c["Deta"], dtype=jnp.float64)
        motor = fpoly.stack(K + z, c["Deta"], B + z)  # B s² + D_η s + K
        link = fpoly.stack(z, K + z, z, M + z)  # s (M s² + K)
        n_y = fpoly.add(c["Deta"] * fpoly.mul(link, d2), fpoly.mul(motor, n2)) / K
        n_v = fpoly.mul(n1, motor) / K
        n_tau = fpoly.mul(fpoly.stack(z, c["Deta"] / K), d2)  # K_τ d2
        top = self.order + EXCESS
        desc = lambda x, n: [x[k] if k < x.shape[0] else z for k in range(n, -1, -1)]  # noqa: E731
        # u = K_v r + K_y (-q) - K_τ (-τ_meas): each input's numerator over d2
        return [desc(n_v, top), desc(n_y, top), desc(-n_tau, top)], desc(d2, self.order)

    def exact_coefficients(self, p):
        if self.parameters == "thesis":  # the rules in float64, their values taken exactly
            c = {k: Fraction(v) for k, v in self.free_values({k: float(p[k]) for k in self.params}).items()}
        else:
            c = {k: Fraction(p[k]) if k in self.params else Fraction(0) for k in ("Kq", "Km", "Dq", "Deta", "m")}
        M, B, K = (Fraction(x) for x in self.model)
        Deta = c["Deta"]
        K1, K2, d2 = _table_3_3(self.variant, c)
        motor = poly(K, Deta, B)
        # (3.19): K_y = K2 (1 + D_η/K s + B/K s²) + D_η s + D_η M/K s³, K_v = K1 motor/K, K_τ = D_η s/K
        rows = [
            (mul(K1.num, motor), mul(K1.den, poly(K))),
            (add(mul(K2.num, scale(1 / K, motor)), mul(K2.den, poly(0, Deta, 0, Deta * M / K))), K2.den),
            (poly(0, -Deta / K), poly(1)),
        ]
        nums = []
        for num, den in rows:  # each over d2
            q, r = divmod_poly(mul(num, d2), den)
            if trim(r):
                raise ArithmeticError("EspiSisoBlock: a term's denominator does not divide d2")
            nums.append(trim(q))
        top = self.order + EXCESS
        desc = lambda x, n: [x[k] if k < len(x) else Fraction(0) for k in range(n, -1, -1)]  # noqa: E731
        return [desc(x, top) for x in nums], desc(trim(d2), self.order)

    def proof_note(self, p) -> str | None:
        """What the proof proves for the thesis set (None for the free set): the law at the free-set
        values of the rules in float64, taken exactly."""
        if self.parameters == "free":
            return None
        c = self.free_values({k: float(p[k]) for k in self.params})
        used = ("Kq", "Dq", "Deta") + (("Km",) if self.variant else ()) + (("m",) if self.variant in (2, 4) else ())
        values = ", ".join(f"{k} = {c[k]!r}" for k in ("Kq", "Km", "Dq", "Deta", "m") if k in used)
        return (f"ESπ{self.variant}'s law (3.19) proven at the free-set values that the thesis rules (3.26)–(3.31) "
                f"give in float64 (square roots: not rational in {', '.join(self.params) or 'the parameters'}), "
                f"taken exactly: {values}")  # fmt: skip

    def realise(self, p):
        raise InputError(
            "EspiSisoBlock: the 3-DoF law (3.19) is improper (ideal derivatives): it has no state space; "
            "the loop is formed as polynomials"
        )


def siso_feedback(t: dict, where: str) -> Feedback:
    """The problem file's ``[[controller]]`` table ``block = "espi"``, ``law = "siso"`` (keys ``variant``,
    ``set`` = "thesis" | "free", ``model = [M, B, K]``, ``Kv``, ``measure = [q, tau]``) as the block's
    `EspiSisoBlock.feedback`; `ConfigError` naming the key otherwise."""
    if t.get("law") != "siso":
        raise ConfigError(f'{where}.law: expected "implemented" (the default) or "siso", got {t.get("law")!r}')
    for k in ("velocity_corner", "derivative_corner", "observer_gain", "accelerometer", "reference", "names"):
        if k in t:
            raise ConfigError(f"{where}.{k}: the 3-DoF law (3.19) takes no {k} (it reads q_d = r, q and τ_ext)")
    variant = config_number(f"{where}.variant", t.get("variant"), kind=int, positive=False)
    model = t.get("model", [1.0, 0.598, 374.0])
    if not isinstance(model, list) or len(model) != 3:
        raise ConfigError(f"{where}.model: expected [M, B, K]")
    model = [config_number(f"{where}.model[{i}]", x) for i, x in enumerate(model)]
    kv = config_number(f"{where}.Kv", t.get("Kv", 200.0))
    measure = t.get("measure", ["q", "tau_ext_measured"])
    if not (isinstance(measure, list) and len(measure) == 2 and all(isinstance(m, str) for m in measure)):
        raise ConfigError(f"{where}.measure: expected the two plant outputs [q, τ_ext] the law reads")
    try:
        return EspiSisoBlock(variant, t.get("set", "thesis"), tuple(model), kv).feedback(*measure)
    except InputError as e:
        raise ConfigError(f"{where}: {e}") from None
