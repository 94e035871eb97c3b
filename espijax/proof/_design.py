"""Exact proof of a point of a general design problem, from the problem's plain description.

The description (``DesignProblem.description()``) holds the plant's matrices as floats, its
signal names, the controller's blocks (each a ``realise(params)`` written with ``+ - * /``
only, called here with `Fraction`s), and the goals as plain data. Everything below runs in
exact rational arithmetic and shares no code with the float path: the closed loop is
assembled again over Q, ``χ = det(sI - A_cl)`` and ``N = C adj(sI - A_cl) B + D χ`` come
from the Faddeev–LeVerrier recursion over Q (exact: it divides by integers only), and

- stability: the exact Routh array of χ (every mode of plant and controller);
- a peak goal: the H∞ enclosure of the weighted stack (`prove_hinf`), compared with its
  bound exactly (a dB bound through the same bracket of ``10^(b/10)`` as the thesis band);
- a band: ``lower_k ≤ 20 log10 |r(ω_k)| ≤ upper_k`` at every grid point exactly, and on the
  interval by Sturm counts (`_below_on`, as the thesis band);
- a decay rate σ: the Routh array of ``χ(s - σ)``;
- an improper block (ideal derivatives: the thesis's 3-DoF law (3.19)) has no state space: the loop is
  then formed as polynomials over Q instead (`polynomial_loop`: the plant's exact d_P and N, each
  block's exact row), χ and every channel by the interconnection formulas;
- pole damping and the gain and phase margins: not proven (the sector test needs complex arithmetic,
  the margins values at algebraic frequencies); listed with that reason.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction

from .._errors import InputError
from ._bounds import BandThreshold, _below_on, _ratio_values, _within, prove_hinf, prove_stability
from ._poly import Poly, abs2_on_axis, add, mul, trim
from ._polynomial_loop import polynomial_loop
from ._sturm import right_half_plane_roots

__all__ = ["DesignProof", "GoalProof", "exact_design_loop", "plant_polynomials", "prove_design"]


def _exact(x, what: str) -> Fraction:
    if isinstance(x, Fraction):
        return x
    if isinstance(x, bool) or not isinstance(x, int | float):
        raise InputError(f"proof: {what} must be a number, got {x!r}")
    if not math.isfinite(x):
        raise InputError(f"proof: {what} must be finite, got {x!r}")
    return Fraction(x)


def _matrix(rows, what: str) -> list[list[Fraction]]:
    return [[_exact(x, what) for x in row] for row in rows]


def _matmul(a, b):
    if not a or not b:
        return [[Fraction(0)] * (len(b[0]) if b else 0) for _ in a]
    return [
        [sum((a[i][k] * b[k][j] for k in range(len(b))), Fraction(0)) for j in range(len(b[0]))] for i in range(len(a))
    ]


def _assemble(desc: dict, params: dict):
    """The exact closed loop ``(A_cl, B_cl, C_cl, D_cl)``; inputs and signals as in the float loop."""
    plant = desc["plant"]
    A, B, C, D = (_matrix(plant[k], f"plant {k}") for k in "ABCD")
    ins, outs = list(plant["inputs"]), list(plant["outputs"])
    iu = ins.index(desc["actuator"])
    dist = [i for i, x in enumerate(ins) if x != desc["actuator"]]
    measured = list(desc["measured"])
    meas = [outs.index(y) for y in measured]
    n, nd, nm = len(A), len(dist), len(meas)
    ni = nd + 1 + nm + 1
    # every block input is one entry of e: its block's B column and D entry, what it reads
    realised = [(b["realise"](params), b["reads"]) for b in desc["controller"]]
    nk = sum(len(r[0]) for r, _ in realised)
    reads = [(m, ref) for _, rd in realised for m, ref in rd]
    ne = len(reads)
    AK = [[Fraction(0)] * nk for _ in range(nk)]
    BK = [[Fraction(0)] * ne for _ in range(nk)]
    CK, DK = [Fraction(0)] * nk, [Fraction(0)] * ne
    at, col = 0, 0
    for (Ab, Bb, Cb, Db), rd in realised:
        for i in range(len(Ab)):
            for j in range(len(Ab)):
                AK[at + i][at + j] = _exact(Ab[i][j], "block A")
            for c in range(len(rd)):
                BK[at + i][col + c] = _exact(Bb[i][c], "block B")
            CK[at + i] = _exact(Cb[0][i], "block C")
        for c in range(len(rd)):
            DK[col + c] = _exact(Db[0][c], "block D")
        at, col = at + len(Ab), col + len(rd)
    R = [Fraction(1 if ref else 0) for _, ref in reads]
    S = [[Fraction(1 if m == y else 0) for y in measured] for m, _ in reads]
    blocks = reads
    # u = (1/g) (C_K x_K + D_K R r - D_K S (C_m x + D_mw w + d_mu d_u + n))
    DS = [sum((DK[b] * S[b][j] for b in range(len(blocks))), Fraction(0)) for j in range(nm)]
    dmu = [D[k][iu] for k in meas]
    g = 1 + sum((DS[j] * dmu[j] for j in range(nm)), Fraction(0))
    if g == 0:
        raise InputError("proof: the loop is ill-posed (1 + D_K S D_yu = 0)")
    Fx = [-sum((DS[j] * C[meas[j]][i] for j in range(nm)), Fraction(0)) / g for i in range(n)]
    Fk = [CK[i] / g for i in range(nk)]
    Fw = [-sum((DS[j] * D[meas[j]][dist[d]] for j in range(nm)), Fraction(0)) / g for d in range(nd)]
    Fw += [sum((DK[b] * R[b] for b in range(len(blocks))), Fraction(0)) / g]
    Fw += [-DS[j] / g for j in range(nm)] + [-sum((DS[j] * dmu[j] for j in range(nm)), Fraction(0)) / g]
    Up = Fx + Fk
    Upw = Fw[:-1] + [Fw[-1] + 1]
    bu = [B[i][iu] for i in range(n)]
    # the measurements and each block's input e_b in (x, x_K) and w
    ym = [[C[meas[j]][i] for i in range(n)] + [Fraction(0)] * nk for j in range(nm)]
    ym = [[ym[j][c] + dmu[j] * Up[c] for c in range(n + nk)] for j in range(nm)]
    ymw = [
        [
            (D[meas[j]][dist[c]] if c < nd else Fraction(0)) + dmu[j] * Upw[c] + (1 if c == nd + 1 + j else 0)
            for c in range(ni)
        ]
        for j in range(nm)
    ]
    e = [
        [-sum((S[b][j] * ym[j][c] for j in range(nm)), Fraction(0)) for c in range(n + nk)] for b in range(len(blocks))
    ]
    ew = [
        [(R[b] if c == nd else 0) - sum((S[b][j] * ymw[j][c] for j in range(nm)), Fraction(0)) for c in range(ni)]
        for b in range(len(blocks))
    ]
    Acl = [[(A[i][c] if c < n else Fraction(0)) + bu[i] * Up[c] for c in range(n + nk)] for i in range(n)]
    BKe = _matmul(BK, e)
    Acl += [[(AK[i][c - n] if c >= n else Fraction(0)) + BKe[i][c] for c in range(n + nk)] for i in range(nk)]
    Bcl = [[(B[i][dist[c]] if c < nd else Fraction(0)) + bu[i] * Upw[c] for c in range(ni)] for i in range(n)]
    Bcl += _matmul(BK, ew)
    du = [D[k][iu] for k in range(len(outs))]
    Ccl = [[(C[k][c] if c < n else Fraction(0)) + du[k] * Up[c] for c in range(n + nk)] for k in range(len(outs))]
    Ccl += [Up[:], Up[:]]
    Dcl = [[(D[k][dist[c]] if c < nd else Fraction(0)) + du[k] * Upw[c] for c in range(ni)] for k in range(len(outs))]
    Dcl += [Fw, Upw]
    return Acl, Bcl, Ccl, Dcl


def _faddeev_leverrier(A, B, C, D) -> tuple[list[list[Poly]], Poly]:
    """``(N, χ)`` over Q: N[i][j] ascending polynomials, χ = det(sI - A) monic."""
    n = len(A)
    c = [Fraction(0)] * (n + 1)
    c[n] = Fraction(1)
    Mk = [[Fraction(0)] * n for _ in range(n)]
    adj = []
    for k in range(1, n + 1):
        AM = _matmul(A, Mk)
        Mk = [[AM[i][j] + (c[n - k + 1] if i == j else 0) for j in range(n)] for i in range(n)]
        adj.append(Mk)
        AMk = _matmul(A, Mk)
        c[n - k] = -sum((AMk[i][i] for i in range(n)), Fraction(0)) / k
    CM = [_matmul(_matmul(C, Mk), B) for Mk in adj]  # coefficient of s^(n-k)
    N = []
    for i in range(len(C)):
        row = []
        for j in range(len(B[0]) if B else len(D[0])):
            coeffs = [D[i][j] * c[p] for p in range(n + 1)]
            for k, cm in enumerate(CM, start=1):
                coeffs[n - k] += cm[i][j]
            row.append(trim(coeffs))
        N.append(row)
    return N, trim(c)


def plant_polynomials(A, B, C, D) -> tuple[Poly, list[list[Poly]]]:
    """``(d_P, N)`` of a plant, exactly: ``d_P = det(sI - A)`` (monic, ascending) and
    ``N = C adj(sI - A) B + D d_P`` (``N[i][j]`` ascending), from float matrices taken exactly.

    Parameters
    ----------
    A, B, C, D : array_like
        The plant's matrices (floats, taken exactly).

    Returns
    -------
    tuple of Poly, list of list of Poly
        (d_P, N).

    Raises
    ------
    InputError
        An entry that is not a finite number.
    """
    mats = [_matrix(m, f"plant {k}") for m, k in zip((A, B, C, D), "ABCD", strict=True)]
    N, chi = _faddeev_leverrier(*mats)
    return chi, N


@dataclass(frozen=True)
class ExactDesignLoop:
    """Every channel over χ, exactly: ``numerators[signal][input]`` and ``chi`` (ascending)."""

    numerators: list
    chi: Poly
    inputs: tuple[str, ...]
    signals: tuple[str, ...]

    def channel(self, inp: str, sig: str) -> Poly:
        return self.numerators[self.signals.index(sig)][self.inputs.index(inp)]


def exact_design_loop(desc: dict, values: dict) -> ExactDesignLoop:
    """The closed loop of a design description at parameter values (floats, taken exactly).

    Parameters
    ----------
    desc : dict
        The problem's plain description (`DesignProblem.description`; a result's echoed tables rebuild it).
    values : dict
        Parameter name -> float (taken as the binary rational it is).

    Returns
    -------
    ExactDesignLoop
        χ and every channel's numerator (Faddeev–LeVerrier over Q).

    Raises
    ------
    InputError
        A value that is not a finite number, an ill-posed loop (1 + D_K S D_yu = 0).
    """
    params = {k: _exact(v, f"parameter {k}") for k, v in values.items()}
    if any(b.get("improper") for b in desc["controller"]):  # no state space: the polynomial path
        plant = desc["plant"]
        N, chi = polynomial_loop(desc, params, *plant_polynomials(*(plant[k] for k in "ABCD")))
    else:
        N, chi = _faddeev_leverrier(*_assemble(desc, params))
    return ExactDesignLoop(N, chi, tuple(desc["inputs"]), tuple(desc["signals"]))


@dataclass(frozen=True)
class GoalProof:
    """One goal: ``met`` True/False (proven either way) or None (undecided: ``detail``); ``provable``
    False for a goal this proof does not cover (pole damping), with the reason in ``detail``. A soft
    goal is ``met`` where its enclosure is proven.

    Parameters
    ----------
    name : str
        The goal's name.
    met : bool or None
        As above.
    detail : str
        What was proven, or why not.
    enclosure : tuple of float or None
        A peak's [lo, hi] (None: not a peak).
    provable : bool
        Whether this proof covers the goal (default True).

    Raises
    ------
    Nothing.
    """

    name: str
    met: bool | None
    detail: str
    enclosure: tuple[float, float] | None = None
    provable: bool = True


@dataclass(frozen=True)
class DesignProof:
    """The proof of one point: ``stable`` (proven either way) and each goal's `GoalProof`;
    ``proven`` is True only where stability and every provable goal are proven (``unproven`` lists
    the goals this proof does not cover).

    Parameters
    ----------
    stable : bool
        Proven stability (either way).
    goals : tuple of GoalProof
        One per goal.

    Raises
    ------
    Nothing.
    """

    stable: bool
    goals: tuple[GoalProof, ...]

    @property
    def proven(self) -> bool:
        return self.stable and all(g.met is True for g in self.goals if g.provable)

    @property
    def unproven(self) -> tuple[str, ...]:
        return tuple(g.name for g in self.goals if not g.provable)


def _poly_desc(c) -> Poly:
    """A description's descending float coefficients as an exact ascending polynomial."""
    return trim(tuple(_exact(x, "weight coefficient") for x in reversed(c)))


