"""The sampled model with the controller's zero-order-hold equivalent (``discretisation="zoh"``) and a
fractional computational delay: against an mpmath discrete loop, the testbed's exact sampled loop and the
continuous limit.

Every test that compiles the sampled loop is in the slow set; the default set has the cheap ones."""

from __future__ import annotations

import shutil
import subprocess

import jax
import mpmath as mp
import numpy as np
import pytest

import espijax as ej
from espijax import Sampling, sampled_frequency

ESPI2 = ej.from_thesis(2, ej.thesis_vector(2, {"X": 2.71935, "m": 0.390913}))
OBSERVER = ej.Sensors(observer_gain=200.0, velocity_corner=500.0, derivative_corner=500.0)
DAMPED = ej.Plant(dK=0.5, dtheta=0.3, dq=0.2)
OMEGA = np.array([0.3, 3.0, 30.0, 300.0, 1000.0, 2500.0])  # rad/s, below the 1 kHz Nyquist 3141.6


@jax.jit
def _jit_tfs(variant, c, plant, sensors, sampling):
    return ej.sampled_loop(variant, c, plant, sensors, sampling)


@jax.jit
def _jit_loop(variant, c, plant, sensors, sampling):
    return ej.build_loop(variant, c, plant, ej.Reference(), ej.Weight(), sensors, sampling)


def _loop(c, plant, sensors, sampling, variant=2):
    """`build_loop` as one compiled program shared by the tests."""
    f64 = lambda t: type(t)(*(np.float64(x) for x in t))  # noqa: E731
    return _jit_loop(np.int64(variant), f64(c), f64(plant), ej.sensor_arrays(sensors), ej.sampling_arrays(sampling))


def _responses(rate, delay, discretisation="zoh", sensors=OBSERVER, plant=DAMPED, variant=2, c=ESPI2, omega=OMEGA):
    f64 = lambda t: type(t)(*(np.float64(x) for x in t))  # noqa: E731
    sampling = Sampling(rate, delay, discretisation)
    lp = _jit_tfs(np.int64(variant), f64(c), f64(plant), ej.sensor_arrays(sensors), ej.sampling_arrays(sampling))
    nu = 1j * np.asarray(sampled_frequency(1.0 / rate, omega))
    h = lambda p: np.polyval(np.asarray(p)[::-1], nu)  # noqa: E731
    chi = h(lp.chi)
    return {
        "u_nq": h(lp.u_nq) / chi,
        "u_ntheta": h(lp.u_ntheta) / chi,
        "D": h(lp.u_tau) / chi,
        "q_tau": h(lp.q_tau) / chi,
    }


def _mp_zoh(A, B, T):
    n, m = A.rows, B.cols
    blk = mp.zeros(n + m, n + m)
    for i in range(n):
        for j in range(n):
            blk[i, j] = A[i, j] * T
        for j in range(m):
            blk[i, n + j] = B[i, j] * T
    E = mp.expm(blk)
    return E[:n, :n], E[:n, n:]


