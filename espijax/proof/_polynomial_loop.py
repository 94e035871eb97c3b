"""A design loop formed as polynomials over Q: the proof's path for an improper block (no state space).

Signals (the plant's outputs, u, u_plant) and exogenous inputs (the disturbances, r, the noises n_j
on each measurement, d_u) are those of the float loop (`espijax.interconnect`); the formulas are
written again here in exact rational arithmetic, from the description's plain data only.
"""

from __future__ import annotations

from fractions import Fraction

from .._errors import InputError
from ._poly import Poly, add, divmod_poly, mul, scale, sub, trim

__all__ = ["polynomial_loop"]


def polynomial_loop(desc: dict, params: dict, d_P: Poly, N: list) -> tuple[list[list[Poly]], Poly]:
    """``(N, χ)`` of the loop formed as polynomials (an improper block has no state space): the plant's
    exact ``d_P`` and ``N``, each block's exact row ``n_b/d_b``, ``d_K = Π d_b``, the gains ``k_j`` on
    each measurement and ``k_r`` on r, ``χ = d_K d_P + Σ_j k_j N_ju``, and every channel's numerator
    over χ (``y_z/w = (d_K N_zw + Σ_j k_j Δ_zjw)``, ``Δ_zjw = (N_zw N_ju - N_zu N_jw)/d_P`` divided
    exactly; ``u/w = -Σ_j k_j N_jw``; r, the noises n_j and d_u as for a state space). `InputError`
    where χ falls below its structural degree (an ill-posed loop).

    Parameters
    ----------
    desc : dict
        The problem's plain description (each block's exact ``row``, what it reads).
    params : dict
        Parameter name -> Fraction.
    d_P, N : Poly, list of list of Poly
        The plant's exact polynomials (`plant_polynomials`).

    Returns
    -------
    tuple
        (numerators[signal][input], χ), ascending.

    Raises
    ------
    InputError
        An ill-posed loop.
    """
    plant = desc["plant"]
    ins, outs = list(plant["inputs"]), list(plant["outputs"])
    iu = ins.index(desc["actuator"])
    dist = [i for i, x in enumerate(ins) if x != desc["actuator"]]
    meas = [outs.index(y) for y in desc["measured"]]
    rows = [(b["row"](params), b["reads"]) for b in desc["controller"]]
    asc = lambda c: trim(tuple(Fraction(x) for x in reversed(list(c))))  # noqa: E731
    dens = [asc(den) for (_, den), _ in rows]
    d_K = mul(*dens)
    k, k_r = [()] * len(meas), ()
    for b, ((nums, _), reads) in enumerate(rows):
        others = mul(*(d for c, d in enumerate(dens) if c != b))
        for num, (y, ref) in zip(nums, reads, strict=True):
            term = mul(asc(num), others)
            if y is not None:
                j = list(desc["measured"]).index(y)
                k[j] = add(k[j], term)
            if ref:
                k_r = add(k_r, term)
    chi = add(mul(d_K, d_P), *(mul(k[j], N[m][iu]) for j, m in enumerate(meas)))
    if len(chi) - 1 < len(d_P) - 1 + sum(len(d) - 1 for d in dens):
        raise InputError("proof: the loop is ill-posed (χ below its degree)")
    neg = lambda p: scale(-1, p)  # noqa: E731
    fb_u = add(*(mul(k[j], N[m][iu]) for j, m in enumerate(meas)))
    u_row = [neg(add(*(mul(k[j], N[m][w]) for j, m in enumerate(meas)))) for w in dist]
    u_row += [mul(k_r, d_P)] + [neg(mul(kj, d_P)) for kj in k] + [neg(fb_u)]
    out = []
    for z in range(len(outs)):
        row = []
        for w in dist:
            minors = []
            for j, m in enumerate(meas):
                q, r = divmod_poly(sub(mul(N[z][w], N[m][iu]), mul(N[z][iu], N[m][w])), d_P)
                if trim(r):
                    raise ArithmeticError("proof: a plant minor is not divisible by det(sI - A)")
                minors.append(mul(k[j], q))
            row.append(add(mul(d_K, N[z][w]), *minors))
        row += [mul(N[z][iu], k_r)] + [neg(mul(N[z][iu], kj)) for kj in k] + [mul(N[z][iu], d_K)]
        out.append(row)
    return out + [u_row, u_row[:-1] + [mul(d_K, d_P)]], chi
