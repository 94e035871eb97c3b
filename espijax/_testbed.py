"""Virtual testbed: the joint with the ESπ controller sampled at 3 kHz (Section 4.2).

Plant. The joint (2.12), (2.13) with state ``x_p = (q, q̇, θ, θ̇)`` and inputs
``(u, τ_ext)``, discretised exactly for a zero-order hold over ``T = 1/rate``:
``Φ = e^{A T}``, ``Γ = ∫_0^T e^{A t} dt B`` (one matrix exponential of the block
matrix ``[[A, B], [0, 0]] T``).

Controller. Written in the time domain as the implementation computes it, not
from the transfer functions of `_miso`: filtered derivatives
``q̇_f = ω_v q_n - ω_v² x_q`` with ``ẋ_q = -ω_v x_q + q_n`` (and θ̇_f alike), the
momentum observer ``τ̂ = K_O (M q̇_f - ξ)``, ``ξ̇ = K(θ_n - q_n) + τ̂``, the τ̇̂
filter, the virtual coordinate q_m and the law (2.16)-(2.19) with q̈, q⃛ from
(3.14), (3.15). This continuous LTI system (inputs ``(q_n, θ_n, τ_meas)``, output
u) is discretised by Tustin's rule ``s = (2/T)(z - 1)/(z + 1)`` in the state-space
form with feedthrough (scipy's ``cont2discrete(method="bilinear")``). The
controller reads the sensors at sample k and applies u_k over [kT, (k+1)T)
(no computational delay); ``u`` is saturated at ±100 N m.

Signals. Band-limited white noise on q with power spectral density Φ_n
[W/Hz] (Simulink's convention: variance Φ_n · rate); an impact is a half-sine
torque pulse at the link. The sampled closed loop is linear without
saturation, so its exact frequency response (`sampled_response`) is what an
estimator must recover; it tends to the continuous MISO response as the rate
grows (tested).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ._miso import Sensors
from ._model import Controller, Plant

Array = jax.Array

#: the testbed's controller rate [Hz] (Section 4.2)
RATE = 3000.0
#: motor torque limit [N m]
SATURATION = 100.0
#: noise power spectral density used on the testbed [W/Hz]
NOISE_PSD = 1e-9
#: background sensor noise on q during impact tests [W/Hz] (an assumption: the thesis gives none)
IMPACT_BACKGROUND_PSD = 1e-14
#: default filters of the virtual testbed [rad/s] (assumptions: the thesis names no corner)
TESTBED_SENSORS = Sensors(velocity_corner=500.0, derivative_corner=500.0)


class Discrete(NamedTuple):
    """A discrete-time LTI system ``w' = A w + B y``, ``u = C w + D y``."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray


def plant_matrices(plant: Plant) -> tuple[np.ndarray, np.ndarray]:
    """Continuous ``(A, B)`` of the joint, state (q, q̇, θ, θ̇), inputs (u, τ_ext)."""
    M, B, K = (float(x) for x in plant)
    A = np.array([[0, 1, 0, 0], [-K / M, 0, K / M, 0], [0, 0, 0, 1], [K / B, 0, -K / B, 0]], dtype=float)
    Bm = np.array([[0, 0], [0, 1 / M], [0, 0], [1 / B, 0]], dtype=float)
    return A, Bm


