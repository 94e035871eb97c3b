"""The sampled noise model: the exact sampled loop in w against the testbed and an mpmath discrete loop.

Every test that compiles the sampled loop is in the slow set (`python -m pytest -m slow tests/test_sampled.py`):
its first program costs more than the default suite's budget for this model allows."""

from __future__ import annotations

from fractions import Fraction

import jax
import mpmath as mp
import numpy as np
import pytest

import espijax as ej
from espijax import Sampling, physical_frequency, sampled_frequency, sampled_transfer_functions


@jax.jit
def _jit_loop(variant, c, plant, sensors, sampling):
    return ej.build_loop(variant, c, plant, ej.Reference(), ej.Weight(), sensors, sampling)


def _loop(c, plant, sensors, sampling, variant=2):
    """`build_loop` as one compiled program shared by the tests (eagerly, each operation compiled its own)."""
    f64 = lambda t: type(t)(*(np.float64(x) for x in t))  # noqa: E731
    return _jit_loop(np.int64(variant), f64(c), f64(plant), ej.sensor_arrays(sensors), ej.sampling_arrays(sampling))


ESPI2 = ej.from_thesis(2, ej.thesis_vector(2, {"X": 2.71935, "m": 0.390913}))
OBSERVER = ej.Sensors(observer_gain=200.0, velocity_corner=500.0, derivative_corner=500.0)
DAMPED = ej.Plant(dK=0.5, dtheta=0.3, dq=0.2)
OMEGA = np.array([0.3, 3.0, 30.0, 300.0, 1000.0, 2500.0])  # rad/s, below the 1 kHz Nyquist 3141.6


def _responses(rate, delay, sensors=OBSERVER, plant=DAMPED, variant=2, c=ESPI2, omega=OMEGA):
    tfs = sampled_transfer_functions(variant, c, plant, ej.Reference(), sensors, Sampling(rate, delay))
    nu = sampled_frequency(1.0 / rate, omega)
    return {k: np.asarray(ej.freqresp(tf, np.asarray(nu))) for k, tf in tfs.items()}


def _mp_discrete_loop(rate, delay, sensors, plant, variant, c, omega, dps=40):
    """The discrete loop at z = e^{jωT} from the hold-equivalent plant (mpmath expm at ``dps`` digits),
    the Tustin controller of the implementation's time-domain law and z^{-D}, composed as transfer
    functions (no polynomial algebra, no w map)."""
    with mp.workdps(dps):
        T = mp.mpf(1) / mp.mpf(rate)
        A, B = (mp.matrix(x.tolist()) for x in ej.plant_matrices(plant))
        blk = mp.zeros(6, 6)
        for i in range(4):
            for j in range(4):
                blk[i, j] = A[i, j] * T
            for j in range(2):
                blk[i, 4 + j] = B[i, j] * T
        E = mp.expm(blk)
        phi, gam = E[:4, :4], E[:4, 4:]
        Ac, Bc, Cc, Dc = (mp.matrix(x.tolist()) for x in ej.controller_matrices(variant, c, plant, sensors))
        n = Ac.rows
        eye = mp.eye(n)
        out = {k: [] for k in ("u_nq", "u_ntheta", "D", "q_tau")}
        for w in omega:
            z = mp.exp(1j * mp.mpf(float(w)) * T)
            s = 2 / T * (z - 1) / (z + 1)  # Tustin: the controller's transfer function at s(z)
            K = Cc * mp.inverse(s * eye - Ac) * Bc + Dc  # (1, 3): (q_n, θ_n, τ_meas)
            P = mp.matrix([[1, 0, 0, 0], [0, 0, 1, 0]]) * mp.inverse(z * mp.eye(4) - phi) * gam  # (2, 2)
            lag = z ** (-delay)
            loop = 1 - lag * (K[0] * P[0, 0] + K[1] * P[1, 0])
            u_tau = lag * (K[0] * P[0, 1] + K[1] * P[1, 1] + K[2]) / loop
            out["u_nq"].append(lag * K[0] / loop)
            out["u_ntheta"].append(lag * K[1] / loop)
            out["D"].append(u_tau)
            out["q_tau"].append(P[0, 0] * u_tau + P[0, 1])
        return {k: np.array([complex(x) for x in v]) for k, v in out.items()}


