"""KKT elasticities of a design problem's certified optimum to the numbers of its problem file.

The optimum of ``min_z max_i g_i(z)`` (the soft peaks) under the hard goals ``h_j(z) ≤ 0`` is, in
epigraph form, ``min t`` s.t. ``log g_i(z) − t ≤ 0``, ``h_j(z) ≤ 0``. Its active constraints are
located at the point: each soft or hard peak's local maxima in ω within `PEAK_RTOL` of the objective
(or of the bound) at a finite ω* (a stationary point of the gain in u = log ω), at ω = 0 or at ω → ∞,
on every plant; the band's grid points within `BAND_TOL_DB` of an end (``r_k − upper_k``,
``lower_k − r_k``, dB); parameters on their bounds. With multipliers μ ≥ 0 (Σ μ_i = 1 over the soft
rows) and ν ≥ 0, the KKT system ``Σ μ_i ∇ log g_i + Σ ν_j ∇h_j = 0`` is differentiated in the datum p:

    [[W, 0, Aᵀ], [0, 0, −sᵀ], [A, −s, 0]] [dz; dt; dλ] = −[Σ λ_i ∂²c_i/∂z∂p; 0; ∂c/∂p],

A = ∂c/∂z the active rows, s marks the soft ones, W = Σ λ_i ∇²c_i. At a finite ω* each row's u is
eliminated by the envelope theorem: ``∂c/∂x`` at fixed ω*, ``∇²c = c_xx − c_xu c_uu⁻¹ c_ux`` (x = z, p).
Then ``d log J*/d log p = Σ λ_i ∂c_i/∂ log p`` and ``dz*/d log p = dz``. Derivatives in z and ω are
jax autodiff of the float loop (`interconnect`); the problem's numbers (plant polynomials, weights,
bounds, band, fixed parameters, the blocks' constants such as an ESπ block's model (M, B, K) and K_V:
`problem_numbers`) are a pytree, the blocks' constants entering the float law as traced numbers
(`Block.with_constants`), differentiated along
``d numbers/d log p``: central differences (`NUMBER_STEP`) of the problem rebuilt exactly from the file
at p·e^(±h) (the numbers are rational in p, computed in exact arithmetic and rounded once).

Refused (`NotSmooth`, with the reason) where J* is not differentiable or the system is not regular:
an active goal the method does not differentiate (margins, decay rate, damping, a band's continuous
interval), a datum outside the plant, the goals, the parameters' fixed values and bounds and the blocks'
constants (a rational block's numeric coefficient: re-optimised), a
negative multiplier (the active set is wrong), a zero one (not strictly complementary: one-sided),
dependent active gradients, a peak of vanishing curvature in ω (a double root), a KKT matrix that is
singular or a reduced Hessian that is not positive definite, a point that is not stationary.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

from ..model import Rational, poly
from ..response import stationary_points
from ._goals import Band, DecayRate, GainMargin, PhaseMargin, PoleDamping, peak_goal
from ._loop import PlantPolynomials, interconnect
from ._problem import DesignProblem, band_ratio, goal_row
from ._programs import problem_program

Array = jax.Array

#: a peak within this (relative) of the objective or its bound is a candidate active constraint (a polished
#: point stops short of a vertex: two noise peaks at 10 and 9.9986, measured)
PEAK_RTOL = 1e-3
#: a band grid point within this many dB of an end is a candidate (on the thesis grid's 0.1 rad/s steps
#: neighbours of an active point lie within 1e-2 dB)
BAND_TOL_DB = 1e-4
#: the tolerances of the second try of `active_set` where the first one's candidates have no KKT point
TIGHT = (1e-6, 1e-6)
#: Newton steps onto the KKT point of the candidates (`refine`)
NEWTON_STEPS = 12
#: the relative step h (in log p) of the central differences of the problem's numbers
NUMBER_STEP = 1e-5
#: data paths whose numbers `problem_numbers` carries (the first key; or params.NAME.fixed|bounds, or
#: controller.I.KEY for a key of the block's `constants`)
KKT_DATA = ("plant", "plant_set", "goal")


class NotSmooth(Exception):
    """The KKT elasticity does not apply at this point; the message says why."""


def problem_numbers(problem: DesignProblem) -> dict:
    """The numbers of ``problem`` a datum can change, as a pytree of float arrays: the plant polynomials
    (P plants), every parameter's value (fixed ones; 0 for free), the decision bounds, each peak goal's
    weights (ascending num, den) and log bound, each band's bounds and reference, each block's constants
    (``blocks``: block index → file key → array, `Block.constants`: an ESπ block's model (M, B, K), K_V,
    filter corners, observer gain)."""
    weights, logb, bands = {}, {}, {}
    for i, g in enumerate(problem.goals):
        pk = peak_goal(g)
        if pk is not None:
            one = (np.ones(1), np.ones(1))
            weights[i] = [one if w is None else tuple(np.asarray(a, float) for a in w.ascending) for w in pk.weights]
            logb[i] = np.float64(math.log(pk.bound) if pk.hard else 0.0)
        elif isinstance(g, Band):
            bands[i] = (g.lower, g.upper, *(np.asarray(a, float) for a in g.reference.ascending))
    lo, hi = problem.z_limits()
    theta = np.array([0.0 if p.fixed is None else float(p.fixed) for p in problem.params])
    pp = PlantPolynomials(*(np.asarray(x, float) for x in problem.plant_polynomials))
    blocks = {b: {k: np.asarray(v, float) for k, v in f.block.constants().items()}
              for b, f in enumerate(problem.controller) if f.block.constants()}  # fmt: skip
    return {"plants": pp, "theta": theta, "zlo": lo, "zhi": hi, "weights": weights, "logb": logb, "bands": bands,
            "blocks": blocks}  # fmt: skip


def controller_of(problem: DesignProblem, n: dict) -> tuple:
    """The problem's controller with each block's constants (`Block.constants`) those of the numbers ``n``."""
    return tuple(dataclasses.replace(f, block=f.block.with_constants(n["blocks"][b])) if b in n["blocks"] else f
                 for b, f in enumerate(problem.controller))  # fmt: skip


def _named(problem: DesignProblem, n: dict, z):
    out, k = {}, 0
    for i, p in enumerate(problem.params):
        if p.fixed is not None:
            out[p.name] = n["theta"][i]
        else:
            out[p.name] = jnp.exp(z[k]) if p.log else z[k]
            k += 1
    return out


def _weighted_row(problem: DesignProblem, loop, gi: int, n: dict) -> Rational:
    """`goal_row` with the weights of ``n``."""
    goal = peak_goal(problem.goals[gi])
    chans = [loop.channel(problem.structure, i, s) for i, s in goal.channels]
    nums = [jnp.asarray(w[0]) for w in n["weights"][gi]]
    dens = [jnp.asarray(w[1]) for w in n["weights"][gi]]
    length = loop.chi.shape[-1] + sum(d.shape[0] - 1 for d in dens)
    den = poly.mul_all(loop.chi, *dens, length=length)
    rows = [poly.mul_all(ch.num, nums[k], *[d for j, d in enumerate(dens) if j != k], length=length)
            for k, ch in enumerate(chans)]  # fmt: skip
    return Rational(jnp.stack(rows), den)


def _band_db(problem: DesignProblem, loop, gi: int, n: dict, k: int):
    """``20 log10 |T/T_ref|(jω_k)`` with the reference of ``n``."""
    g = problem.goals[gi]
    ch = loop.channel(problem.structure, *g.channel)
    rn, rd = n["bands"][gi][2], n["bands"][gi][3]
    L = ch.num.shape[-1] + max(rn.shape[0], rd.shape[0]) - 1
    num, den = poly.mul(ch.num, rd, L), poly.mul(ch.den, rn, L)
    if g.inverse:
        num, den = den, num
    v = poly.ratios(num[None], den, 1j * jnp.asarray(g.grid[k]))[0]
    return 20 * jnp.log10(jnp.abs(v))


def constraint_values(problem: DesignProblem, specs: tuple, n: dict, z, u):
    """The active constraints' values c (m,) at z, the peaks' log-frequencies u, the numbers ``n``.

    A spec is ``(kind, goal, plant, index, side)``: ``peak`` (log σ̄ at ω = e^u[index]), ``dc`` (ω = 0),
    ``limit`` (ω → ∞), each minus the log bound for a hard goal; ``band`` (``side`` +1: r_k − upper_k,
    −1: lower_k − r_k, k = index); ``bound`` (z[index] − hi, or lo − z[index])."""
    named, controller = _named(problem, n, z), controller_of(problem, n)
    loops = jax.vmap(lambda pp: interconnect(pp, controller, named, problem.structure))(
        PlantPolynomials(*(jnp.asarray(x) for x in n["plants"]))
    )
    out = []
    for kind, gi, plant, idx, side in specs:
        if kind == "bound":
            out.append(z[idx] - n["zhi"][idx] if side > 0 else n["zlo"][idx] - z[idx])
            continue
        loop = jax.tree.map(lambda x, p=plant: x[p], loops)
        if kind == "band":
            r = _band_db(problem, loop, gi, n, idx)
            lo, hi = n["bands"][gi][0][idx], n["bands"][gi][1][idx]
            out.append(r - hi if side > 0 else lo - r)
            continue
        row = _weighted_row(problem, loop, gi, n)
        if kind == "limit":
            vals = jax.vmap(lambda r, d=row.den: poly.limit_at_infinity(r, d))(row.num)
        else:
            s = 1j * jnp.exp(u[idx]) if kind == "peak" else jnp.asarray(0j)
            vals = jnp.abs(poly.ratios(row.num, row.den, s))
        out.append(0.5 * jnp.log(jnp.sum(vals**2)) - n["logb"][gi])
    return jnp.stack(out)


def _peak_figures(problem: DesignProblem, theta: Array) -> dict:
    """At θ, per peak goal and plant: the stationary points (frequency, value, curvature, valid), the gain
    at ω = 0 and its limit at ω → ∞; per band goal the grid values r (dB). One program per problem content
    (`problem_program`)."""
    named = dict(zip((p.name for p in problem.params), theta, strict=True))

    def one(pp):
        loop = interconnect(pp, problem.controller, named, problem.structure)
        out = {}
        for i, g in enumerate(problem.goals):
            pk = peak_goal(g)
            if pk is not None:
                row = goal_row(problem, loop, pk)
                st = stationary_points(row.num, row.den)
                lim = jax.vmap(lambda r, d=row.den: poly.limit_at_infinity(r, d))(row.num)
                dc = jnp.abs(poly.ratios(row.num, row.den, jnp.asarray(0j)))
                out[str(i)] = (st.frequency, st.value, st.curvature, st.valid, jnp.sqrt(jnp.sum(lim**2)),
                               jnp.sqrt(jnp.sum(dc**2)))  # fmt: skip
            elif isinstance(g, Band):
                r = band_ratio(problem, loop, g)
                out[str(i)] = 20 * jnp.log10(jnp.abs(poly.ratios(r.num[None], r.den, 1j * jnp.asarray(g.grid))[0]))
        return out

    return jax.vmap(one)(PlantPolynomials(*(jnp.asarray(x) for x in problem.plant_polynomials)))


def active_set(
    problem: DesignProblem, z: np.ndarray, cert: dict, rtol: float = PEAK_RTOL, band_db: float = BAND_TOL_DB
) -> tuple[tuple, np.ndarray, list[str]]:
    """The candidate active constraints at the certified point z: ``(specs, u0, labels)``
    (`constraint_values`): peaks within ``rtol`` (relative), band points within ``band_db``; `NotSmooth`
    where an active goal is one the method does not differentiate."""
    theta = np.array([cert["values"][p.name] for p in problem.params], dtype=np.float64)
    figs = jax.tree.map(np.asarray, problem_program(problem, _peak_figures)(theta))
    J, specs, u0, labels = cert["objective"], [], [], []
    for gi, g in enumerate(problem.goals):
        pk, fig = peak_goal(g), cert["goals"][g.name]
        if pk is not None:
            ref = pk.bound if pk.hard else J
            if fig["value"] < ref * (1 - rtol):
                continue
            w, v, curv, ok, lim, dc = figs[str(gi)]
            before = len(specs)
            for plant in range(w.shape[0]):
                for k in np.flatnonzero(ok[plant] & (curv[plant] < 0) & (v[plant] >= ref * (1 - rtol))):
                    specs.append(("peak", gi, plant, len(u0), 0))
                    u0.append(math.log(float(w[plant, k])))
                    labels.append(f"{g.name} peak at {float(w[plant, k]):.6g} rad/s (plant {plant})")
                for kind, val, at in (("dc", dc, "0"), ("limit", lim, "∞")):
                    if val[plant] >= ref * (1 - rtol):
                        specs.append((kind, gi, plant, 0, 0))
                        labels.append(f"{g.name} at ω = {at} (plant {plant})")
            if len(specs) == before:
                raise NotSmooth(f"the peak of {g.name} ({fig['value']:.9g}) is at none of its stationary points")
        elif isinstance(g, Band):
            if g.interval is not None and fig.get("interval_excess_db", -math.inf) >= -band_db:
                raise NotSmooth(f"the band {g.name} is active on its continuous interval (not differentiated)")
            r = figs[str(gi)]
            for plant in range(r.shape[0]):
                for side, near in ((1, r[plant] >= g.upper - band_db), (-1, r[plant] <= g.lower + band_db)):
                    for k in np.flatnonzero(near):
                        specs.append(("band", gi, plant, int(k), side))
                        end = "upper" if side > 0 else "lower"
                        labels.append(f"{g.name} {end} at {float(g.grid[k]):.6g} rad/s (plant {plant})")
        elif isinstance(g, GainMargin | PhaseMargin | DecayRate | PoleDamping):
            if fig["value"] <= fig["bound"] + 1e-6 * max(1.0, abs(fig["bound"])):
                raise NotSmooth(f"the goal {g.name} is active ({type(g).__name__}: not differentiated by KKT)")
    lo, hi = problem.z_limits()
    for k, p in enumerate(problem.free):
        for side, lim in ((1, hi[k]), (-1, lo[k])):
            if math.isfinite(lim) and abs(z[k] - lim) <= 1e-9 * max(1.0, abs(lim)):
                specs.append(("bound", -1, 0, k, side))
                labels.append(f"{p.name} on its {'upper' if side > 0 else 'lower'} bound")
    return tuple(specs), np.asarray(u0 or [0.0], dtype=np.float64), labels


def _derivatives(problem: DesignProblem, specs: tuple, n, dn, z, u):
    """``(c, ∂c/∂x, ∂²c/∂x², ∂c/∂n·dn, ∂²c/∂x∂n·dn)`` of the active constraints ``specs``, x = (z, u)."""
    x = jnp.concatenate([z, u])
    c = lambda nn: lambda xx: constraint_values(problem, specs, nn, xx[: z.size], xx[z.size :])  # noqa: E731
    (c0, j0), (dc, dj) = jax.jvp(lambda nn: (c(nn)(x), jax.jacfwd(c(nn))(x)), (n,), (dn,))
    return c0, j0, jax.jacfwd(jax.jacrev(c(n)))(x), dc, dj


def kkt_derivatives(problem: DesignProblem, specs: tuple):
    """``(n, dn, z, u) → (c, ∂c/∂x, ∂²c/∂x², ∂c/∂n·dn, ∂²c/∂x∂n·dn)``, x = (z, u): one program per (problem
    content, active set) (`problem_program`)."""
    return problem_program(problem, _derivatives, (specs,))


def soft_rows(problem: DesignProblem, specs: tuple) -> np.ndarray:
    """1 for the rows of soft peaks (the epigraph's ``log g_i − t``), 0 for the hard constraints."""
    soft = lambda k, gi: k in ("peak", "dc", "limit") and not peak_goal(problem.goals[gi]).hard  # noqa: E731
    return np.array([1.0 if soft(k, gi) else 0.0 for k, gi, *_ in specs])


def _reduced(jac, hess, specs: tuple, d: int, dc, djac):
    """Per active row: ``(∂c/∂z, ∂c/∂p, W_i, ∂²c/∂z∂p)`` with each finite peak's u eliminated (envelope)."""
    m = len(specs)
    A, cp, H, Hp = jac[:, :d].copy(), dc.copy(), hess[:, :d, :d].copy(), djac[:, :d].copy()
    for i, (kind, *_rest) in enumerate(specs):
        if kind != "peak":
            continue
        j = d + specs[i][3]
        cuu = hess[i, j, j]
        if not cuu < -1e-8:  # the gain's curvature in log ω at its peak: 0 at a double root
            raise NotSmooth(f"a peak whose curvature in ω is {cuu:.2g} (a double root: not a smooth maximum)")
        if abs(jac[i, j]) > 1e-5:
            raise NotSmooth(f"a peak that is not stationary in ω (∂c/∂u = {jac[i, j]:.2g})")
        H[i] -= np.outer(hess[i, :d, j], hess[i, j, :d]) / cuu
        Hp[i] -= hess[i, :d, j] * djac[i, j] / cuu
    return A, cp, H, Hp, m


def kkt_solve(jac, hess, dc, djac, specs: tuple, s: np.ndarray, labels: list, d: int):
    """``(d log J*/d log p, dz*/d log p, λ)`` of the epigraph KKT system (module docstring) from the active
    rows' derivatives in x = (z, u) (``jac`` (m, d + q), ``hess`` (m, d + q, d + q)), their derivatives
    along d numbers/d log p (``dc`` (m,), ``djac``), the soft rows ``s`` (m,) and ``d`` = dim z;
    `NotSmooth` where the system is not regular."""
    A, cp, H, Hp, m = _reduced(jac, hess, specs, d, dc, djac)
    M = np.vstack([A.T, s[None]])  # Σ λ_i ∇c_i = 0, Σ_soft λ_i = 1
    rhs = np.r_[np.zeros(d), 1.0]
    if np.linalg.matrix_rank(M, tol=1e-9 * max(1.0, np.abs(M).max())) < m:
        raise NotSmooth(
            f"the {m} active constraints' gradients are dependent (a degenerate active set: {'; '.join(labels)})"
        )
    lam = np.linalg.lstsq(M, rhs, rcond=None)[0]
    res = float(np.linalg.norm(M @ lam - rhs))
    if res > 1e-4 * max(1.0, float(np.abs(A).max())):
        raise NotSmooth(f"not a KKT point: the stationarity residual is {res:.2g} (polish the point further)")
    top = float(np.abs(lam).max())
    for li, lab in zip(lam, labels, strict=True):
        if li < -1e-8 * top:
            raise NotSmooth(f"a negative multiplier {li:.3g} of {lab}: the active set is wrong")
        if abs(li) <= 1e-8 * top:
            raise NotSmooth(
                f"{lab} is active with a zero multiplier (not strictly complementary: a one-sided derivative)"
            )
    W = np.einsum("i,ijk->jk", lam, H)
    n = d + 1 + m
    K = np.zeros((n, n))
    K[:d, :d], K[:d, d + 1 :], K[d + 1 :, :d] = W, A.T, A
    K[d, d + 1 :], K[d + 1 :, d] = -s, -s
    G = np.hstack([A, -s[:, None]])
    null = np.linalg.svd(G)[2][np.linalg.matrix_rank(G) :].T  # the tangent space of the active set in (z, t)
    if null.size:
        red = null.T @ np.pad(W, ((0, 1), (0, 1))) @ null
        if np.linalg.eigvalsh(red).min() <= 1e-10 * max(1.0, np.abs(W).max()):
            raise NotSmooth("the reduced Hessian is not positive definite (not a strict local minimum)")
    if np.linalg.cond(K) > 1e12:
        raise NotSmooth(f"the KKT matrix is singular (condition {np.linalg.cond(K):.2g})")
    sol = np.linalg.solve(K, -np.concatenate([np.einsum("i,ij->j", lam, Hp), [0.0], cp]))
    return float(lam @ cp), sol[:d], lam


def refine(prog, n0: dict, z0: np.ndarray, u0: np.ndarray, specs: tuple, s: np.ndarray):
    """Newton steps from (z0, u0) onto the KKT point of the active rows ``specs`` (equalities): every
    finite peak stationary in u, ``Σ λ_i ∇_z c_i = 0``, ``Σ_soft λ_i = 1``, ``c_i = s_i t``. Returns
    ``(z, u, λ)``; `NotSmooth` where Newton does not converge near the point."""
    d, m = z0.size, len(specs)
    peaks = [(i, d + sp[3]) for i, sp in enumerate(specs) if sp[0] == "peak"]
    zero = jax.tree.map(np.zeros_like, n0)
    z, u = z0.copy(), u0.copy()
    lam, t, res0 = None, None, None
    for _ in range(NEWTON_STEPS):
        c, jac, hess = (np.asarray(a) for a in prog(n0, zero, z, u)[:3])
        if lam is None:
            lam = np.linalg.lstsq(np.vstack([jac[:, :d].T, s[None]]), np.r_[np.zeros(d), 1.0], rcond=None)[0]
            t = float(np.max(c[s > 0])) if s.any() else 0.0
        nx = jac.shape[1]
        F = np.concatenate([[jac[i, j] for i, j in peaks], lam @ jac[:, :d], [s @ lam - 1.0], c - s * t])
        Jm = np.zeros((F.size, nx + 1 + m))
        for r, (i, j) in enumerate(peaks):
            Jm[r, :nx] = hess[i, j]
        q = len(peaks)
        Jm[q : q + d, :nx] = np.einsum("i,ijk->jk", lam, hess[:, :d, :])
        Jm[q : q + d, nx + 1 :] = jac[:, :d].T
        Jm[q + d, nx + 1 :] = s
        Jm[q + d + 1 :, :nx], Jm[q + d + 1 :, nx] = jac, -s
        step = np.linalg.lstsq(Jm, -F, rcond=None)[0]
        z, u = z + step[:d], u + step[d:nx] if nx > d else u
        t, lam = t + step[nx], lam + step[nx + 1 :]
        if res0 is None:
            res0 = float(np.linalg.norm(F[q : q + d + 1]))
        if np.abs(z - z0).max() > 0.05 or (u.size and np.abs(u - u0).max() > 0.5):
            raise NotSmooth(
                f"no KKT point of the {m} active constraints within 0.05 of the point (Newton left it; the "
                f"stationarity residual there is {res0:.2g}: the point is not a KKT point of these constraints, "
                "the polish stopped short in a flat valley or an active constraint is missing)"
            )
        if np.linalg.norm(step) < 1e-13 * max(1.0, np.linalg.norm(z)):
            break
    if np.linalg.norm(F) > 1e-8:
        raise NotSmooth(f"Newton onto the KKT point did not converge (residual {np.linalg.norm(F):.2g})")
    return z, u, lam
