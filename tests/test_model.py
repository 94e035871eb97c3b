"""Model: closed-loop polynomials against the thesis's equations in 50-digit arithmetic."""

from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp
import mpmath as mp
import numpy as np
import pytest
from conftest import CASES, assert_rel, case_params, central_differences, thesis_physical
from hypothesis import given, settings
from hypothesis import strategies as st
from reference import mechanical, three_dof

import espijax as ej
from espijax import poly

OMEGA_WIDE = np.logspace(-3, 7, 67)  # 1e-3 .. 1e7 rad/s
PLANT_RESONANCE = math.sqrt((0.598 + 1.0) * 374.0 / (0.598 * 1.0))  # zero of S, N on the jω axis
OMEGA_MID = np.logspace(-1, 4, 21)


def controller(p):
    return ej.Controller(**{k: jnp.float64(v) for k, v in p.items()})


@functools.cache
def _ref_table(variant, items, omega):
    p = dict(items)
    return [{k: complex(v) for k, v in three_dof(variant, p, mp.mpc(0, w)).items()} for w in omega]


def ref_values(variant, p, key, omega):
    """50-digit reference (cached per case: every key comes from one evaluation)."""
    table = _ref_table(variant, tuple(sorted(p.items())), tuple(float(w) for w in omega))
    return np.array([row[key] for row in table])


@case_params(CASES)
@pytest.mark.parametrize("key", ["S", "T", "N", "D", "R", "Z", "L"])
def test_closed_loop_matches_three_dof_equations(name, variant, params, key):
    # S, N and L vanish at the plant resonance on the jω axis: there the value
    # itself is ill-conditioned (relative error ~ eps/δ at relative distance δ),
    # so this grid keeps a distance; the conditioning is tested separately.
    assert np.min(np.abs(OMEGA_WIDE / PLANT_RESONANCE - 1)) > 0.1
    got = np.asarray(ej.frequency_responses(variant, controller(params), OMEGA_WIDE)[key])
    # 1e-12: the target of the issue
    assert_rel(got, ref_values(variant, params, key, OMEGA_WIDE), 1e-12, "scaled Horner, float64")


@pytest.mark.parametrize("delta", [1e-2, 1e-3, 1e-4, 1e-6])
def test_accuracy_next_to_the_plant_resonance_degrades_only_as_eps_over_delta(delta):
    p = thesis_physical(2, X=10, m_ratio=0.1)
    w = np.array([PLANT_RESONANCE * (1 - delta), PLANT_RESONANCE * (1 + delta)])
    fr = ej.frequency_responses(2, controller(p), w)
    for key in ("S", "N"):
        got = np.asarray(fr[key])
        # forward error bound of an expanded polynomial at relative distance δ from
        # a simple jω-axis root: ~L·eps·(Σ|c_k|ω^k)/|p| ~ 1e-14/δ
        assert_rel(got, ref_values(2, p, key, w), 1e-14 / delta, "ill-conditioned next to a jω zero")


@case_params(CASES)
def test_R_and_Z_equal_the_mechanical_substitution_model(name, variant, params):
    fr = ej.frequency_responses(variant, controller(params), OMEGA_MID)
    mech = [mechanical(variant, params, mp.mpc(0, w)) for w in OMEGA_MID]
    for key in ("R", "Z"):
        got = np.asarray(fr[key])
        # 1e-10: the bound for "algebraically identical" (3.3 vs 3.5)
        assert_rel(got, [complex(m[key]) for m in mech], 1e-10, f"{key} = {key}_Mech")


@case_params(CASES)
def test_sensitivity_plus_complementary_is_one(name, variant, params):
    fr = ej.frequency_responses(variant, controller(params), OMEGA_WIDE)
    total = fr["S"] + fr["T"]
    assert_rel(total, np.ones_like(OMEGA_WIDE), 1e-12, "S + T = 1 up to rounding")


@pytest.mark.parametrize("variant", [0, 1, 2, 3, 4])
def test_properness_is_exact(variant):
    cl = ej.closed_loop(variant, controller(thesis_physical(variant, X=10, Km=2000, m_ratio=0.1)))
    deg_P, deg_D = int(poly.degree(cl.P)), int(poly.degree(cl.D_num))
    expected_P = {0: 4, 1: 5, 2: 6, 3: 5, 4: 6}[variant]
    assert deg_P == expected_P
    if variant == 0:
        assert deg_D == 5  # D improper: grows like s
    else:
        assert deg_D == deg_P
        # the s⁷ term MATLAB's minreal had to cancel is exactly zero, not 1e-13
        assert np.all(np.asarray(cl.D_num[deg_P + 1 :]) == 0.0)
    # w_N N is proper for every variant: deg N = deg P + 3
    assert int(poly.degree(cl.N_num)) == deg_P + 3


