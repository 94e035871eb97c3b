"""Hardening: 10,048 random parameter sets, absurd ones included, through the certificate.

The independent judge is the mechanical substitution model (Section 3.3) in
plain numpy/scipy: its poles are the generalised eigenvalues of the network
``(M s² + D s + K) x = 0`` and its impedance is a 3×3 complex solve per
frequency. Nothing here uses espijax's polynomials.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg

import espijax as ej
from espijax import THESIS_GRID, certify_chunk

PROBLEMS, POINTS = 157, 64  # 10,048 cases; POINTS is the certify chunk of the optimiser
SPECIAL = np.array([0.0, -1.0, np.nan, np.inf, -np.inf, 1e-12, 1e12])


def _draw(rng, shape, lo, hi, p_special=0.03):
    """Log-uniform values in [lo, hi], a fraction replaced by specials (0, <0, nan, ±inf, 1e±12)."""
    x = np.exp(rng.uniform(np.log(lo), np.log(hi), shape))
    mask = rng.random(shape) < p_special
    x[mask] = rng.choice(SPECIAL, size=int(mask.sum()))
    return x


def network(variant, p, plant):
    """Mass, damping and stiffness matrices of the substitution model in (q, η[, q_m])."""
    M, B, K = plant
    Kq, Km, Dq, Deta, m = p
    if variant in (1, 2):  # link -Km(q - qm); virtual mass: Km(q - qm) - Kq qm - Dq s qm
        Kmat = [[K + Km, -K, -Km], [-K, K, 0], [-Km, 0, Km + Kq]]
    else:  # ESπ3/4: link -Kq q - Km(q - qm); virtual: Km(q - qm) - Dq s qm
        Kmat = [[K + Kq + Km, -K, -Km], [-K, K, 0], [-Km, 0, Km]]
    mass = m if variant in (2, 4) else 0.0
    Mmat = np.diag([M, B, mass])
    Dmat = np.diag([0.0, Deta, Dq])
    return Mmat, Dmat, np.array(Kmat, dtype=float)


def independent_poles(variant, p, plant):
    """Finite generalised eigenvalues of the first-order form of the network."""
    Mm, Dm, Km = network(variant, p, plant)
    n = 3
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Km, -Dm]])
    E = np.block([[np.eye(n), np.zeros((n, n))], [np.zeros((n, n)), Mm]])
    w = scipy.linalg.eig(A, E, right=False)
    return w[np.isfinite(w)]


def independent_margin(variant, p, plant, ref=ej.Reference(), band=6.0):
    """max_k |20 log10 |Z/Z_V|(jω_k)| - band on the thesis grid, Z = τ_ext/(s q)."""
    Mm, Dm, Km = network(variant, p, plant)
    s = 1j * THESIS_GRID
    A = Mm[None] * s[:, None, None] ** 2 + Dm[None] * s[:, None, None] + Km[None]
    b = np.zeros((s.size, 3), dtype=complex)
    b[:, 0] = 1.0
    q = np.linalg.solve(A, b[..., None])[:, 0, 0]
    Z = 1.0 / (s * q)
    M = plant[0]
    Zv = (M * s**2 + 2 * ref.zeta * math.sqrt(ref.Kv * M) * s + ref.Kv) / s
    return float(np.max(np.abs(20 * np.log10(np.abs(Z / Zv))))) - band


# The certificate's own program at XLA's default optimisation level, not the suite's level 0
# (conftest): on 10,048 points its run outweighs the compile (measured in one process: 3.3 s
# against 7.3 s to run, 3.1 s against 1.2 s to compile); the same function, the same certificate
_certify_fuzz = jax.jit(
    certify_chunk.fun,
    static_argnums=0,
    compiler_options={**ej.CPU_COMPILER_OPTIONS, "xla_backend_optimization_level": 2},
)


@pytest.fixture(scope="module")
def fuzz():
    """The 10,048 cases and their certificates, computed once for the module."""
    rng = np.random.default_rng(6)
    variants = rng.integers(1, 5, PROBLEMS)
    half = PROBLEMS // 2
    # first half near the thesis problem (plants ±30 %, controllers in the free start box), where
    # certificates are common; second half absurd (plants over 4-5 decades, controllers over 13);
    # specials (0, <0, nan, ±inf, 1e±12) everywhere
    nominal = np.array(ej.Plant()[:3], dtype=float)  # M, B, K (undamped)
    near = nominal * _draw(rng, (half, 3), 0.7, 1.3)
    wide = np.stack([_draw(rng, PROBLEMS - half, lo, hi) for lo, hi in ((0.01, 100), (0.01, 100), (1.0, 1e5))], 1)
    plants = np.concatenate([near, wide])
    box = np.array([ej.FREE_BOX[k] for k in ej.FREE_NAMES])
    theta = np.concatenate(
        [
            np.stack([_draw(rng, (half, POINTS), lo, hi) for lo, hi in box], axis=2),
            _draw(rng, (PROBLEMS - half, POINTS, 5), 1e-6, 1e7),
        ]
    )
    with np.errstate(invalid="ignore", divide="ignore"):
        z = np.log(theta)  # 0 -> -inf, negative -> nan
    f = jnp.float64
    problems = ej.Problem(
        variant=jnp.asarray(variants),
        plant=ej.Plant(*(jnp.asarray(plants[:, i]) for i in range(3)), *(jnp.zeros(PROBLEMS),) * 3),
        ref=ej.Reference(jnp.full(PROBLEMS, f(200.0)), jnp.full(PROBLEMS, f(0.7))),
        weight=ej.Weight(jnp.full(PROBLEMS, f(150.0)), jnp.full(PROBLEMS, f(100.0))),
        band=jnp.full(PROBLEMS, f(6.0)),
    )
    cert = jax.tree.map(np.asarray, _certify_fuzz(True, problems, jnp.asarray(z)))
    return variants, plants, theta, z, cert


def test_no_false_certificate_in_ten_thousand_random_cases(fuzz):
    variants, plants, theta, z, cert = fuzz
    # m is not an element of ESπ1/3: its value may be anything there
    used = np.ones((PROBLEMS, 1, 5), dtype=bool)
    used[np.isin(variants, (1, 3)), :, 4] = False
    # judged on the controller θ = exp(z): z = -inf is the finite θ = 0 (an element removed)
    with np.errstate(over="ignore"):
        finite_theta = np.isfinite(np.exp(z))
    finite_input = (finite_theta | ~used).all(axis=2) & np.isfinite(plants).all(axis=1)[:, None]
    physical_input = finite_input & (plants > 0).all(axis=1)[:, None]
    # a non-finite or non-physical input is never certified, and never gets a finite H∞ with it
    assert not cert.certified[~physical_input].any()
    assert not np.isfinite(cert.hinf[~finite_input]).any()
    # every certificate: finite H∞, margin <= 0, stable, by construction of `certify` ...
    ok = cert.certified
    assert np.isfinite(cert.hinf[ok]).all() and (cert.margin_db[ok] <= 0).all() and cert.stable[ok].all()
    # ... and confirmed by the independent network model
    false = []
    idx = np.argwhere(ok)
    for i, j in idx:
        v, p, pl = int(variants[i]), theta[i, j], plants[i]
        poles = independent_poles(v, p, pl)
        scale = max(1.0, float(np.max(np.abs(poles))))
        unstable = np.max(poles.real) > 1e-9 * scale
        infeasible = independent_margin(v, p, pl) > 1e-6
        if unstable or infeasible:
            false.append((v, p.tolist(), pl.tolist(), bool(unstable), bool(infeasible)))
    print(f"fuzz: {z.shape[0] * z.shape[1]} cases, {int(ok.sum())} certified, {len(false)} false certificates")
    assert ok.sum() >= 100  # the draw does reach the feasible region, so the check is not vacuous
    assert not false, false[:3]


def test_gradients_are_finite_inside_the_start_boxes_and_at_their_corners():
    from espijax import start_box

    cfg = ej.SurrogateConfig(tau=0.002, tau_c=0.01, rho=30.0, delta=0.02)
    grad = jax.jit(jax.vmap(jax.grad(lambda p, z: ej.surrogate(p, z, False, cfg), argnums=1), in_axes=(None, 0)))
    rng = np.random.default_rng(7)
    for v in (1, 2, 3, 4):
        lo, hi = start_box(v, False)
        corners = np.array([[a, b] for a in (lo[0], hi[0]) for b in (lo[1], hi[1])])
        inside = lo + (hi - lo) * rng.random((252, 2))
        z = jnp.asarray(np.concatenate([corners, inside]))
        f = jnp.float64
        prob = ej.Problem(
            variant=jnp.asarray(v),
            plant=ej.Plant(*map(f, ej.Plant())),
            ref=ej.Reference(*map(f, ej.Reference())),
            weight=ej.Weight(*map(f, ej.Weight())),
            band=f(6.0),
        )
        g = np.asarray(grad(prob, z))
        assert np.isfinite(g).all(), (v, z[~np.isfinite(g).all(axis=1)])


def test_the_exact_proof_agrees_with_the_certificate_on_a_fuzz_sample(fuzz):
    """A sample of the physical fuzz cases (both halves, certified or not) re-proven in exact
    arithmetic (`espijax.proof`): the same stability, the same grid verdict wherever the float
    margin is more than 1e-9 dB from the band's edge, and every certified H∞ inside the enclosure."""
    from espijax.proof import ExactProblem, prove_point

    variants, plants, theta, z, cert = fuzz
    rng = np.random.default_rng(11)
    with np.errstate(invalid="ignore"):
        physical = (theta > 0).all(axis=2) & np.isfinite(theta).all(axis=2) & (plants > 0).all(axis=1)[:, None]
    certified = np.argwhere(cert.certified & physical)
    others = np.argwhere(~cert.certified & physical)
    sample = [
        *certified[rng.choice(len(certified), 8, replace=False)],
        *others[rng.choice(len(others), 8, replace=False)],
    ]
    for i, j in sample:
        v = int(variants[i])
        params = dict(zip(("Kq", "Km", "Dq", "Deta", "m"), map(float, theta[i, j]), strict=True))
        problem = ExactProblem.of(tuple(map(float, plants[i])), (200.0, 0.7), (150.0, 100.0), 6.0)
        proof = prove_point(v, params, problem)
        case = (v, params, plants[i].tolist())
        assert proof.stable == bool(cert.stable[i, j]), case
        margin = float(cert.margin_db[i, j])
        if proof.stable and abs(margin) > 1e-9:
            assert proof.grid_band_inside == (margin <= 0), (case, margin)
        if cert.certified[i, j]:
            enc = proof.hinf
            assert enc.proven and enc.lo * (1 - 1e-9) <= float(cert.hinf[i, j]) <= enc.hi * (1 + 1e-9), case
