"""Levenberg–Marquardt for one start, in JAX: the solver both fits (`identify`'s FRF fit and the
record fit) run, vmapped over their starts.

For residuals r(z) (n,) of the decision vector z (p,) and their Jacobian J = ∂r/∂z (n, p), given
together by ``linearise(z) = (r, J)``, each iteration solves

    (JᵀJ + λ diag(JᵀJ)) dz = -Jᵀr

over the free entries of z (the others stay put) less the active bounds (a ``projected`` entry at 0
whose gradient component ``(Jᵀr)_i`` is positive, so that descent would leave z_i ≥ 0: held at 0 for
this step, the bound-constrained Gauss–Newton step), projects the ``projected`` entries onto ≥ 0,
and accepts the step where it lowers ‖r‖², dividing λ by 3, else multiplies λ by 4. It stops
after ``iterations`` steps, where an accepted step changes the cost by less than
`COST_TOLERANCE` relative or moves no entry by more than `STEP_TOLERANCE` of max(|z_i|, 1)
(MINPACK's xtol, tighter: on exact data the cost falls towards 0 and the first test alone would
run every iteration), or where λ passes 1e12.

One ``linearise`` per iteration, at the trial point: the residuals and Jacobian of the current point
are carried from the step that accepted it (a rejected step leaves them as they are), so no iteration
evaluates the residuals at a point twice, and the start's are the loop's first pass (one copy of
``linearise`` in a program: its compile and load time). The fits give ``linearise`` in closed form over the bins
(the model's polynomials and their derivatives at each bin, `_fit.py`, `_record.py`): three times
cheaper than forward-mode differentiation through each bin's complex arithmetic.
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp

#: XLA options of the kernels that run this solver (`Kernel` cpu_options): up to hundreds of iterations
#: from every start, so the run outweighs the compile, and they take XLA's default level 2 whatever the
#: environment sets (the test suite's XLA_FLAGS ask for level 0, which makes a warm `identify` of a 4 s
#: record 2.5 times slower; RUN_DOMINATED is a no-op where no flag says otherwise)
RUN_DOMINATED = {"xla_backend_optimization_level": 2}
#: an accepted step that lowers the cost by less than this, relative, ends the iteration: the
#: parameters are then within ~1e-5 standard errors of the optimum (MINPACK's ftol is 1.5e-8)
COST_TOLERANCE = 1e-10
#: an accepted step this small, relative to max(|z_i|, 1), ends the iteration
STEP_TOLERANCE = 1e-12


def levenberg_marquardt(
    linearise: Callable[[jax.Array], tuple[jax.Array, jax.Array]],
    z: jax.Array,
    free: jax.Array,
    projected: jax.Array,
    iterations: int,
) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array, jax.Array]:
    """The end point (p,), its cost ‖r‖², the iterations run and the end point's residuals (n,) and Jacobian
    (n, p) (``linearise``'s, carried: no evaluation after the loop), from the start ``z`` (p,);
    ``linearise(z)`` gives the residuals and their Jacobian; ``free``, ``projected``: (p,) bool.

    The loop's first pass takes the start itself (its linearisation evaluated in the loop, so a program
    holds ``linearise`` once); each pass then evaluates the trial point the pass before proposed."""
    mask = free.astype(jnp.float64)

    def propose(z, lam, r, jac):
        J = jac * mask[None, :]
        g = J.T @ r
        # the active bounds: a projected entry at 0 whose descent direction leaves the domain is held
        # there for this step (else its clipped step stalls the others: hundreds of tiny steps)
        m = mask * ~(projected & (z <= 0.0) & (g > 0.0))
        A = (J * m[None, :]).T @ (J * m[None, :])
        damp = lam * jnp.diag(jnp.diag(A)) + jnp.diag(1.0 - m) + 1e-300
        dz = jnp.linalg.solve(A + damp, -g * m) * m
        return jnp.where(projected, jnp.maximum(z + dz, 0.0), z + dz), dz

    def step(carry):
        z, lam, cost, i, _, r, jac, z_new, dz = carry
        r_new, jac_new = linearise(z_new)
        new_cost = jnp.sum(r_new**2)
        start = i < 0  # the first pass: the start, taken as it is
        ok = start | (new_cost < cost)
        small = jnp.max(jnp.abs(dz) / jnp.maximum(jnp.abs(z), 1.0)) <= STEP_TOLERANCE
        done = ~start & ((ok & ((cost - new_cost <= COST_TOLERANCE * cost) | small)) | (lam > 1e12))
        z, cost = jnp.where(ok, z_new, z), jnp.where(ok, new_cost, cost)
        r, jac = jnp.where(ok, r_new, r), jnp.where(ok, jac_new, jac)
        lam = jnp.where(start, lam, jnp.where(ok, lam / 3.0, lam * 4.0))
        return z, lam, cost, i + 1, done, r, jac, *propose(z, lam, r, jac)

    def going(carry):
        return (carry[3] < iterations) & ~carry[4]

    r, jac = (jnp.zeros(a.shape, a.dtype) for a in jax.eval_shape(linearise, z))
    carry = (z, jnp.float64(1e-3), jnp.float64(jnp.inf), -1, False, r, jac, z, jnp.zeros_like(z))
    z, _, cost, i, _, r, jac, *_ = jax.lax.while_loop(going, step, carry)
    return z, cost, i, r, jac