def zoh(A: np.ndarray, B: np.ndarray, T: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation ``(Φ, Γ)`` via one block matrix exponential."""
    n, m = B.shape
    block = np.zeros((n + m, n + m))
    block[:n, :n], block[:n, n:] = A, B
    e = np.asarray(jax.scipy.linalg.expm(jnp.asarray(block * T)))
    return e[:n, :n], e[:n, n:]


def tustin(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, T: float) -> Discrete:
    """Bilinear (Tustin) discretisation with feedthrough: the map ``s = (2/T)(z-1)/(z+1)``."""
    ima = np.eye(A.shape[0]) - 0.5 * T * A
    Bd = np.linalg.solve(ima, T * B)
    return Discrete(
        A=np.linalg.solve(ima, np.eye(A.shape[0]) + 0.5 * T * A),
        B=Bd,
        C=np.linalg.solve(ima.T, C.T).T,
        D=D + 0.5 * C @ Bd,
    )


def controller_matrices(variant: int, c: Controller, plant: Plant, sensors: Sensors):
    """Continuous ``(A, B, C, D)`` of the implemented controller (module docstring).

    Inputs ``(q_n, θ_n, τ_meas)`` (τ_meas unused with an observer), output u. The
    state layout depends on the variant and the sensors; the matrices are the
    Jacobians of the (linear) time-domain law.
    """
    v = int(variant)
    M, B, K = (float(x) for x in plant)
    Kq, Km, Dq, Deta, m = (float(x) for x in c)
    if sensors.velocity_corner is None:
        raise ValueError(
            "the testbed needs a velocity filter: give velocity_corner (an ideal derivative cannot be sampled)"
        )
    if v == 0 and sensors.derivative_corner is None:
        raise ValueError("ESπ0 needs the jerk: give derivative_corner for the τ̇_ext filter")
    wv = float(sensors.velocity_corner)
    observer = sensors.observer_gain is not None
    massive = v in (2, 4)
    names = ["vq", "vth"] + (["xi"] if observer else []) + (["tf"] if v == 0 else [])
    names += [] if v == 0 else (["qm", "dqm"] if massive else ["qm"])

    def law(x, y):
        X = dict(zip(names, x, strict=True))
        qn, thn, tm = y
        dq = wv * qn - wv**2 * X["vq"]
        dth = wv * thn - wv**2 * X["vth"]
        dx = {"vq": -wv * X["vq"] + qn, "vth": -wv * X["vth"] + thn}
        if observer:
            KO = float(sensors.observer_gain)
            tau_hat = KO * (M * dq - X["xi"])
            dx["xi"] = K * (thn - qn) + tau_hat
        else:
            tau_hat = tm
        qdd = (K * (thn - qn) + tau_hat) / M  # (3.14)
        if v == 0:
            wf = float(sensors.derivative_corner)
            dtau = wf * tau_hat - wf**2 * X["tf"]
            dx["tf"] = -wf * X["tf"] + tau_hat
            qddd = (K * (dth - dq) + dtau) / M  # (3.15)
            u1, du1, ddu1 = -Kq * qn - Dq * dq, -Kq * dq - Dq * qdd, -Kq * qdd - Dq * qddd
        else:
            direct = 0.0 if v in (1, 2) else Kq
            stiff = Km + Kq if v in (1, 2) else Km
            qm = X["qm"]
            if massive:
                dqm = X["dqm"]
                ddqm = (Km * qn - stiff * qm - Dq * dqm) / m
                dx["qm"], dx["dqm"] = dqm, ddqm
            else:
                dqm = (Km * qn - stiff * qm) / Dq
                ddqm = (Km * dq - stiff * dqm) / Dq
                dx["qm"] = dqm
            u1 = -direct * qn - Km * (qn - qm)
            du1 = -direct * dq - Km * (dq - dqm)
            ddu1 = -direct * qdd - Km * (qdd - ddqm)
        u = u1 - Deta * (dth - du1 / K) + (B / K) * ddu1  # (2.16)-(2.19)
        return jnp.stack([dx[k] for k in names]), u

    x0, y0 = jnp.zeros(len(names)), jnp.zeros(3)
    (A, Bc), (C, D) = (jax.jacfwd(lambda x, y, i=i: law(x, y)[i], argnums=(0, 1))(x0, y0) for i in (0, 1))
    return np.asarray(A), np.asarray(Bc), np.asarray(C)[None, :], np.asarray(D)[None, :]


class Testbed(NamedTuple):
    """The sampled loop: plant ``(Φ, Γ)`` (inputs u, τ_ext) and the Tustin controller."""

    phi: np.ndarray
    gamma: np.ndarray
    controller: Discrete
    rate: float
    saturation: float


def make_testbed(
    variant: int,
    c: Controller,
    plant: Plant = Plant(),
    sensors: Sensors = TESTBED_SENSORS,
    rate: float = RATE,
    saturation: float = SATURATION,
) -> Testbed:
    """Discretise plant (ZOH) and controller (Tustin) at ``rate`` [Hz]."""
    if not (np.isfinite(rate) and rate > 0):
        raise ValueError(f"rate must be a positive number of Hz, got {rate!r}")
    T = 1.0 / rate
    phi, gamma = zoh(*plant_matrices(plant), T)
    return Testbed(phi, gamma, tustin(*controller_matrices(variant, c, plant, sensors), T), float(rate), saturation)


def closed_loop_matrices(tb: Testbed):
    """Discrete closed loop, state (x_p, w), inputs (n_q, n_θ, τ_ext), output u (no saturation)."""
    # the controller reads y = Cm x_p + (n_q, n_θ, τ_ext): the inputs enter y one to one
    Cm = np.array([[1.0, 0, 0, 0], [0, 0, 1.0, 0], [0, 0, 0, 0]])  # (q, θ, 0) of x_p
    A, Bc, C, D = tb.controller
    Gu, Gt = tb.gamma[:, :1], tb.gamma[:, 1:]
    A_cl = np.block([[tb.phi + Gu @ D @ Cm, Gu @ C], [Bc @ Cm, A]])
    B_cl = np.vstack([Gu @ D + np.hstack([np.zeros((4, 2)), Gt]), Bc])
    C_cl = np.hstack([D @ Cm, C])
    return A_cl, B_cl, C_cl, D


def sampled_response(tb: Testbed, omega: np.ndarray) -> dict[str, np.ndarray]:
    """Exact frequency responses of the sampled loop at ``z = e^{jωT}``: u/n_q, u/n_θ, u/τ_ext."""
    A, B, C, D = closed_loop_matrices(tb)
    z = np.exp(1j * np.asarray(omega, dtype=float) / tb.rate)
    n = A.shape[0]
    H = np.stack([C @ np.linalg.solve(zk * np.eye(n) - A, B) + D for zk in z])[:, 0, :]
    return {"u_nq": H[:, 0], "u_ntheta": H[:, 1], "u_tau": H[:, 2]}


def is_stable(tb: Testbed) -> bool:
    """All closed-loop eigenvalues strictly inside the unit circle."""
    return bool(np.max(np.abs(np.linalg.eigvals(closed_loop_matrices(tb)[0]))) < 1.0)


@jax.jit
def _run(phi, gamma, ctrl: Discrete, saturation, n_q, n_theta, tau):
    Gu, Gt = gamma[:, 0], gamma[:, 1]

    def step(carry, inp):
        xp, w = carry
        nq, nth, tk = inp
        y = jnp.stack([xp[0] + nq, xp[2] + nth, tk])
        u = ctrl.C @ w + ctrl.D @ y
        ua = jnp.clip(u[0], -saturation, saturation)
        return (phi @ xp + Gu * ua + Gt * tk, ctrl.A @ w + ctrl.B @ y), (u[0], ua, xp[0])

    carry0 = (jnp.zeros(phi.shape[0]), jnp.zeros(ctrl.A.shape[0]))
    _, (u, ua, q) = jax.lax.scan(step, carry0, (n_q, n_theta, tau))
    return u, ua, q


class Run(NamedTuple):
    """Sampled signals (n,): commanded u, applied (saturated) u, link angle q."""

    u: np.ndarray
    u_applied: np.ndarray
    q: np.ndarray


def simulate(tb: Testbed, n_q: np.ndarray, n_theta: np.ndarray | None = None, tau_ext: np.ndarray | None = None) -> Run:
    """Run the sampled loop from rest for the given input samples (each (n,))."""
    n_q = np.asarray(n_q, dtype=float)
    zeros = np.zeros_like(n_q)
    n_theta = zeros if n_theta is None else np.asarray(n_theta, dtype=float)
    tau_ext = zeros if tau_ext is None else np.asarray(tau_ext, dtype=float)
    ctrl = Discrete(*(jnp.asarray(x) for x in tb.controller))
    out = _run(jnp.asarray(tb.phi), jnp.asarray(tb.gamma), ctrl, tb.saturation, n_q, n_theta, tau_ext)
    return Run(*(np.asarray(x) for x in out))


def band_limited_noise(rng: np.random.Generator, samples: int, rate: float, psd: float = NOISE_PSD) -> np.ndarray:
    """White noise of power spectral density ``psd`` [W/Hz], band-limited by sampling: variance psd · rate."""
    return rng.standard_normal(samples) * np.sqrt(psd * rate)


def impact_train(samples: int, rate: float, peak: float, width: float, period: float) -> np.ndarray:
    """Half-sine torque pulses of ``peak`` [N m] and ``width`` [s], one every ``period`` [s]."""
    t = np.arange(samples) / rate
    phase = np.mod(t, period)
    return np.where(phase < width, peak * np.sin(np.pi * phase / width), 0.0)


class Experiment(NamedTuple):
    """One virtual-testbed measurement and its analytic references.

    ``estimate`` is the H1 estimate (`h1_estimate`) of u over the excitation
    (n_q for noise, τ_ext for impact); ``sampled``, ``miso`` and ``siso`` are the
    exact sampled-loop, continuous MISO and continuous SISO responses on
    ``estimate.omega`` (the SISO N for noise, D for impact). ``run`` holds the
    signals, ``excitation`` the injected one.
    """

    signal: str
    estimate: object
    sampled: np.ndarray
    miso: np.ndarray
    siso: np.ndarray
    run: Run
    excitation: np.ndarray


def run_experiment(
    variant: int,
    c: Controller,
    plant: Plant = Plant(),
    sensors: Sensors = TESTBED_SENSORS,
    signal: str = "noise",
    seconds: float = 30.0,
    rate: float = RATE,
    psd: float | None = None,
    impact_peak: float = 10.0,
    impact_width: float = 0.004,
    impact_period: float = 4.0,
    impact_window: float = 0.25,
    segment_seconds: float = 2.0,
    seed: int = 0,
) -> Experiment:
    """Noise (Hann windows, 50 % overlap) or impact (exponential windows, one per impact) test.

    ``psd`` is the noise on q [W/Hz]: the excitation of the noise test (default
    `NOISE_PSD`) and a background sensor noise in the impact test (default
    `IMPACT_BACKGROUND_PSD`), so that the impact's coherence falls where the pulse
    has no energy, as on the testbed (Fig 4.16). The exponential window's time
    constant is ``impact_window`` of the impact period.
    """
    from ._analysis import freqresp  # noqa: PLC0415
    from ._frf import exponential, h1_estimate, hann  # noqa: PLC0415
    from ._miso import miso_responses  # noqa: PLC0415
    from ._model import transfer_functions  # noqa: PLC0415

    if signal not in ("noise", "impact"):
        raise ValueError(f"signal must be 'noise' or 'impact', got {signal!r}")
    if not (np.isfinite(seconds) and seconds > 0):
        raise ValueError(f"seconds must be positive, got {seconds!r}")
    tb = make_testbed(variant, c, plant, sensors, rate)
    if not is_stable(tb):
        raise ValueError(f"the sampled loop is unstable at {rate:g} Hz: nothing to measure")
    if psd is None:
        psd = NOISE_PSD if signal == "noise" else IMPACT_BACKGROUND_PSD
    n = int(round(seconds * rate))
    rng = np.random.default_rng(seed)
    noise = band_limited_noise(rng, n, rate, psd)
    if signal == "noise":
        segment = int(round(segment_seconds * rate))
        if not 2 <= segment <= n:
            raise ValueError(f"the run of {seconds:g} s is shorter than one {segment_seconds:g} s segment")
        run = simulate(tb, noise)
        est = h1_estimate(noise, run.u, rate, segment, hann(segment), overlap=0.5)
        excitation = noise
    else:
        segment = int(round(impact_period * rate))
        if not 2 <= segment <= n:
            raise ValueError(f"the run of {seconds:g} s is shorter than one impact period of {impact_period:g} s")
        tau = impact_train(n, rate, impact_peak, impact_width, impact_period)
        run = simulate(tb, noise, tau_ext=tau)
        est = h1_estimate(tau, run.u, rate, segment, exponential(segment, impact_window), overlap=0.0)
        excitation = tau
    w = est.omega
    key, siso_key = ("u_nq", "N") if signal == "noise" else ("u_tau", "D")
    sampled = sampled_response(tb, w)[key]
    w_pos = np.where(w > 0, w, 1e-3)  # the DC bin: evaluated just above 0
    miso = miso_responses(variant, c, plant, w_pos, sensors)[key]
    siso = np.asarray(freqresp(transfer_functions(int(variant), c, plant)[siso_key], jnp.asarray(w_pos)))
    return Experiment(signal, est, sampled, miso, siso, run, excitation)


def summarise_experiment(exp: Experiment, min_coherence: float = 0.9) -> dict:
    """Figures of an experiment: peaks, effort and the estimate's deviation where γ² >= min_coherence.

    Deviations are ``|20 log10 |H1/H_ref||`` in dB over the coherent bins with ω > 0,
    against the exact sampled loop and against the continuous MISO response.
    """
    est = exp.estimate
    ok = (est.coherence >= min_coherence) & (est.omega > 0) & np.isfinite(est.h1)
    any_ok = bool(np.any(ok))

    def deviation(ref, stat=np.max):
        """``stat`` of |20 log10 |H1/ref|| over the coherent bins (None if there are none)."""
        return float(stat(np.abs(20 * np.log10(np.abs(est.h1[ok]) / np.abs(ref[ok]))))) if any_ok else None

    gain = np.abs(est.h1)
    peak = int(np.argmax(np.where(ok, gain, -np.inf))) if any_ok else None
    return {
        "signal": exp.signal,
        "segments": est.segments,
        "coherent_bins": int(np.sum(ok)),
        "bins": int(est.omega.size - 1),
        "coherent_up_to_rad_s": float(est.omega[ok].max()) if any_ok else None,
        "peak_gain": None if peak is None else float(gain[peak]),
        "peak_gain_frequency_rad_s": None if peak is None else float(est.omega[peak]),
        "peak_control_effort_nm": float(np.max(np.abs(exp.run.u))),
        "saturated_samples": int(np.sum(exp.run.u != exp.run.u_applied)),
        "max_deviation_from_sampled_db": deviation(exp.sampled),
        "max_deviation_from_miso_db": deviation(exp.miso),
        "p95_deviation_from_miso_db": deviation(exp.miso, lambda d: np.percentile(d, 95)),
        "min_coherence": min_coherence,
    }


def write_experiment(exp: Experiment, summary: dict, out) -> list:
    """``frf.csv`` (ω, H1, γ², analytic responses), ``frf.png`` and ``summary.json`` in folder ``out``."""
    import json  # noqa: PLC0415
    from pathlib import Path  # noqa: PLC0415

    import matplotlib  # noqa: PLC0415

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    est = exp.estimate
    db = lambda h: 20 * np.log10(np.abs(h))  # noqa: E731
    with np.errstate(divide="ignore"):
        table = np.column_stack(
            [est.omega, db(est.h1), np.angle(est.h1), est.coherence, db(exp.sampled), db(exp.miso), db(exp.siso)]
        )
    csv = out / "frf.csv"
    header = "omega_rad_s,h1_db,h1_phase_rad,coherence,sampled_db,miso_db,siso_db"
    np.savetxt(csv, table[1:], delimiter=",", header=header, comments="", fmt="%.10g")
    name = "u/n_q" if exp.signal == "noise" else "u/τ_ext"
    fig, (ax, axc) = plt.subplots(2, 1, figsize=(7.5, 5.5), sharex=True, gridspec_kw={"height_ratios": [3, 1]})
    w = est.omega[1:]
    ax.semilogx(w, db(est.h1[1:]), color="0.6", lw=0.8, label="H1 estimate (virtual testbed)")
    ax.semilogx(w, db(exp.miso[1:]), "C3", label="MISO, continuous")
    ax.semilogx(w, db(exp.siso[1:]), "k--", label="SISO model (3.19)" + (" N" if exp.signal == "noise" else " D"))
    ax.set_ylabel(f"|{name}| [dB]")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(f"{exp.signal} test: estimate against the analytic responses")
    axc.semilogx(w, est.coherence[1:], color="C0")
    axc.axhline(summary.get("min_coherence", 0.9), color="k", lw=0.6, ls=":")
    axc.set_ylabel("γ²")
    axc.set_xlabel("ω [rad/s]")
    axc.set_ylim(0, 1.05)
    axc.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    png = out / "frf.png"
    fig.savefig(png, dpi=110)
    plt.close(fig)
    js = out / "summary.json"
    js.write_text(json.dumps(summary, indent=2))
    return [csv, png, js]
