"""The closed loop of a plant and a controller of blocks, as transfer functions over one polynomial.

Exogenous inputs ``w``: the plant's inputs other than the actuator (by their names), the
reference ``r``, measurement noise ``n_<y>`` on each measured output y, and the input
disturbance ``d_u`` (added to u before the plant). Signals: every plant output, the
controller's output ``u``, and ``u_plant = u + d_u``. Broken at the actuator, the input
sensitivity is ``S = u_plant/d_u`` and the complementary sensitivity ``T = -u/d_u`` (S + T = 1).

Polynomial form (no factor is ever cancelled numerically). The plant is ``G = N/d_P`` with
``d_P = det(sI - A)`` and ``N = C adj(sI - A) B + D d_P``, computed once in exact arithmetic
(`espijax.plant_polynomials`), with the exact quotients ``Δ_zjw = (N_zw N_ju - N_zu N_jw)/d_P``
(2×2 minors of N are divisible by d_P). Block b is ``n_b/d_b``; with ``d_K = Π_b d_b``, the
controller is ``u = (k_r r - Σ_j k_j (y_j + n_j)) / d_K`` with ``k_j = Σ_{b reads j} n_b Π_{c≠b} d_c``
and ``k_r`` the same sum over the blocks that read r. Then, over
``χ = d_K d_P + Σ_j k_j N_ju`` (every mode of the plant and of each block)::

    y_z/w = (d_K N_zw + Σ_j k_j Δ_zjw)/χ    y_z/r = N_zu k_r/χ    y_z/n_j = -N_zu k_j/χ    y_z/d_u = N_zu d_K/χ
    u/w   = -Σ_j k_j N_jw/χ                u/r   = k_r d_P/χ     u/n_j   = -k_j d_P/χ     u/d_u   = -Σ_j k_j N_ju/χ

and ``u_plant`` is u but for ``u_plant/d_u = d_K d_P/χ``. χ is ``det(sI - A_cl)`` of the stacked
state space times ``1 + Σ D_K D_ju`` (the well-posedness factor; `DesignProblem` refuses 0).

Improper blocks (numerators up to ``excess`` degrees above their denominators: ideal derivatives,
`EspiSisoBlock`) enter the same formulas: χ keeps its degree bound ``order`` where every output such a
block reads has relative degree ≥ its excess from the actuator (`DesignProblem` refuses the rest), and
the channels' numerators reach ``order + excess``. Where a channel's exact degree is lower (K_τ's
feedforward cancels K_y's top term through the plant in u/τ_ext), the float sum would leave rounding
noise above it and make the channel look improper; `DesignProblem` finds each channel's exact degree
once (the exact loop at random points) and its float numerator is zero above it.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .._errors import InputError
from ..model import Rational, poly
from ..proof import plant_polynomials
from ..proof._poly import divmod_poly, mul, sub
from ._blocks import Feedback
from ._lti import LTI

Array = jax.Array

__all__ = ["DesignLoop", "LoopStructure", "PlantPolynomials", "interconnect", "loop_structure", "plant_data"]


class LoopStructure(NamedTuple):
    """The static structure of a loop: the names of its exogenous inputs and signals, the plant's
    actuator and the measured outputs, in the order of `DesignLoop`'s channels.

    Parameters
    ----------
    inputs, signals : tuple of str
        The exogenous inputs and the signals.
    actuator : str
        The plant input the controller drives.
    measured : tuple of str
        The measured outputs.
    order : int
        The loop's order bound (deg χ).
    excess : int
        The largest block excess (improper blocks; default 0): the channels' numerators may reach
        degree ``order + excess``, so every array has length ``order + excess + 1``.
    degrees : tuple or None
        With an improper block: each channel's exact degree (signals × inputs, the largest over the
        plants; -1 for a zero channel), above which the float numerators are exact zeros (default None).

    Raises
    ------
    Nothing.
    """

    inputs: tuple[str, ...]
    signals: tuple[str, ...]
    actuator: str
    measured: tuple[str, ...]
    order: int
    excess: int = 0
    degrees: tuple | None = None

    @property
    def length(self) -> int:
        """The padded length of χ and every channel numerator: ``order + excess + 1``."""
        return self.order + self.excess + 1


def loop_structure(
    plant: LTI, controller: tuple[Feedback, ...], actuator: str = "u", plant_order: int | None = None
) -> LoopStructure:
    """The names of a loop's channels (module docstring); `InputError` for an unknown signal name.
    ``plant_order``: the largest order of a plant set (default the plant's).

    Parameters
    ----------
    plant : LTI
        The plant.
    controller : tuple of Feedback
        The blocks.
    actuator : str
        The plant input driven (default "u").
    plant_order : int or None
        The largest order of a plant set (None: the plant's).

    Returns
    -------
    LoopStructure
        The names.

    Raises
    ------
    InputError
        An unknown actuator or measured signal.
    """
    plant.input_index(actuator)
    measured = []
    for f in controller:
        for y, _ in f.reads:
            if y is not None:
                plant.output_index(y)
                if y not in measured:
                    measured.append(y)
    disturbances = tuple(x for x in plant.inputs if x != actuator)
    inputs = disturbances + ("r",) + tuple(f"n_{y}" for y in measured) + ("d_u",)
    signals = plant.outputs + ("u", "u_plant")
    clash = set(inputs) & set(signals)
    if clash or len(set(inputs)) != len(inputs) or len(set(signals)) != len(signals):
        raise InputError(f"loop: signal names must be unique; {', '.join(sorted(clash)) or 'a name'} is used twice")
    order = (plant.order if plant_order is None else plant_order) + sum(f.block.order for f in controller)
    excess = max((f.block.excess for f in controller), default=0)
    return LoopStructure(inputs, signals, actuator, tuple(measured), order, excess)


class PlantPolynomials(NamedTuple):
    """The plant's polynomials (float64, ascending, length n + 1): ``d_P``, ``N_zw`` (outputs,
    disturbances), ``N_zu`` (outputs,), ``N_jw`` and ``N_ju`` of the measured outputs, and
    ``Δ`` (outputs, measured, disturbances), each rounded once from its exact value.

    Parameters
    ----------
    d : numpy.ndarray
        d_P.
    N_w, N_u, M_w, M_u : numpy.ndarray
        The output and measured-output numerators from the disturbances and the actuator.
    minors : numpy.ndarray
        Δ.

    Raises
    ------
    Nothing.
    """

    d: np.ndarray
    N_w: np.ndarray
    N_u: np.ndarray
    M_w: np.ndarray
    M_u: np.ndarray
    minors: np.ndarray


def _floats(p, length: int) -> np.ndarray:
    out = np.zeros(length)
    out[: len(p)] = [float(c) for c in p]
    return out


def plant_data(plant: LTI, structure: LoopStructure, length: int | None = None) -> PlantPolynomials:
    """`PlantPolynomials` of a plant for a loop structure, from the exact polynomials, padded to
    ``length`` (default the plant's order + 1; a plant set pads to its largest).

    Parameters
    ----------
    plant : LTI
        The plant.
    structure : LoopStructure
        The loop's structure.
    length : int or None
        The padded length (None: the plant's order + 1).

    Returns
    -------
    PlantPolynomials
        float64, ascending.

    Raises
    ------
    Nothing.
    """
    d, N = plant_polynomials(plant.A.tolist(), plant.B.tolist(), plant.C.tolist(), plant.D.tolist())
    L = plant.order + 1 if length is None else length
    iu = plant.input_index(structure.actuator)
    dist = [plant.input_index(x) for x in plant.inputs if x != structure.actuator]
    meas = [plant.output_index(y) for y in structure.measured]
    p = len(plant.outputs)
    minors = np.zeros((p, len(meas), len(dist), L))
    for z in range(p):
        for a, j in enumerate(meas):
            for b, w in enumerate(dist):
                q, r = divmod_poly(sub(mul(N[z][w], N[j][iu]), mul(N[z][iu], N[j][w])), d)
                if r:  # an identity of the adjugate: a remainder would be a bug, never rounding
                    raise ArithmeticError("plant minor not divisible by det(sI - A)")
                minors[z, a, b] = _floats(q, L)
    return PlantPolynomials(
        d=_floats(d, L),
        N_w=np.array([[_floats(N[z][w], L) for w in dist] for z in range(p)]).reshape(p, len(dist), L),
        N_u=np.array([_floats(N[z][iu], L) for z in range(p)]).reshape(p, L),
        M_w=np.array([[_floats(N[j][w], L) for w in dist] for j in meas]).reshape(len(meas), len(dist), L),
        M_u=np.array([_floats(N[j][iu], L) for j in meas]).reshape(len(meas), L),
        minors=minors,
    )


def check_channel(structure: LoopStructure, inp: str, sig: str) -> None:
    """`InputError` naming an input or signal that the loop does not have, and the ones it has."""
    if inp not in structure.inputs:
        raise InputError(f"channel: input {inp!r} unknown; the loop's inputs are {', '.join(structure.inputs)}")
    if sig not in structure.signals:
        raise InputError(f"channel: signal {sig!r} unknown; the signals are {', '.join(structure.signals)}")


class DesignLoop(NamedTuple):
    """All channels of one closed loop: ``numerators`` (signals, inputs, L) and the characteristic
    polynomial ``chi`` (L,), ascending in s, L = the loop's order + 1.

    Parameters
    ----------
    numerators : array (signals, inputs, L)
        Every channel's numerator over χ.
    chi : array (L,)
        The characteristic polynomial.

    Raises
    ------
    Nothing.
    """

    numerators: Array
    chi: Array

    def channel(self, structure: LoopStructure, inp: str, sig: str) -> Rational:
        """The transfer function from exogenous input ``inp`` to signal ``sig`` (of each plant of a
        loop stacked over a plant set)."""
        check_channel(structure, inp, sig)
        i, j = structure.signals.index(sig), structure.inputs.index(inp)
        return Rational(self.numerators[..., i, j, :], self.chi)


def _ascending(coeffs, length: int) -> Array:
    """A block's descending coefficients (scalars, traced or not) as an ascending padded array."""
    c = jnp.stack([jnp.asarray(x, dtype=jnp.float64) for x in reversed(list(coeffs))])
    return poly.pad(c, length)


def controller_polynomials(controller: tuple[Feedback, ...], params: dict, measured: tuple[str, ...], length: int):
    """``(d_K, k (measured, L), k_r)``: the controller over its common denominator (module docstring).

    Parameters
    ----------
    controller : tuple of Feedback
        The blocks.
    params : dict
        Parameter values (may be traced).
    measured : tuple of str
        The measured outputs, in the loop's order.
    length : int
        The padded length L.

    Returns
    -------
    tuple
        (d_K (L,), k (measured, L), k_r (L,)), ascending.

    Raises
    ------
    Nothing: traceable, not checked.
    """
    rows = [f.block.row(params) for f in controller]
    dens = [_ascending(d, length) for _, d in rows]
    d_K = poly.mul_all(*dens, length=length) if dens else poly.pad(jnp.ones(1), length)
    zero = jnp.zeros(length)
    k = [zero] * len(measured)
    k_r = zero
    for b, (f, (nums, _)) in enumerate(zip(controller, rows, strict=True)):
        others = [d for c, d in enumerate(dens) if c != b]
        for num, (y, ref) in zip(nums, f.reads, strict=True):
            term = poly.mul_all(_ascending(num, length), *others, length=length)
            if y is not None:
                j = measured.index(y)
                k[j] = k[j] + term
            if ref:
                k_r = k_r + term
    return d_K, jnp.stack(k) if k else jnp.zeros((0, length)), k_r


def interconnect(plant: PlantPolynomials, controller: tuple[Feedback, ...], params: dict, structure: LoopStructure):
    """Every channel of the closed loop over χ (module docstring); params may be traced.

    Parameters
    ----------
    plant : PlantPolynomials
        The plant's polynomials.
    controller : tuple of Feedback
        The blocks.
    params : dict
        Parameter values (may be traced).
    structure : LoopStructure
        The channels' names and order.

    Returns
    -------
    DesignLoop
        Every channel over χ.

    Raises
    ------
    Nothing: traceable, not checked.
    """
    L = structure.length
    pad = lambda x: poly.pad(jnp.asarray(x), L)  # noqa: E731
    mul = lambda a, b: poly.mul(a, b, L)  # noqa: E731
    d_P, N_w, N_u, M_w, M_u, minors = (pad(x) for x in plant)
    d_K, k, k_r = controller_polynomials(controller, params, structure.measured, L)
    fb_u = jnp.sum(jax.vmap(mul)(k, M_u), axis=0) if k.shape[0] else jnp.zeros(L)  # Σ_j k_j N_ju
    chi = mul(d_K, d_P) + fb_u
    nd, nm = N_w.shape[1], k.shape[0]
    # u's numerators, inputs in structure order: disturbances, r, n_j, d_u
    u_w = -jnp.einsum("wjl->wl", jax.vmap(jax.vmap(mul), in_axes=(None, 0))(k, jnp.swapaxes(M_w, 0, 1))) if nm else (
        jnp.zeros((nd, L)))  # fmt: skip
    u_row = jnp.concatenate([u_w, mul(k_r, d_P)[None], -jax.vmap(mul, in_axes=(0, None))(k, d_P), -fb_u[None]])
    up_row = u_row.at[-1].set(mul(d_K, d_P))
    # plant outputs: y_z = N_zu (u + d_u)/d_P + N_zw w/d_P, with the d_P cancelled exactly through Δ
    dist = mul_grid(d_K, N_w) + (jnp.einsum("zjwl->zwl", mul_k(k, minors)) if nm else 0.0)
    y_r = jax.vmap(mul, in_axes=(0, None))(N_u, k_r)
    y_n = -jax.vmap(lambda nu: jax.vmap(mul, in_axes=(None, 0))(nu, k))(N_u)
    y_d = jax.vmap(mul, in_axes=(0, None))(N_u, d_K)
    y_rows = jnp.concatenate([dist, y_r[:, None], y_n.reshape(-1, nm, L), y_d[:, None]], axis=1)
    nums = jnp.concatenate([y_rows, u_row[None], up_row[None]], axis=0)
    if structure.degrees is not None:  # an improper block: the exact zeros above each channel's degree
        nums = jnp.where(np.arange(L) <= np.asarray(structure.degrees)[..., None], nums, 0.0)
    return DesignLoop(nums, chi)


def mul_grid(a: Array, B: Array) -> Array:
    """``a * B[z, w]`` for every entry of a (z, w, L) stack of polynomials."""
    L = a.shape[-1]
    return jax.vmap(jax.vmap(lambda b: poly.mul(a, b, L)))(B)


def mul_k(k: Array, minors: Array) -> Array:
    """``k_j * Δ[z, j, w]``: (z, j, w, L)."""
    L = k.shape[-1]
    return jax.vmap(lambda m: jax.vmap(lambda kj, mj: jax.vmap(lambda x: poly.mul(kj, x, L))(mj))(k, m))(minors)