def mp_discrete_loop(rate, delay, sensors, plant, variant, c, omega, discretisation="zoh", dps=40):
    """The discrete loop at z = e^{jωT} from the hold-equivalent plant (mpmath expm at ``dps`` digits), the
    controller of the implementation's time-domain law (its hold equivalent by mpmath expm, or Tustin) and
    the delay D: with c = ⌈D⌉, τ = (1 - c + D)T, the command of c samples ago acts over the first τ of a
    sample, the next over the rest: the torque column ``(zI - Φ)^{-1}(Γ1 + Γ0 z) z^{-c}``,
    Γ0 = ∫_0^{T-τ} e^{As} ds B, Γ1 = e^{A(T-τ)} ∫_0^τ e^{As} ds B (each by its own expm), composed as
    transfer functions; u is the command c samples late."""
    with mp.workdps(dps):
        T = mp.mpf(1) / mp.mpf(rate)
        A, B = (mp.matrix(x.tolist()) for x in ej.plant_matrices(plant))
        c_whole = int(np.ceil(delay))
        tau = (1 - c_whole + mp.mpf(delay)) * T
        phi, gam = _mp_zoh(A, B, T)
        e_late, g0 = _mp_zoh(A, B, T - tau)  # e^{A(T - τ)}, Γ0
        _, g_tau = _mp_zoh(A, B, tau)
        g1 = e_late * g_tau
        Ac, Bc, Cc, Dc = (mp.matrix(x.tolist()) for x in ej.controller_matrices(variant, c, plant, sensors))
        if discretisation == "zoh":
            Pc, Gc = _mp_zoh(Ac, Bc, T)
        n = Ac.rows
        sel = mp.matrix([[1, 0, 0, 0], [0, 0, 1, 0]])
        out = {k: [] for k in ("u_nq", "u_ntheta", "D", "q_tau")}
        for w in omega:
            z = mp.exp(1j * mp.mpf(float(w)) * T)
            if discretisation == "zoh":
                K = Cc * mp.inverse(z * mp.eye(n) - Pc) * Gc + Dc
            else:
                K = Cc * mp.inverse(2 / T * (z - 1) / (z + 1) * mp.eye(n) - Ac) * Bc + Dc
            res = mp.inverse(z * mp.eye(4) - phi)
            Pu = sel * res * (g1[:, 0] + g0[:, 0] * z)
            Pt = sel * res * gam[:, 1]
            lag = z ** (-c_whole)
            loop = 1 - lag * (K[0] * Pu[0] + K[1] * Pu[1])
            u_tau = lag * (K[0] * Pt[0] + K[1] * Pt[1] + K[2]) / loop
            out["u_nq"].append(lag * K[0] / loop)
            out["u_ntheta"].append(lag * K[1] / loop)
            out["D"].append(u_tau)
            out["q_tau"].append(Pu[0] * u_tau + Pt[0])
        return {k: np.array([complex(x) for x in v]) for k, v in out.items()}


def _rel(a, b):
    return float(np.max(np.abs(a - b) / np.abs(b)))


@pytest.mark.slow
@pytest.mark.parametrize("delay", [0, 1, 3])
def test_zoh_loop_equals_an_mpmath_discrete_loop(delay):
    # the controller's hold equivalent by mpmath's 40-digit expm of the time-domain law's realisation,
    # against the model's chain realisation of the law's transfer function: measured ≤ 1.1e-12
    want = mp_discrete_loop(1000.0, delay, OBSERVER, DAMPED, 2, ESPI2, OMEGA)
    got = _responses(1000.0, delay)
    for key in want:
        assert _rel(got[key], want[key]) < 1e-11, (key, _rel(got[key], want[key]))


@pytest.mark.slow
@pytest.mark.parametrize("variant", [0, 1, 3, 4])
def test_zoh_law_of_every_variant_and_sensor_set_equals_mpmath(variant):
    # every degree of the law (2..6: filters, observer, q_m) through the padding to one program; 30 digits;
    # measured ≤ 2.5e-12 (ESπ0 with the observer)
    c = ej.Controller(Kq=273.3, Km=745.5, Dq=23.1, Deta=600.0, m=0.39)
    for sensors in (ej.TESTBED_SENSORS, OBSERVER):
        want = mp_discrete_loop(3000.0, 1, sensors, DAMPED, variant, c, OMEGA[:-1], dps=30)
        got = _responses(3000.0, 1, "zoh", sensors, DAMPED, variant, c, OMEGA[:-1])
        for key in want:
            assert _rel(got[key], want[key]) < 1e-11, (sensors, key, _rel(got[key], want[key]))


@pytest.mark.slow
@pytest.mark.parametrize(("rate", "first"), [(3000.0, 2), (1000.0, 3)])
def test_zoh_loop_equals_the_testbeds_exact_sampled_response(rate, first):
    # the testbed's hold-equivalent controller is expm of its time-domain realisation, its loop a
    # state-space solve at z = e^{jωT}; that solve loses digits near z = 1 (against 40-digit mpmath at
    # 3 kHz: 2.7e-9 at 0.3 rad/s, 2.6e-10 at 3 rad/s, 2.5e-11 at 30 rad/s, where the model holds 8e-13;
    # at 1 kHz 1.4e-10 at 30 rad/s), so the compare starts at 30 rad/s (3 kHz) and 300 rad/s (1 kHz)
    tb = ej.make_testbed(2, ESPI2, DAMPED, OBSERVER, rate, discretisation="zoh")
    want = ej.sampled_response(tb, OMEGA[first:])
    got = {k: v[first:] for k, v in _responses(rate, 0).items()}
    for key, ref in (("u_nq", "u_nq"), ("u_ntheta", "u_ntheta"), ("D", "u_tau")):
        assert _rel(got[key], want[ref]) < 1e-10, key