def _peak(loop: ExactDesignLoop, goal: dict) -> GoalProof:
    weights = goal["weights"] or [None] * len(goal["channels"])
    wn = [(1,) if w is None else _poly_desc(w[0]) for w in weights]
    wd = [(1,) if w is None else _poly_desc(w[1]) for w in weights]
    den = mul(loop.chi, *wd)
    f = add(*(abs2_on_axis(mul(loop.channel(i, s), wn[k], *(d for j, d in enumerate(wd) if j != k)))
              for k, (i, s) in enumerate(goal["channels"])))  # fmt: skip
    enc = prove_hinf(f, abs2_on_axis(den))
    span = (enc.lo, enc.hi)
    if goal.get("bound_db") is not None:
        t = BandThreshold.of(goal["bound_db"])  # ‖·‖² ≤ 10^(b/10)
        met = None if not enc.proven else (True if enc.hi_squared < t.lo else False if enc.lo_squared > t.hi else None)
        return GoalProof(goal["name"], met, f"‖·‖∞ against {goal['bound_db']} dB", span)
    if goal.get("bound") is not None:
        b2 = _exact(goal["bound"], "bound") ** 2
        met = None if not enc.proven else (True if enc.hi_squared <= b2 else False if enc.lo_squared > b2 else None)
        return GoalProof(goal["name"], met, f"‖·‖∞ against {goal['bound']}", span)
    return GoalProof(goal["name"], None if not enc.proven else True, "soft goal: enclosure only", span)


