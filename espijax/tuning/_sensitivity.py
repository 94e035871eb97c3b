"""Sensitivity of a certified optimum to the problem's data, by implicit differentiation.

At a certified optimum with the peak of the objective at ω → ∞ (smooth there)
and active grid constraints at fixed frequencies ω_i, the KKT system

    ∇_z log J + Σ λ_i ∇_z r_i(z, p) = 0,   r_i(z, p) = |20 log10|Z/Z_V|(ω_i)| - band = 0

(one row per active grid constraint; with as many active constraints as
parameters the optimum is a vertex) is differentiated in p:
[[H, Aᵀ], [A, 0]] [dz/dp; dλ/dp] = -[∂²L/∂z∂p; ∂r/∂p], A = ∂r/∂z, H = ∇²_zz L.
Then ``d log J*/dp = ∂ log J/∂p + ∂ log J/∂z · dz/dp``. The check is exact
re-optimisation (`reoptimised`) of perturbed problems.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from .._aot import kernel
from ..model import Plant, Reference, Weight, objective_row, poly
from ..response import THESIS_GRID
from ._certify import certify_batch
from ._descent import OptimizeConfig
from ._exact import impedance_db
from ._polish import active_grid_points, polish_batch
from ._problem import Problem, controller_from_z

#: the problem data the sensitivity is taken in (log-parameter derivatives: elasticities)
SENSITIVITY_PARAMS = ("M", "B", "K", "Kv", "band", "KN", "wc")
#: the default problem in those parameters (the `Plant`, `Reference` and `Weight` defaults, band 6 dB)
SENSITIVITY_BASE = {
    "M": Plant().M,
    "B": Plant().B,
    "K": Plant().K,
    "Kv": Reference().Kv,
    "band": 6.0,
    "KN": Weight().KN,
    "wc": Weight().wc,
}
#: problems per compiled polish call of `reoptimised` (one shape for every batch of changes)
REOPTIMISE_BATCH = 4


def sensitivity_problem(variant: int, p: dict) -> Problem:
    """The thesis-set problem of ESπ``variant`` with the data ``p`` (keys `SENSITIVITY_PARAMS`)."""
    return Problem(
        jnp.asarray(variant, dtype=jnp.int64),
        Plant(p["M"], p["B"], p["K"]),
        Reference(p["Kv"], Reference().zeta),
        Weight(p["KN"], p["wc"]),
        p["band"],
    )


@kernel(static_argnums=(0,))  # one program for the host's questions: run eagerly they were ~100 small compiles
def _grid_state(variant: int, z0, lp0):
    """At ``z0`` and log p0: the `active_grid_points` of the problem, grid indices and active mask (dim,),
    and the grid values ``r_k = 20 log10|Z/Z_V|(ω_k)`` on `THESIS_GRID` (len(THESIS_GRID),)."""
    prob = _problem_at(variant, lp0)
    _, idx, _, active = active_grid_points(prob, z0, False)
    return idx, active, impedance_db(prob, controller_from_z(prob, z0, False), jnp.asarray(THESIS_GRID))


def _problem_at(variant: int, lp: jax.Array) -> Problem:
    return sensitivity_problem(variant, dict(zip(SENSITIVITY_PARAMS, jnp.exp(lp), strict=True)))


def _log_j(variant: int, z: jax.Array, lp: jax.Array) -> jax.Array:
    """``log J`` at the certified peak location ω → ∞ (exact limit), as a function of z and log p."""
    prob = _problem_at(variant, lp)
    row = objective_row(prob.variant, controller_from_z(prob, z, False), prob.plant, prob.weight)
    lim = jax.vmap(lambda n: poly.limit_at_infinity(n, row.den))(row.num)
    return 0.5 * jnp.log(jnp.sum(lim**2))


def _constraints(variant: int, z: jax.Array, lp: jax.Array, w_act: jax.Array, signs: jax.Array) -> jax.Array:
    """The active constraints ``r_i(z, p) = |20 log10|Z/Z_V|(ω_i)| - band``."""
    prob = _problem_at(variant, lp)
    return signs * impedance_db(prob, controller_from_z(prob, z, False), w_act) - prob.band


@kernel(static_argnums=(0, 1))  # shared between processes: its trace alone takes about 2 s
def _kkt_solve(variant: int, dims: tuple[int, ...], z0, lp0, w_act, signs):
    """``(d log J*/dp, dz/dp, λ)`` of the KKT system (module docstring), derivatives in x = (y, log p) at once."""
    d = len(dims)
    idx = jnp.asarray(dims)
    x0 = jnp.concatenate([z0[idx], lp0])
    full_z = lambda y: z0.at[idx].set(y)  # noqa: E731

    def f(x):  # (1 + m,): log J and the active constraints
        z = full_z(x[:d])
        return jnp.concatenate([_log_j(variant, z, x[d:])[None], _constraints(variant, z, x[d:], w_act, signs)])

    # one forward-over-reverse pass gives the first derivatives (its primal) and every Hessian (its
    # tangents): a trace of f's derivatives once, where grad, jacfwd and hessian of L traced them thrice
    basis = jnp.eye(x0.size)
    jac, second = jax.vmap(lambda t: jax.jvp(jax.jacrev(f), (x0,), (t,)), out_axes=(None, 2))(basis)
    g_full, C_full = jac[0], jac[1:]  # (d + n_p,), (m, d + n_p)
    gJ, A, cp = g_full[:d], C_full[:, :d], C_full[:, d:]
    lam = -jnp.linalg.lstsq(A.T, gJ)[0]  # ∇J + Aᵀλ = 0
    H_full = second[0] + jnp.einsum("i,ijk->jk", lam, second[1:])  # ∇²L, L = log J + λ·r
    H, Lzp = H_full[:d, :d], H_full[:d, d:]
    m = A.shape[0]
    kkt = jnp.block([[H, A.T], [A, jnp.zeros((m, m))]])
    sol = jnp.linalg.solve(kkt, -jnp.concatenate([Lzp, cp], axis=0))
    dz = sol[:d]
    return g_full[d:] + gJ @ dz, dz, lam


def optimum_sensitivity(variant: int, z_opt: np.ndarray, base: dict | None = None) -> dict[str, np.ndarray]:
    """Derivatives of the optimal value and parameters (module docstring).

    Returns ``dlogJ`` (n_p,), ``dz`` (d, n_p) with d the active dimension, the
    multipliers ``lambda`` and the ``active_frequencies``, for p in `SENSITIVITY_PARAMS`.
    """
    base = base or SENSITIVITY_BASE
    dims = (0, 1) if variant in (2, 4) else (0,)
    z0 = jnp.asarray(z_opt)
    lp0 = jnp.log(jnp.asarray([base[k] for k in SENSITIVITY_PARAMS]))
    idx, is_active, r0 = (np.asarray(a) for a in _grid_state(variant, z0, lp0))
    active = np.sort(idx[is_active][: len(dims)])  # at most one active grid constraint per free dimension
    w_act = THESIS_GRID[active]
    signs = np.sign(r0[active])
    dlogJ, dz, lam = _kkt_solve(variant, dims, z0, lp0, w_act, signs)
    return {
        "dlogJ": np.asarray(dlogJ),
        "dz": np.asarray(dz),
        "lambda": np.asarray(lam),
        "active_frequencies": np.asarray(w_act),
    }


def reoptimised(variant: int, z_opt: np.ndarray, changes: list[dict]) -> list[tuple[np.ndarray, float]]:
    """Exact re-optimisation (`polish_batch` from z_opt, then `certify_batch`) of the default
    problem changed by each dict of ``changes``; returns ``(z, J)`` per change.

    An uncertified re-optimum is a `RuntimeError`: the finite-difference check has no point there.
    """
    probs = [sensitivity_problem(variant, SENSITIVITY_BASE | ch) for ch in changes]
    while len(probs) % REOPTIMISE_BATCH:
        probs.append(probs[0])
    out = []
    cfg = OptimizeConfig()
    n = REOPTIMISE_BATCH
    for i in range(0, len(probs), n):
        # numpy leaves: strongly typed, so the avals equal `make_problems`' and its compilation is reused
        batch = jax.tree.map(lambda *x: jnp.asarray(np.stack([np.asarray(a) for a in x])), *probs[i : i + n])
        z = np.broadcast_to(np.asarray(z_opt, dtype=float), (n, cfg.max_clusters, 2))
        only_first = np.arange(cfg.max_clusters) == 0  # the batch's shape is the run driver's; one lane is used
        zp = polish_batch(False, cfg.polish_steps, batch, z, np.broadcast_to(only_first, (n, cfg.max_clusters)))
        cert = certify_batch(False, batch, zp)
        # on the host: each indexing of a device array with new indices would be a compile of its own
        zp, certified, hinf = np.asarray(zp), np.asarray(cert.certified), np.asarray(cert.hinf)
        for j in range(n):
            if not bool(certified[j, 0]):
                raise RuntimeError(f"re-optimisation for {changes[min(i + j, len(changes) - 1)]} not certified")
            out.append((zp[j, 0], float(hinf[j, 0])))
    return out[: len(changes)]