@pytest.mark.slow
@pytest.mark.parametrize("delay", [0, 1])
def test_zoh_continuous_limit_is_first_order_in_T(delay):
    # the hold equivalent lags the continuous law by half a sample, as the plant's hold does: doubling the
    # rate halves the distance to the continuous MISO responses. The second-order term is larger than
    # Tustin's (u/n_q at delay 0: ratios 1.79, 1.88, 1.94, 1.97 from 10 to 160 kHz, 2 - ratio halving too),
    # so the ratio is taken at 80 and 160 kHz (measured 1.937 and 2.005)
    tfs = ej.miso_transfer_functions(2, ESPI2, DAMPED, ej.Reference(), OBSERVER)
    omega = np.array([1.0, 10.0, 55.0, 200.0, 1000.0])
    cont = {k: np.asarray(ej.freqresp(tfs[k], omega)) for k in ("u_nq", "D")}
    errors = []
    for rate in (8e4, 1.6e5):
        got = _responses(rate, delay, omega=omega)
        errors.append([_rel(got[k], cont[k]) for k in cont])
    ratios = np.array(errors[0]) / np.array(errors[1])
    assert np.all((ratios > 1.9) & (ratios < 2.1)), ratios


@pytest.mark.slow
def test_the_testbeds_zoh_controller_is_scipys():
    # scipy's cont2discrete(method="zoh") of the implementation's continuous law: the same matrices
    from scipy.signal import cont2discrete

    mats = ej.controller_matrices(2, ESPI2, DAMPED, OBSERVER)
    got = ej.zoh_controller(*mats, 1 / 3000.0)
    want = cont2discrete(mats, 1 / 3000.0, method="zoh")[:4]
    for g, w in zip(got, want, strict=True):
        np.testing.assert_allclose(g, w, rtol=1e-12, atol=1e-12 * np.max(np.abs(w)))  # two expm codes: 2.6e-13


@pytest.mark.slow
def test_zoh_export_is_the_testbeds_and_keeps_the_static_gain():
    # a step-invariant equivalent keeps every static gain: the set point's q_d -> u gain is K1(0) of
    # Table 3.3 (ESπ2: K_m K_q/(K_m + K_q)), and the measurement columns are the testbed's matrices
    from espijax.testbed import export_controller

    ex = export_controller(2, ESPI2, ej.Plant(), ej.TESTBED_SENSORS, 3000.0, discretisation="zoh")
    tb = ej.make_testbed(2, ESPI2, ej.Plant(), ej.TESTBED_SENSORS, 3000.0, discretisation="zoh")
    for got, want in ((ex.A, tb.controller.A), (ex.B[:, 1:], tb.controller.B), (ex.D[:, 1:], tb.controller.D)):
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-14 * np.max(np.abs(want)))  # one expm block more
    n = ex.states
    dc = (ex.C @ np.linalg.solve(np.eye(n) - ex.A, ex.B[:, :1]) + ex.D[:, :1]).item()
    assert dc == pytest.approx(ESPI2.Km * ESPI2.Kq / (ESPI2.Km + ESPI2.Kq), rel=1e-9)
    assert "zero-order-hold" in ex.metadata()["discretisation"]


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler on this machine")
def test_saturating_zoh_c_export_reproduces_the_saturating_zoh_testbed(tmp_path):
    # the C99 step (strict flags) runs the hold equivalent's difference equations: a testbed run with its
    # ±100 N m limit driven past it by an impact, sample by sample to 1e-12 of its scale
    from test_export import compile_c

    from espijax.testbed import export_controller, simulate

    sensors = ej.TESTBED_SENSORS._replace(observer_gain=120.0)
    ex = export_controller(2, ESPI2, ej.Plant(), sensors, 3000.0, torque_limit=100.0, discretisation="zoh")
    program = compile_c(tmp_path, ex)
    tb = ej.make_testbed(2, ESPI2, ej.Plant(), sensors, 3000.0, saturation=100.0, discretisation="zoh")
    n, k = 3000, np.arange(3000)
    rng = np.random.default_rng(5)
    nq, nth = rng.standard_normal(n) * 1e-5, rng.standard_normal(n) * 1e-5
    run = simulate(tb, nq, nth, np.where((k > 1500) & (k < 1530), 400.0, 0.0))
    assert np.sum(np.abs(run.u) > 100.0) >= 10
    y = np.column_stack([np.zeros(n), run.q_read, run.theta_read, run.tau_read])
    feed = "\n".join(" ".join(f"{v:.17g}" for v in row) for row in y)
    out = subprocess.run([program], input=feed, capture_output=True, text=True, check=True)
    u = np.array([float(v) for v in out.stdout.split()])
    assert np.max(np.abs(u - run.u_applied)) <= 1e-12 * np.max(np.abs(run.u_applied))
    assert np.max(np.abs(u)) == 100.0