def _band(loop: ExactDesignLoop, goal: dict) -> GoalProof:
    ch = loop.channel(*goal["channel"])
    rn, rd = _poly_desc(goal["reference"][0]), _poly_desc(goal["reference"][1])
    num, den = mul(ch, rd), mul(loop.chi, rn)
    if goal["inverse"]:
        num, den = den, num
    n2, d2 = abs2_on_axis(num), abs2_on_axis(den)
    grid = [_exact(w, "band grid") for w in goal["grid"]]
    outside, undecided = [], 0
    values = _ratio_values(n2, d2, [w * w for w in grid])
    for w, lo, hi, (a, b) in zip(grid, goal["lower"], goal["upper"], values, strict=True):
        up, _ = _within(a, b, BandThreshold.of(hi))  # r² ≤ 10^(hi/10)
        down, _ = _within(b, a, BandThreshold.of(-lo)) if a else (False, None)  # 1/r² ≤ 10^(-lo/10)
        if up is False or down is False:
            outside.append(float(w))
        elif up is None or down is None:
            undecided += 1
    if outside:
        return GoalProof(goal["name"], False, f"outside at ω = {outside[0]:g} rad/s ({len(outside)} grid points)")
    if goal.get("interval") is not None:
        a, b = (_exact(x, "interval") ** 2 for x in goal["interval"])
        for side, (p, q, bound) in (("upper", (n2, d2, goal["upper"][0])), ("lower", (d2, n2, -goal["lower"][0]))):
            inside, where = _below_on(p, q, BandThreshold.of(bound), a, b)
            if inside is False:
                lo, hi = math.sqrt(float(where[0])), math.sqrt(float(where[1]))
                return GoalProof(goal["name"], False, f"outside on ω ∈ [{lo:.9g}, {hi:.9g}] rad/s ({side} side)")
            if inside is None:
                undecided += 1
    if undecided:
        return GoalProof(goal["name"], None, f"{undecided} point(s) or sides undecided within the bound's bracket")
    return GoalProof(
        goal["name"],
        True,
        f"inside at {len(grid)} grid points" + (" and on the interval" if goal.get("interval") else ""),
    )