def _rel(a, b):
    return float(np.max(np.abs(a - b) / np.abs(b)))


@pytest.mark.slow
@pytest.mark.parametrize("rate", [3000.0, 1000.0])
def test_sampled_loop_equals_the_testbeds_exact_sampled_response(rate):
    # the testbed's closed loop is a state-space solve of (zI - A_cl) at z = e^{jωT}: independent of the
    # w map. Near z = 1 that solve loses digits (2e-10 at 0.3 rad/s against mpmath, where the w form's
    # delta-form plant holds 6e-13), so the compare starts at 3 rad/s
    tb = ej.make_testbed(2, ESPI2, DAMPED, OBSERVER, rate)
    want = ej.sampled_response(tb, OMEGA[1:])
    got = {k: v[1:] for k, v in _responses(rate, 0).items()}
    for key, ref in (("u_nq", "u_nq"), ("u_ntheta", "u_ntheta"), ("D", "u_tau")):
        assert _rel(got[key], want[ref]) < 1e-10, key


@pytest.mark.slow
@pytest.mark.parametrize("delay", [0, 1, 3])
def test_sampled_loop_equals_an_mpmath_discrete_loop(delay):
    rate = 1000.0
    want = _mp_discrete_loop(rate, delay, OBSERVER, DAMPED, 2, ESPI2, OMEGA)
    got = _responses(rate, delay)
    for key in want:
        assert _rel(got[key], want[key]) < 1e-11, (key, _rel(got[key], want[key]))  # measured ≤ 6e-13


def test_frequency_maps_are_inverse():
    T = 1e-3
    w = np.array([0.1, 10.0, 1000.0, 3000.0])
    np.testing.assert_allclose(np.asarray(physical_frequency(T, sampled_frequency(T, w))), w, rtol=1e-14)


def _hinf(rate, delay, plant=DAMPED):
    lp = _loop(ESPI2, plant, OBSERVER, Sampling(rate, delay))
    return float(ej.hinf_norm(lp.row.num, lp.row.den).value)


@pytest.mark.slow
@pytest.mark.parametrize("delay", [0, 1])
def test_continuous_limit_is_first_order_in_T(delay):
    # the hold's half-sample lag (and the delay's whole samples) are O(T): doubling the rate halves the
    # distance to the continuous MISO figures. Measured ratios 2.003-2.006 (H∞, u/n_q, D at 1..1000 rad/s)
    mrow = ej.miso_objective_row(2, ESPI2, DAMPED, ej.Weight(), OBSERVER)
    h_miso = float(ej.hinf_norm(mrow.num, mrow.den).value)
    tfs = ej.miso_transfer_functions(2, ESPI2, DAMPED, ej.Reference(), OBSERVER)
    omega = np.array([1.0, 10.0, 55.0, 200.0, 1000.0])
    cont = {k: np.asarray(ej.freqresp(tfs[k], omega)) for k in ("u_nq", "D")}
    errors = []
    for rate in (2e4, 4e4):
        got = _responses(rate, delay, omega=omega)
        errors.append([abs(_hinf(rate, delay) - h_miso)] + [_rel(got[k], cont[k]) for k in cont])
    ratios = np.array(errors[0]) / np.array(errors[1])
    assert np.all((ratios > 1.9) & (ratios < 2.1)), ratios