@pytest.mark.slow
def test_the_proofs_rationalised_zoh_law_is_the_models():
    # the proof's hold equivalent (companion form over Q, φ̃1 by its exact series, Faddeev) and the model's
    # (a chain realisation, float expm): the same objective σ̄²(ν) (measured ≤ 3e-14) and the proof's χ has
    # the model's roots (the model's χ carries more: the padding's and the unused jerk filter's modes)
    from espijax.proof._poly import evaluate
    from espijax.proof._prove import exact_controller
    from espijax.proof._sampled import exact_sampled_loop

    c = exact_controller(2, {k: float(v) for k, v in ESPI2._asdict().items()})
    sensors = ej.TESTBED_SENSORS
    sampling = {"rate": 3000.0, "delay": 1, "discretisation": "zoh"}
    chi, formal, (f, g), _ = exact_sampled_loop(2, c, tuple(DAMPED), (150.0, 100.0), sensors._asdict(), sampling)
    assert len(chi) - 1 == formal
    lp = _loop(ESPI2, DAMPED, sensors, Sampling(3000.0, 1, "zoh"))
    model = np.roots(np.trim_zeros(np.asarray(lp.characteristic), "b")[::-1])
    for r in np.roots([float(x) for x in chi[::-1]]):
        assert np.min(np.abs(model - r)) < 1e-9 * abs(r)
    nu = np.array([1.0, 50.0, 500.0, 5000.0])
    num = np.array([np.polyval(np.asarray(x)[::-1], 1j * nu) for x in lp.row.num])
    sigma2 = np.sum(np.abs(num) ** 2, axis=0) / np.abs(np.polyval(np.asarray(lp.row.den)[::-1], 1j * nu)) ** 2
    exact = np.array([float(evaluate(f, x * x) / evaluate(g, x * x)) for x in nu])
    np.testing.assert_allclose(sigma2, exact, rtol=1e-12)


def _fine_step_impulse(rate, delay, substeps, n, discretisation="tustin"):
    """u_k of the delayed loop after a unit impulse on the measured q at k = 0, simulated in the time domain:
    the joint stepped exactly over ``substeps`` per sample, the command u_i acting from (i + delay) T on
    (``delay * substeps`` a whole number), the testbed's discrete controller."""
    tb = ej.make_testbed(2, ESPI2, DAMPED, OBSERVER, rate, saturation=np.inf, discretisation=discretisation)
    A, B = ej.plant_matrices(DAMPED)
    phi_h, gam_h = (np.asarray(x) for x in ej.zoh(A, B, 1.0 / rate / substeps))
    late = round(delay * substeps)
    assert late == delay * substeps
    ctrl = tb.controller
    xp, w, u = np.zeros(4), np.zeros(ctrl.A.shape[0]), []
    for k in range(n):
        y = np.array([xp[0] + (k == 0), xp[2], 0.0])
        u.append((ctrl.C @ w + ctrl.D @ y).item())
        w = ctrl.A @ w + ctrl.B @ y
        for j in range(substeps):  # the command acting at k T + j h: the newest u_i with i + delay <= k + j/M
            i = k + (j - late) // substeps
            xp = phi_h @ xp + gam_h[:, 0] * (u[i] if i >= 0 else 0.0)
    return np.array(u)