def _shifted(p: Poly, a: Fraction) -> Poly:
    """``p(s + a)``, exactly (Horner in polynomials)."""
    out: Poly = ()
    for c in reversed(p):
        out = add(mul(out, (a, Fraction(1))), (c,))
    return out


def prove_design(desc: dict, values: dict) -> DesignProof:
    """Prove one point of a design description (module docstring); values: parameter → float.

    With a plant set (``desc["plants"]``) every plant is proven and each goal stands for all of
    them: met where it is proven on every plant, refuted where it is refuted on one (the detail
    names it), a peak's enclosure that of the worst plant, ``[max_p lo_p, max_p hi_p]``.

    Parameters
    ----------
    desc : dict
        The problem's plain description (`DesignProblem.description`; a result's echoed tables rebuild it).
    values : dict
        Parameter name -> float (taken as the binary rational it is).

    Returns
    -------
    DesignProof
        ``stable``, each goal's `GoalProof`, ``proven`` and ``unproven``.

    Raises
    ------
    InputError
        A value that is not a finite number, an ill-posed loop, an unknown goal kind.
    """
    plants = [desc["plant"], *desc.get("plants", [])]
    proofs = [_prove_plant(dict(desc, plant=p), values) for p in plants]
    bounds = _bounds(desc.get("bounds", {}), values) + _notes(desc, values)
    if len(proofs) == 1:
        return DesignProof(proofs[0].stable, proofs[0].goals + bounds)
    goals = []
    for k, first in enumerate(proofs[0].goals):
        each = [p.goals[k] for p in proofs]
        refuted = [i for i, g in enumerate(each) if g.met is False]
        met = False if refuted else (True if all(g.met is True for g in each) else None)
        detail = f"plant {refuted[0]}: {each[refuted[0]].detail}" if refuted else f"on all {len(each)} plants"
        encs = [g.enclosure for g in each]
        enclosure = (max(e[0] for e in encs), max(e[1] for e in encs)) if all(encs) else None
        goals.append(GoalProof(first.name, met, detail if first.provable else first.detail, enclosure, first.provable))
    return DesignProof(all(p.stable for p in proofs), tuple(goals) + bounds)