@pytest.mark.slow
@pytest.mark.parametrize("rate", [1e4, 1e5])
def test_peak_of_a_biproper_row_against_a_dense_grid(rate):
    # the sampled row is biproper in w (finite at Nyquist): the peak search's h = f'g - fg' then has a
    # top coefficient that cancels exactly; left as rounding noise it gave a spurious root that spoiled
    # every eigenvalue (H∞ 1.0 at ω = 0 where the peak is 1.80 at 55 rad/s, with one sample of delay)
    lp = _loop(ESPI2, ej.Plant(), OBSERVER, Sampling(rate, 1))
    nu = np.logspace(-1, 7, 20001)
    grid = np.sqrt(np.sum(np.abs(np.asarray(ej.freqresp(lp.row, nu))) ** 2, axis=0))
    pk = ej.hinf_norm(lp.row.num, lp.row.den)
    assert float(pk.value) >= grid.max() * (1 - 1e-12)
    assert float(pk.value) <= grid.max() * (1 + 1e-6)  # the grid's spacing near the peak


STIFF = ej.Controller(Kq=273.3, Km=745.5, Dq=23.1, Deta=600.0, m=0.39)  # a hard motor damping
FAST = ej.Sensors(velocity_corner=2000.0, derivative_corner=2000.0)


def _delayed_spectral_radius(tb, delay):
    """max |λ| of the testbed's discrete loop with ``delay`` samples between computing u and applying it
    (the controller's state-space matrices and a shift register: no w map, no polynomials)."""
    Ac, Bc, Cc, Dc = tb.controller
    n, m = tb.phi.shape[0], Ac.shape[0]
    Cm = np.array([[1.0, 0, 0, 0], [0, 0, 1.0, 0], [0, 0, 0, 0]])
    Gu = tb.gamma[:, :1]
    size = n + m + delay
    A = np.zeros((size, size))
    A[:n, :n] = tb.phi
    A[n : n + m, :n], A[n : n + m, n : n + m] = Bc @ Cm, Ac
    u_row = np.hstack([Dc @ Cm, Cc])  # u_k from (x_p, w)
    if delay == 0:
        A[:n, : n + m] += Gu @ u_row
    else:
        A[:n, n + m + delay - 1 : n + m + delay] = Gu  # the plant applies the oldest u
        A[n + m, : n + m] = u_row[0]
        for i in range(1, delay):
            A[n + m + i, n + m + i - 1] = 1.0
    return float(np.max(np.abs(np.linalg.eigvals(A))))


@pytest.mark.slow
def test_a_delay_that_destabilises_is_refused_at_certification():
    # stable at delay 0, unstable at delay 1 (1 kHz): Hurwitz of χ in w against the spectral radius of the
    # testbed's delayed loop; the certificate refuses the unstable loop (not stable, ‖·‖∞ = ∞)
    tb = ej.make_testbed(2, STIFF, ej.Plant(), FAST, 1000.0)
    for delay, stable in ((0, True), (1, False)):
        assert (_delayed_spectral_radius(tb, delay) < 1) is stable
        lp = _loop(STIFF, ej.Plant(), FAST, Sampling(1000.0, delay))
        assert bool(ej.is_hurwitz(lp.characteristic)) is stable


@pytest.mark.slow
def test_vmapped_certificates_equal_one_point_at_a_time():
    # the tuning stage's batched program (problems × points, vmapped) against certify_controller point by point
    sampling = Sampling(1000.0, 1)
    problems = ej.make_problems([2, 4], sensors=ej.TESTBED_SENSORS, sampling=sampling)
    named = {2: [{"X": 2.7273, "m": 0.3898}, {"X": 4.0, "m": 0.2}], 4: [{"Km": 1000.6, "m": 0.0754}, {"Km": 600.0}]}
    z = np.log([[ej.thesis_vector(v, p) for p in named[v]] for v in (2, 4)])
    batch = ej.certify_batch(False, problems, z)
    for i, v in enumerate((2, 4)):
        for j, p in enumerate(named[v]):
            c = ej.from_thesis(v, ej.thesis_vector(v, p))
            one = ej.certify_controller(v, c, sensors=ej.TESTBED_SENSORS, sampling=sampling)
            np.testing.assert_allclose(batch.hinf[i, j], one.hinf, rtol=1e-12)
            np.testing.assert_allclose(batch.margin_db[i, j], one.margin_db, rtol=1e-10, atol=1e-12)
            assert bool(batch.stable[i, j]) is one.stable and bool(batch.certified[i, j]) is one.certified
    # the band as the certificate reads it, |Z(e^{jωT}) / Z_V(jω)| at the physical grid, against the mpmath
    # discrete loop's q/τ and the continuous reference M s² + D_V s + K_V at jω (ESπ2, the first point)
    omega = ej.THESIS_GRID
    q_tau = _mp_discrete_loop(
        1000.0, 1, ej.TESTBED_SENSORS, ej.Plant(), 2, ej.from_thesis(2, ej.thesis_vector(2, named[2][0])), omega, dps=30
    )["q_tau"]
    Kv, zeta = ej.Reference()
    r_v = Kv - omega**2 + 2j * zeta * np.sqrt(Kv) * omega  # M = 1
    r_db = -20 * np.log10(np.abs(q_tau * r_v))
    assert abs(batch.margin_db[0, 0] - (np.max(np.abs(r_db)) - 6.0)) < 1e-9