@pytest.mark.slow
@pytest.mark.parametrize(("delay", "substeps"), [(1.5, 2), (0.25, 4)])
def test_a_fractional_delay_is_the_fine_step_simulation(delay, substeps):
    # the model's u/n_q (rational in w, the torque column by the modified z-transform) as an impulse
    # response, by the inverse DFT of its frequency response on an odd grid (no Nyquist point), against the
    # time-domain loop stepped exactly between the instants where the torque changes
    rate, n = 3000.0, 4095
    omega = 2 * np.pi * rate * np.arange(n // 2 + 1) / n
    h = np.fft.irfft(_responses(rate, delay, "tustin", omega=omega)["u_nq"], n=n)
    c = int(np.ceil(delay))
    u = _fine_step_impulse(rate, delay, substeps, 600)
    want = np.concatenate([np.zeros(c), u[: 600 - c]])  # the model's u: the command c samples late
    scale = np.max(np.abs(want))  # the feedthrough's impulse
    assert np.max(np.abs(h[:600] - want)) < 1e-9 * scale  # measured 1.8e-10: the DFT's wrapped tail
    # and it is not the whole-sample loop either side: the fraction moves u by 1e-4 of the scale
    for whole in (np.floor(delay), np.ceil(delay)):
        other = np.fft.irfft(_responses(rate, whole, "tustin", omega=omega)["u_nq"], n=n)
        assert np.max(np.abs(other[:600] - np.concatenate([np.zeros(c), u[: 600 - c]]))) > 1e-5 * scale


@pytest.mark.slow
@pytest.mark.parametrize(("delay", "discretisation"), [(1.5, "tustin"), (0.25, "zoh")])
def test_a_fractional_delay_equals_an_mpmath_discrete_loop(delay, discretisation):
    # Γ0, Γ1 by their own 40-digit expms: measured ≤ 1.1e-12
    want = mp_discrete_loop(1000.0, delay, OBSERVER, DAMPED, 2, ESPI2, OMEGA, discretisation)
    got = _responses(1000.0, delay, discretisation)
    for key in want:
        assert _rel(got[key], want[key]) < 1e-11, (key, _rel(got[key], want[key]))


@pytest.mark.slow
def test_the_proofs_fractional_delay_is_the_models():
    # the proof's torque column (three rationalised φ̃1: at T, T - τ and τ) against the model's: σ̄²(ν) to
    # 1e-12 (measured ≤ 4e-14), the proof's χ of its formal degree with the model's roots
    from espijax.proof._poly import evaluate
    from espijax.proof._prove import exact_controller
    from espijax.proof._sampled import exact_sampled_loop

    c = exact_controller(2, {k: float(v) for k, v in ESPI2._asdict().items()})
    sampling = {"rate": 3000.0, "delay": 1.5, "discretisation": "tustin"}
    chi, formal, (f, g), _ = exact_sampled_loop(2, c, tuple(DAMPED), (150.0, 100.0), OBSERVER._asdict(), sampling)
    assert len(chi) - 1 == formal
    lp = _loop(ESPI2, DAMPED, OBSERVER, Sampling(3000.0, 1.5))
    model = np.roots(np.trim_zeros(np.asarray(lp.characteristic), "b")[::-1])
    for r in np.roots([float(x) for x in chi[::-1]]):
        assert np.min(np.abs(model - r)) < 1e-6 * abs(r)  # the observer's double pole at -ω_v splits by √ε
    nu = np.array([1.0, 50.0, 500.0, 5000.0])
    num = np.array([np.polyval(np.asarray(x)[::-1], 1j * nu) for x in lp.row.num])
    sigma2 = np.sum(np.abs(num) ** 2, axis=0) / np.abs(np.polyval(np.asarray(lp.row.den)[::-1], 1j * nu)) ** 2
    exact = np.array([float(evaluate(f, x * x) / evaluate(g, x * x)) for x in nu])
    np.testing.assert_allclose(sigma2, exact, rtol=1e-12)


def test_a_fractional_delay_is_checked_and_echoed():
    # check_sampling takes a number of samples in [0, 8]; the proof's reader and the schema alike
    from espijax.proof import ExactProblem

    sensors = ej.TESTBED_SENSORS
    ej.check_sampling(Sampling(3000.0, 1.5), sensors)
    for bad in (8.5, -0.5, float("nan"), True):
        with pytest.raises(ej.InputError, match="delay"):
            ej.check_sampling(Sampling(3000.0, bad), sensors)
    args = ((1.0, 0.598, 374.0, 0, 0, 0), (200.0, 0.7), (150.0, 100.0), 6.0, sensors._asdict())
    assert ExactProblem.of(*args, sampling={"rate": 3000.0, "delay": 1.5, "discretisation": "zoh"}).sampling == {
        "rate": 3000.0,
        "delay": 1.5,
        "discretisation": "zoh",
    }
    with pytest.raises(ej.InputError, match="delay"):
        ExactProblem.of(*args, sampling={"rate": 3000.0, "delay": 9.5, "discretisation": "zoh"})