def _notes(desc: dict, values: dict) -> tuple[GoalProof, ...]:
    """What the proof proved where a block's exact law is not that of the parameters (the thesis rules'
    square roots): one ``controller_values`` entry, met, its detail each such block's note."""
    params = {k: _exact(v, f"parameter {k}") for k, v in values.items()}
    notes = [n for b in desc["controller"] if b.get("note") is not None for n in [b["note"](params)] if n]
    return (GoalProof("controller_values", True, "; ".join(notes)),) if notes else ()


def _bounds(bounds: dict, values: dict) -> tuple[GoalProof, ...]:
    """The parameters' bounds (name → [lo, hi], ends ±inf allowed), compared exactly: () without bounds."""
    if not bounds:
        return ()
    outside = []
    for name, (lo, hi) in sorted(bounds.items()):
        v = _exact(values[name], name)
        if (lo != -math.inf and v < _exact(lo, name)) or (hi != math.inf and v > _exact(hi, name)):
            outside.append(name)
    detail = f"outside: {', '.join(outside)}" if outside else f"{len(bounds)} parameter(s) within their bounds"
    return (GoalProof("parameter_bounds", not outside, detail),)


def _prove_plant(desc: dict, values: dict) -> DesignProof:
    loop = exact_design_loop(desc, values)
    stable = prove_stability(loop.chi).stable
    goals = []
    for g in desc["goals"]:
        kind = g["kind"]
        if not stable and kind in ("peak", "band"):
            goals.append(GoalProof(g["name"], False, "the loop is not proven stable: ‖·‖∞ = ∞"))
        elif kind == "peak":
            goals.append(_peak(loop, g))
        elif kind == "band":
            goals.append(_band(loop, g))
        elif kind == "decay":
            rate = _exact(g["min_rate"], "min_rate")
            ok = right_half_plane_roots(_shifted(loop.chi, -rate)) == 0
            word = f"every pole with Re p < -{float(rate):g}" if ok else f"a pole with Re p ≥ -{float(rate):g}"
            goals.append(GoalProof(g["name"], ok, word))
        elif kind == "margin":
            reason = "not proven: margins are values at roots of polynomials (algebraic numbers); certified in float64"
            goals.append(GoalProof(g["name"], None, reason, provable=False))
        elif kind == "damping":
            reason = "not proven: the damping sector test needs complex arithmetic"
            goals.append(GoalProof(g["name"], None, reason, provable=False))
        else:
            raise InputError(f"proof: unknown goal kind {kind!r}")
    return DesignProof(stable, tuple(goals))