def test_the_proofs_rationalised_hold_is_within_its_bound_of_mpmath():
    # φ̃1(AT) of the proof (rational series, rounded to 2^-128) against mpmath's expm of [[AT, I], [0, 0]]
    from espijax.proof._sampled import PHI1_ERROR, phi1, plant_state_space

    T = Fraction(1, 1000)
    A, _ = plant_state_space((1.0, 0.598, 374.0, 0.5, 0.3, 0.2))
    got = phi1(A, T)
    with mp.workdps(60):
        blk = mp.zeros(8, 8)
        for i in range(4):
            for j in range(4):
                blk[i, j] = mp.mpf(A[i][j].numerator) / A[i][j].denominator / 1000
            blk[i, 4 + i] = 1
        want = mp.expm(blk)
        err = max(
            abs(mp.mpf(got[i][j].numerator) / got[i][j].denominator - want[i, 4 + j])
            for i in range(4)
            for j in range(4)
        )
        assert err <= mp.mpf(PHI1_ERROR.numerator) / PHI1_ERROR.denominator


def test_the_proofs_frequency_enclosure_holds_the_warped_frequency():
    from espijax.proof._sampled import frequency_enclosure

    T = Fraction(1, 1000)
    for omega in (Fraction(1, 10), Fraction(55), Fraction(1000)):
        lo, hi = frequency_enclosure(omega, T)
        with mp.workdps(80):
            nu2 = (
                2 / mp.mpf(T.numerator) * T.denominator * mp.tan(mp.mpf(omega.numerator) / omega.denominator / 2000)
            ) ** 2
            assert mp.mpf(lo.numerator) / lo.denominator <= nu2 <= mp.mpf(hi.numerator) / hi.denominator
        assert (hi - lo) / hi < Fraction(1, 10**50)


@pytest.mark.slow
def test_the_proofs_characteristic_polynomial_has_the_models_roots():
    # the exact loop (Cramer over Q(w), χ = det/a) and the model's hand elimination: the same modes, but the
    # model's χ also carries the unused jerk filter's pole at -ω_f (ESπ2 reads no τ̇), which the proof's
    # cleared rows do not
    from espijax.proof._prove import exact_controller
    from espijax.proof._sampled import exact_sampled_loop

    sens = ej.TESTBED_SENSORS
    c = exact_controller(2, {k: float(v) for k, v in ESPI2._asdict().items()})
    chi, formal, _, _ = exact_sampled_loop(
        2, c, tuple(DAMPED), (150.0, 100.0), sens._asdict(), {"rate": 3000.0, "delay": 1}
    )
    assert len(chi) - 1 == formal
    exact = np.sort_complex(np.roots([float(x) for x in chi[::-1]]))
    model = np.asarray(_loop(ESPI2, DAMPED, sens, Sampling(3000.0, 1)).characteristic)
    model = np.roots(np.trim_zeros(model, "b")[::-1])
    model = np.sort_complex(np.delete(model, np.argmin(np.abs(model + sens.derivative_corner))))
    np.testing.assert_allclose(model, exact, rtol=1e-7)