def test_espi0_objective_is_infinite():
    c = ej.from_thesis(0, ej.thesis_vector(0, {}))
    pk = ej.objective(0, c)
    assert math.isinf(float(pk.value)) and math.isinf(float(pk.frequency))


def test_thesis_parameter_rules():
    # Fig 3.9: X = 10 is K_q = 220, K_m = 10 K_q (eqs. 3.30, 3.31)
    c = ej.from_thesis(2, ej.thesis_vector(2, {"X": 10.0, "m": 0.1}))
    assert float(c.Kq) == pytest.approx(220.0, rel=1e-15)
    assert float(c.Km) == pytest.approx(2200.0, rel=1e-15)
    assert float(c.Dq) == pytest.approx(0.7 * 2 * math.sqrt(220.0), rel=1e-15)
    assert float(c.Deta) == pytest.approx(0.3 * 2 * math.sqrt(374 * 0.598), rel=1e-15)
    assert float(c.m) == pytest.approx(0.1, rel=1e-15)
    # series compliance 1/Km + 1/Kq = 1/K_V (3.28)
    assert 1 / float(c.Km) + 1 / float(c.Kq) == pytest.approx(1 / 200.0, rel=1e-14)
    c3 = ej.from_thesis(3, ej.thesis_vector(3, {}))
    assert (float(c3.Kq), float(c3.Km)) == (200.0, 2000.0)


def test_published_plant_and_reference_constants():
    tfs = ej.transfer_functions(2, controller(thesis_physical(2, X=10, m_ratio=0.1)))
    # resonance of G (pole) and anti-resonance of G_d (zero); the thesis reads
    # 31.8 and 24.9 rad/s off its Fig 3.1 Bode plot: 1 % covers that reading.

    def largest_root(c):  # ascending coefficients -> max |root|
        return float(np.max(np.abs(np.roots(np.trim_zeros(np.asarray(c)[::-1], "f")))))

    w_pole, w_zero = largest_root(tfs["G"].den), largest_root(tfs["Gd"].num)
    assert w_pole == pytest.approx(31.8, rel=0.01)
    assert w_zero == pytest.approx(24.9, rel=0.01)
    # ESπV: lowest |Z_V| at 14.1 rad/s (Fig 3.6)
    w = np.linspace(10, 20, 100001)
    zv = np.abs(np.asarray(ej.freqresp(tfs["Z_V"], w)))
    assert w[np.argmin(zv)] == pytest.approx(14.1, abs=0.05)


def test_vmap_over_variants_equals_loop():
    rng = np.random.default_rng(0)
    n = 10
    variants = jnp.asarray(rng.integers(0, 5, n))
    ctrls = ej.Controller(*(jnp.asarray(rng.uniform(10, 500, n)) for _ in range(5)))

    def response(v, c):
        return ej.freqresp(ej.transfer_functions(v, c)["D"], jnp.asarray(OMEGA_MID))

    batched = jax.jit(jax.vmap(response))(variants, ctrls)
    for i in range(n):
        ci = ej.Controller(*(x[i] for x in ctrls))
        looped = jax.jit(response, static_argnums=0)(int(variants[i]), ci)
        # identical up to XLA's batched fusion order: a few ulps
        np.testing.assert_allclose(np.asarray(batched[i]), np.asarray(looped), rtol=4e-16 * 8, atol=0)


@settings(max_examples=25, deadline=None)
@given(
    variant=st.integers(1, 4),
    logs=st.lists(st.floats(-3.0, 3.0), min_size=5, max_size=5),
    log_omega=st.floats(-3.0, 7.0),
)
def test_frequency_response_property_wide_parameters(variant, logs, log_omega):
    # parameters over six decades around the thesis values
    base = {"Kq": 200.0, "Km": 2000.0, "Dq": 20.0, "Deta": 9.0, "m": 0.1}
    p = {k: base[k] * 10.0**x for k, x in zip(base, logs, strict=True)}
    w = 10.0**log_omega
    fr = ej.frequency_responses(variant, controller(p), jnp.asarray([w]))
    for key in ("N", "D", "Z", "R"):
        got = complex(fr[key][0])
        expected = complex(three_dof(variant, p, mp.mpc(0, w))[key])
        # 1e-9: random parameters can place a lightly damped root next to w;
        # the relative error is Horner's eps·cond and cond stays below 1e6 here.
        assert_rel(got, expected, 1e-9, f"{key} at random parameters")


