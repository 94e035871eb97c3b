"""Exact peak search against 50-digit references and closed-form peaks."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import mpmath as mp
import numpy as np
import pytest
from conftest import CASES, STABLE_CASES, case_params, central_differences
from hypothesis import given, settings
from hypothesis import strategies as st
from reference import objective_peak, peak, three_dof

import espijax as ej
from espijax import poly


def controller(p):
    return ej.Controller(**{k: jnp.float64(v) for k, v in p.items()})


def padded(*coeffs):
    return poly.pad(jnp.asarray(coeffs, dtype=jnp.float64), ej.LENGTH)


@case_params(STABLE_CASES)
def test_objective_hinf_matches_mpmath(name, variant, params):
    pk = ej.objective(variant, controller(params))
    ref_value, ref_freq = objective_peak(variant, params)
    # 1e-9 is the bound; the reference is refined to 1e-25 in log ω (Brent), ~40 digits in value
    assert float(pk.value) == pytest.approx(float(ref_value), rel=1e-9)
    if ref_freq == mp.inf:
        assert math.isinf(float(pk.frequency))
    else:
        # the gain is flat at a maximum: its location is only known to ~sqrt(eps)
        assert float(pk.frequency) == pytest.approx(float(ref_freq), rel=1e-5)


@pytest.mark.parametrize("zeta", [1e-6, 1e-4, 1e-2, 0.3])
@pytest.mark.parametrize("w0", [1e-2, 31.6, 1e5])
def test_lightly_damped_resonance_closed_form(zeta, w0):
    # H = w0² / (s² + 2ζ w0 s + w0²): peak 1/(2ζ√(1-ζ²)) at w0 √(1-2ζ²)
    num = padded(w0**2)
    den = padded(w0**2, 2 * zeta * w0, 1.0)
    pk = ej.hinf_norm(num, den)
    expected = 1.0 / (2 * zeta * math.sqrt(1 - zeta**2))
    assert float(pk.value) == pytest.approx(expected, rel=1e-9)
    assert float(pk.frequency) == pytest.approx(w0 * math.sqrt(1 - 2 * zeta**2), rel=1e-6)


def test_narrow_peak_in_a_row_is_found():
    # a 1e-6-damped resonance at 300 rad/s hidden beside a broad response
    w1 = 300.0
    z = 1e-6
    den = jnp.asarray(poly.mul(jnp.asarray([w1**2, 2 * z * w1, 1.0]), jnp.asarray([10.0, 1.0]), length=ej.LENGTH))
    num = jnp.stack([padded(10.0 * w1**2 * 1e-4), padded(5.0, 1.0)])  # tiny gain, broad gain
    pk = ej.hinf_norm(num, den)
    gain = lambda w: mp.sqrt(  # noqa: E731
        abs(mp.mpf(10 * w1**2 * 1e-4) / ((w1**2 - w**2 + 2j * z * w1 * w) * (10 + 1j * w))) ** 2
        + abs((5 + 1j * w) / ((w1**2 - w**2 + 2j * z * w1 * w) * (10 + 1j * w))) ** 2
    )
    # the resonance dominates: Brent's refinement around w1 in 50 digits. The 41 points in ±1e-4 w1 are
    # 1.5e-3 rad/s apart, wider than the half-power band (2ζw1 = 6e-4 rad/s), but the gain is unimodal
    # there, so the peak lies between the best point's neighbours, which bracket the refinement
    ref, _ = peak(gain, lo=w1 * (1 - 1e-4), hi=w1 * (1 + 1e-4), n=41, at_infinity=False)
    assert float(pk.value) == pytest.approx(float(ref), rel=1e-9)
    assert float(pk.frequency) == pytest.approx(w1, rel=1e-5)


def test_unstable_marginal_and_improper_are_infinite():
    one = padded(1.0)
    unstable = ej.hinf_norm(one, padded(-1.0, 1.0))  # pole at +1
    marginal = ej.hinf_norm(one, padded(1.0, 0.0, 1.0))  # poles at ±j
    integrator = ej.hinf_norm(one, padded(0.0, 1.0))  # pole at 0
    improper = ej.hinf_norm(padded(1.0, 1.0, 1.0), padded(1.0, 1.0))
    for pk in (unstable, marginal, integrator):
        assert math.isinf(float(pk.value)) and math.isnan(float(pk.frequency))
    assert math.isinf(float(improper.value)) and math.isinf(float(improper.frequency))


@case_params(STABLE_CASES[:5])
def test_sensitivity_peaks_match_mpmath(name, variant, params):
    peaks = ej.sensitivity_peaks(variant, controller(params))
    for key in ("S", "T"):
        ref_value, _ = peak(
            lambda w, key=key: abs(three_dof(variant, params, mp.mpc(0, w))[key]),
            n=400,
            locate=lambda w, key=key: np.abs(three_dof(variant, params, 1j * w, num=float)[key]),
        )
        assert float(peaks[key].value) == pytest.approx(float(ref_value), rel=1e-9)


@case_params(STABLE_CASES[:5])
def test_continuous_impedance_margin_matches_mpmath(name, variant, params):
    c = controller(params)
    margin, _ = ej.impedance_margin_continuous(variant, c)
    Dv = 0.7 * 2 * math.sqrt(200.0)

    def log_ratio(w):
        s = mp.mpc(0, w)
        zv = (s**2 + Dv * s + 200) / s
        return abs(mp.log10(abs(three_dof(variant, params, s)["Z"] / zv)))

    def log_ratio_float64(w):
        s = 1j * w
        return np.abs(np.log10(np.abs(three_dof(variant, params, s, num=float)["Z"] * s / (s**2 + Dv * s + 200))))

    # on [0.1, 1000] with both end points: dense grid + Brent's refinement
    ref, _ = peak(log_ratio, lo=0.1, hi=1000.0, n=800, at_infinity=False, locate=log_ratio_float64)
    ref = max(ref, log_ratio(mp.mpf("0.1")), log_ratio(mp.mpf(1000)))
    assert float(margin) == pytest.approx(20 * float(ref) - 6.0, abs=1e-9)
    # the continuous margin can only be worse than the thesis-grid margin
    assert float(margin) >= float(ej.impedance_margin_grid(variant, c)) - 1e-12


def _same_figure(got: float, want) -> bool:
    want = float(want)
    return (
        got == pytest.approx(want, rel=1e-12)
        if math.isfinite(want)
        else got == want or (math.isnan(got) and math.isnan(want))
    )


@case_params(CASES)
def test_evaluate_figures_are_those_of_the_separate_exact_functions(name, variant, params):
    # evaluate's program runs its five peaks (row, S, T on [0, ∞]; Z/Z_V and Z_V/Z on the band's
    # interval) as one loop with shared padding, bounds and guards: each figure must be the one of
    # its own function (checked against mpmath above); 1e-12, as the two programs' fusions may
    # round differently in the last bits (ESπ0's continuous margin: 1e-14)
    c = controller(params)
    ev = ej.evaluate(variant, c)
    obj, peaks = ej.objective(variant, c), ej.sensitivity_peaks(variant, c)
    margin, margin_frequency = ej.impedance_margin_continuous(variant, c)
    pairs = {
        "hinf": (ev.hinf, obj.value),
        "peak frequency": (ev.peak_frequency, obj.frequency),
        "M_S": (ev.ms_db, 20 * np.log10(float(peaks["S"].value))),
        "M_S frequency": (ev.ms_frequency, peaks["S"].frequency),
        "M_T": (ev.mt_db, 20 * np.log10(float(peaks["T"].value))),
        "M_T frequency": (ev.mt_frequency, peaks["T"].frequency),
        "continuous margin": (ev.impedance_margin_continuous_db, margin),
        "continuous margin frequency": (ev.impedance_margin_frequency, margin_frequency),
    }
    for figure, (got, want) in pairs.items():
        assert _same_figure(got, want), (figure, got, float(want))


def test_routh_hurwitz_agrees_with_numpy_roots():
    rng = np.random.default_rng(3)
    for _ in range(300):
        deg = int(rng.integers(1, 9))
        c = rng.uniform(0.05, 3.0, deg + 1) * rng.choice([1.0, 1.0, 1.0, -1.0], deg + 1)
        roots = np.roots(c[::-1])
        margin = np.max(roots.real)
        if abs(margin) < 1e-6:
            continue  # numerically marginal: both answers defensible
        assert bool(ej.is_hurwitz(padded(*c))) == bool(margin < 0), c


@jax.jit  # traced variant: one compilation for every example
def _exact_and_grid_peak(variant, c):
    row = ej.objective_row(variant, c)
    pk = ej.hinf_norm(row.num, row.den)
    grid = jnp.sqrt(jnp.sum(jnp.abs(ej.freqresp(row, jnp.logspace(-3, 7, 20001))) ** 2, axis=0))
    return pk.value, jnp.max(grid), ej.is_hurwitz(row.den)


@settings(max_examples=30, deadline=None)
@given(
    variant=st.integers(1, 4),
    logs=st.lists(st.floats(-1.5, 1.5), min_size=5, max_size=5),
)
def test_hinf_is_never_below_a_dense_grid(variant, logs):
    base = {"Kq": 200.0, "Km": 2000.0, "Dq": 20.0, "Deta": 9.0, "m": 0.1}
    p = {k: base[k] * 10.0**x for k, x in zip(base, logs, strict=True)}
    exact, grid, hurwitz = map(np.asarray, _exact_and_grid_peak(variant, controller(p)))
    if not np.isfinite(exact):
        assert not bool(hurwitz)
        return
    # an exact peak can never be below any sampled value (rounding: 1e-12)
    assert float(exact) >= float(grid) * (1 - 1e-12)


def test_hinf_gradient_matches_finite_differences():
    # envelope theorem at an interior peak (start point) and at a peak at infinity (Table 4.1)
    def objective(x, v):
        row = ej.objective_row(v, ej.from_thesis(v, jnp.exp(x)))
        return ej.hinf_norm(row.num, row.den).value

    value_and_grad = jax.jit(jax.value_and_grad(objective))  # traced variant: one program for all, and both
    f = lambda x, v: value_and_grad(x, v)[0]  # noqa: E731
    for variant, named in ((2, ej.START[2]), (2, ej.TABLE_4_1[2]), (4, ej.START[4])):
        x0 = jnp.log(ej.thesis_vector(variant, named))
        v = jnp.asarray(variant)
        g = np.asarray(value_and_grad(x0, v)[1])
        h = 1e-5
        fd = central_differences(lambda x: f(x, v), x0, h)  # noqa: B023 (used in this iteration)
        # central differences of a max-function: O(h²) truncation away from ties
        np.testing.assert_allclose(g, fd, rtol=1e-5, atol=1e-9)