@pytest.mark.parametrize("key", ["N", "D", "Z"])
def test_gradient_of_frequency_response_matches_finite_differences(key):
    w = jnp.asarray([3.0, 40.0, 300.0])
    x0 = jnp.log(jnp.asarray([220.0, 2200.0, 20.0, 9.0, 0.1]))

    def f(x):
        c = ej.Controller(*jnp.exp(x))
        return jnp.sum(jnp.log(jnp.abs(ej.freqresp(ej.transfer_functions(2, c)[key], w))))

    value_and_grad = jax.jit(jax.value_and_grad(f))  # one program for both
    g = np.asarray(value_and_grad(x0)[1])
    h = 1e-6
    fd = central_differences(lambda x: value_and_grad(x)[0], x0, h)
    assert np.all(np.isfinite(g))
    # central differences with h = 1e-6 in log-parameters: truncation ~h², rounding ~eps/h
    np.testing.assert_allclose(g, fd, rtol=1e-6, atol=1e-8)


def _count_traces(fun_name):
    """A counter of the traces of ``fun_name`` from now on (jax.monitoring), and its stop."""
    from jax import monitoring

    seen = []

    def listen(name, _seconds, **kw):
        if name.endswith("jaxpr_trace_duration") and kw.get("fun_name") == fun_name:
            seen.append(1)

    monitoring.register_event_duration_secs_listener(listen)
    return seen, lambda: monitoring.unregister_event_duration_listener(listen)


def test_concrete_responses_on_bucketed_grids_equal_the_traced_ones_and_share_a_program(tmp_path):
    """Concrete grids are padded to a bucketed length; inside a trace nothing is padded. The two
    must agree and keep ω's shape (rows first), and grids up to GRID_BUCKET points share one
    program: in a new artefact folder, 67, 900 and 1 points write one artefact."""
    c = ej.controller(4)
    grids = [np.logspace(-3, 7, 67), np.logspace(-1, 4, 900).reshape(30, 30), np.asarray([3.0])]
    before = ej.kernel_cache_dir()
    ej.set_kernel_cache_dir(tmp_path)
    try:
        concrete = [ej.frequency_responses(4, c, w) for w in grids]
    finally:
        ej.set_kernel_cache_dir(None if before is None else before.parent)
    assert len(list((tmp_path / "aot").glob("espijax.response._freq._frequency_responses-*"))) == 1
    inline = jax.jit(lambda w: ej.frequency_responses(4, c, w))
    for w, fr in zip(grids, concrete, strict=True):
        ref = inline(jnp.asarray(w))
        for key in ("N", "D", "Z", "S", "T"):
            assert np.shape(fr[key]) == w.shape == np.shape(ref[key])
            # the same polynomials at the same ω in two programs (the traced one folds c's constants at
            # compile time): a few ulps apart, which Horner's condition number near N's zeros magnifies
            # (measured up to 1.0e-14 relative); 1e-12 is 5,000 ulps, far below any figure's tolerance
            np.testing.assert_allclose(fr[key], np.asarray(ref[key]), rtol=1e-12, atol=0, err_msg=key)
        row = ej.objective_row(4, c, ej.Plant(), ej.Weight())
        assert np.shape(ej.freqresp(row, w)) == (2, *w.shape)  # rows first


def test_strong_jit_gives_a_python_number_and_a_numpy_scalar_one_compilation():
    python_args = (2, ej.Controller(250.0, 2000.0, 20.0, 9.0, 0.3), ej.Plant(1.0, 0.598, 374.0))
    numpy_args = (np.int64(2), *(type(t)(*map(np.float64, t)) for t in python_args[1:]))
    for wrap, traces in ((ej.strong_jit, 1), (jax.jit, 2)):  # plain jit: two signatures (weak types)

        def loop_of_test(variant, c, plant):  # a new function each time: jit caches traces per function
            return ej.closed_loop(variant, c, plant)

        seen, stop = _count_traces("loop_of_test")
        try:
            f = wrap(loop_of_test)
            a, b = f(*python_args), f(*numpy_args)
        finally:
            stop()
        assert len(seen) == traces, wrap
        for x, y in zip(a, b, strict=True):
            assert np.asarray(x).tobytes() == np.asarray(y).tobytes()
