"""The thesis's figures and tables, and new studies, as functions (used by
``experiments/*.py`` and ``espijax reproduce``).

Every function ``fig_*(out: Path, quick: bool) -> Artifact`` writes PNG figures
and a markdown table into ``out`` and returns what it wrote. Conventions: Bode
plots in dB and degrees over a log frequency axis in rad/s, constraint bands
shaded, every axis labelled with its unit, legends naming variant and
parameters.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable
from pathlib import Path

import matplotlib
import matplotlib.ticker

matplotlib.use("Agg")
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from . import _poly as poly  # noqa: E402
from ._analysis import (  # noqa: E402
    THESIS_GRID,
    closed_loop_poles,
    freqresp,
    frequency_responses,
    substitution_states,
)
from ._evaluate import evaluate  # noqa: E402
from ._model import Controller, Plant, Rational, Reference, Variant, transfer_functions  # noqa: E402
from ._params import START, TABLE_4_1, default_deta, from_thesis, thesis_vector  # noqa: E402
from ._peak import stationary_points  # noqa: E402

QUICK_STARTS = 8  # the test suite's optimize() shape: quick runs reuse its compilation
FULL_STARTS = 256


@dataclasses.dataclass
class Artifact:
    """What one study wrote: figure files, a markdown table, and a one-line summary."""

    name: str
    title: str
    figures: list[Path]
    table: str
    summary: str = ""
    data: dict = dataclasses.field(default_factory=dict)


def _db(x):
    return 20 * np.log10(np.abs(x))


def _phase(x):
    return np.degrees(np.unwrap(np.angle(x)))


def _markdown(header: list[str], rows: list[list]) -> str:
    def cell(v):
        if isinstance(v, float):
            return "inf" if math.isinf(v) else f"{v:.6g}"
        return str(v)

    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(cell(v) for v in r) + " |" for r in rows]
    return "\n".join(lines)


def _save(fig, out: Path, name: str) -> Path:
    path = out / f"{name}.png"
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def _bode(axes, omega, h, label, **kw):
    axes[0].semilogx(omega, _db(h), label=label, **kw)
    axes[1].semilogx(omega, _phase(h), label=label, **kw)
    axes[0].set_ylabel("magnitude [dB]")
    axes[1].set_ylabel("phase [deg]")
    axes[1].set_xlabel("frequency ω [rad/s]")
    for a in axes:
        a.grid(True, which="both", alpha=0.3)


def controller(variant: int, named: dict | None = None) -> Controller:
    return from_thesis(variant, thesis_vector(variant, named or {}))


@functools.lru_cache(maxsize=2)
def optimised(quick: bool) -> dict[int, dict]:
    """Certified optima of ESπ1–4 (thesis set), computed once per process."""
    from ._optimize import optimize

    res = optimize((1, 2, 3, 4), starts=QUICK_STARTS if quick else FULL_STARTS, seed=0)
    out = {}
    for r in res:
        if r.best is None:
            raise RuntimeError(f"ESπ{r.variant}: no certified optimum")
        out[r.variant] = {"named": r.best.named, "result": r}
    return out


def _label(variant: int, named: dict) -> str:
    parts = [f"{'m/M' if k == 'm' else k}={v:.4g}" for k, v in named.items()]
    return Variant(variant).label + (" (" + ", ".join(parts) + ")" if parts else "")


# --------------------------------------------------------------------------- 1


def fig_plant(out: Path, quick: bool) -> Artifact:
    """Fig 3.1 (G, G_d) and Fig 3.3 (plant with a ζ = 0.01 spring damper)."""
    p = Plant()
    w = np.logspace(0, 3, 600 if quick else 4000)
    tfs = transfer_functions(2, controller(2), p)
    w_pole = math.sqrt((p.B + p.M) * p.K / (p.B * p.M))
    w_zero = math.sqrt(p.K / p.B)
    fig, ax = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    _bode(ax, w, np.asarray(freqresp(tfs["G"], w)), "G = q/u")
    _bode(ax, w, np.asarray(freqresp(tfs["Gd"], w)), "G_d = q/τ_ext")
    ax[0].axvline(w_pole, color="k", ls=":", lw=1)
    ax[0].axvline(w_zero, color="gray", ls=":", lw=1)
    ax[0].annotate(f"resonance {w_pole:.1f} rad/s", (w_pole, 0), xytext=(40, 20), textcoords="offset points")
    ax[0].annotate(
        f"anti-resonance of G_d {w_zero:.1f} rad/s", (w_zero, -60), xytext=(-170, -30), textcoords="offset points"
    )
    ax[0].set_title("Fig 3.1: plant and disturbance model (M=1, B=0.598, K=374)")
    ax[0].legend()
    f1 = _save(fig, out, "fig3_1_plant_bode")

    zeta = 0.01
    Dk = 2 * zeta * math.sqrt(p.K * p.B * p.M / (p.B + p.M))  # modal damping of the resonance
    L = 10
    den = poly.pad(jnp.asarray([0.0, 0.0, (p.B + p.M) * p.K, Dk * (p.B + p.M), p.B * p.M]), L)
    G = Rational(poly.pad(jnp.asarray([p.K, Dk]), L), den)
    Gd = Rational(poly.pad(jnp.asarray([p.K, Dk, p.B]), L), den)
    fig, ax = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    _bode(ax, w, np.asarray(freqresp(G, w)), "G, damped")
    _bode(ax, w, np.asarray(freqresp(Gd, w)), "G_d, damped")
    ax[0].set_title(f"Fig 3.3: underdamped plant (spring damper, ζ = {zeta})")
    ax[0].legend()
    f2 = _save(fig, out, "fig3_3_underdamped_plant")
    table = _markdown(
        ["quantity", "espijax", "thesis (read off Fig 3.1)"],
        [["resonance of G, G_d [rad/s]", w_pole, 31.8], ["anti-resonance of G_d [rad/s]", w_zero, 24.9]],
    )
    return Artifact("plant", "Plant (Fig 3.1, 3.3)", [f1, f2], table)


# --------------------------------------------------------------------------- 2


def step_response(tf: Rational, t: np.ndarray) -> np.ndarray:
    """Exact step response of a proper ``tf`` at times t (uniform, t[0] = 0).

    Controllable canonical realisation in the scaled time ``ω_ref t`` and the
    zero-order-hold discretisation ``expm([[A, B], [0, 0]] h)``, exact for a step.
    """
    from ._peak import reference_frequency

    w = float(reference_frequency(tf.den))
    num = np.asarray(poly.scale_variable(tf.num, w))
    den = np.asarray(poly.scale_variable(tf.den, w))
    n = int(poly.degree(jnp.asarray(den)))
    a = den[: n + 1] / den[n]
    b = num[: n + 1] / den[n]
    d = b[n]
    c = b[:n] - d * a[:n]
    A = np.zeros((n, n))
    A[:-1, 1:] = np.eye(n - 1)
    A[-1, :] = -a[:n]
    B = np.zeros(n)
    B[-1] = 1.0
    h = (t[1] - t[0]) * w
    # padded to one size (zero rows and columns add identity blocks), so expm compiles once
    aug = np.zeros((tf.den.shape[-1] + 1, tf.den.shape[-1] + 1))
    aug[:n, :n], aug[:n, n] = A, B
    E = np.asarray(jax.scipy.linalg.expm(jnp.asarray(aug * h)))
    Ad, Bd = E[:n, :n], E[:n, n]
    x = np.zeros(n)
    y = np.empty_like(t)
    for k in range(t.size):
        y[k] = c @ x + d
        x = Ad @ x + Bd
    return y


def fig_reference(out: Path, quick: bool) -> Artifact:
    """Fig 3.5 (ESπV step response) and Fig 3.6 (Z_V and R_V)."""
    tfs = transfer_functions(2, controller(2))
    t = np.linspace(0, 1.0, 400 if quick else 2000)
    y = step_response(tfs["R_V"], t)
    fig, ax = plt.subplots(figsize=(7, 3.5))
    ax.plot(t, y, label="ESπV (K_V=200, ζ=0.7)")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("link position q / q_d [-]")
    ax.grid(alpha=0.3)
    ax.legend()
    ax.set_title("Fig 3.5: step response of ESπV")
    f1 = _save(fig, out, "fig3_5_espiv_step")
    w = np.logspace(0, 3, 800)
    zv, rv = np.asarray(freqresp(tfs["Z_V"], w)), np.asarray(freqresp(tfs["R_V"], w))
    w_min = math.sqrt(200.0 / 1.0)
    fig, ax = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    _bode(ax, w, zv, "Z_V = τ_ext/q̇ [N m s/rad]")
    _bode(ax, w, rv, "R_V = q/q_d")
    ax[0].axvline(w_min, color="k", ls=":", lw=1)
    ax[0].annotate(
        f"lowest impedance {w_min:.1f} rad/s",
        (w_min, _db(np.min(np.abs(zv)))),
        xytext=(20, -25),
        textcoords="offset points",
    )
    ax[0].legend()
    ax[0].set_title("Fig 3.6: reference impedance and tracking of ESπV")
    f2 = _save(fig, out, "fig3_6_espiv_bode")
    overshoot = 100 * (y.max() - 1)
    table = _markdown(["quantity", "value"], [["lowest |Z_V| at [rad/s]", w_min], ["step overshoot [%]", overshoot]])
    return Artifact("reference", "ESπV reference (Fig 3.5, 3.6)", [f1, f2], table)


# --------------------------------------------------------------------------- 3, 4, 5


def fig_loop(out: Path, quick: bool) -> Artifact:
    """Fig 3.9: L of ESπ2 (K_q = 220, K_m = 10 K_q, m = 0.1 M), |S| and |T| with M_S, M_T."""
    c = controller(2)  # X = 10 is exactly K_q = 220, K_m = 10 K_q
    w = np.logspace(0, 3.5, 1200)
    fr = frequency_responses(2, c, jnp.asarray(w))
    ev = evaluate(2, c)
    fig, ax = plt.subplots(3, 1, figsize=(7, 8), sharex=True)
    _bode(ax[:2], w, np.asarray(fr["L"]), "L = K_y G, ESπ2 (K_q=220, K_m=2200, m=0.1M)")
    ax[0].legend(fontsize=8)
    ax[2].semilogx(w, _db(fr["S"]), label=f"S, M_S = {ev.ms_db:.2f} dB at {ev.ms_frequency:.0f} rad/s")
    ax[2].semilogx(w, _db(fr["T"]), label=f"T, M_T = {ev.mt_db:.2f} dB at {ev.mt_frequency:.0f} rad/s")
    ax[2].set_ylabel("magnitude [dB]")
    ax[2].set_xlabel("frequency ω [rad/s]")
    ax[2].grid(alpha=0.3, which="both")
    ax[2].legend(fontsize=8)
    ax[0].set_title("Fig 3.9: loop shape and peaks of S and T (ESπ2)")
    f = _save(fig, out, "fig3_9_loop_shaping")
    table = _markdown(["", "dB", "rad/s"], [["M_S", ev.ms_db, ev.ms_frequency], ["M_T", ev.mt_db, ev.mt_frequency]])
    return Artifact("loop", "Loop shaping of ESπ2 (Fig 3.9)", [f], table)


def _band_plot(ax, w, zv, band=6.0):
    ax.fill_between(w, _db(zv) - band, _db(zv) + band, color="tab:green", alpha=0.15, label="±6 dB band")
    ax.semilogx(w, _db(zv), "k--", lw=1, label="ESπV")
    ax.set_xscale("log")
    ax.set_ylabel("|Z| [dB re 1 N m s/rad]")
    ax.set_xlabel("frequency ω [rad/s]")
    ax.grid(alpha=0.3, which="both")


def fig_band(out: Path, quick: bool) -> Artifact:
    """Fig 3.10: ESπ2 at its start parameters inside the ±6 dB impedance band."""
    c = controller(2)
    fr = frequency_responses(2, c, jnp.asarray(THESIS_GRID))
    fig, ax = plt.subplots(figsize=(7, 4))
    _band_plot(ax, THESIS_GRID, np.asarray(fr["Z_V"]))
    ax.semilogx(THESIS_GRID, _db(fr["Z"]), label=_label(2, START[2]))
    ax.legend(fontsize=8)
    ax.set_title("Fig 3.10: ESπ2 and ESπV in the impedance constraint area")
    f = _save(fig, out, "fig3_10_impedance_band")
    ev = evaluate(2, c)
    table = _markdown(
        ["point", "grid margin [dB]", "exact margin [dB]"],
        [["ESπ2 start", ev.impedance_margin_db, ev.impedance_margin_continuous_db]],
    )
    return Artifact("band", "Impedance band (Fig 3.10)", [f], table)


def _weighted(fr, w, weight=(150.0, 100.0)):
    KN, wc = weight
    return KN / (1j * w + wc) ** 3 * np.asarray(fr["N"])


def fig_noise_disturbance(out: Path, quick: bool) -> Artifact:
    """Fig 3.11, 4.5, 4.6: N (weighted) and D of ESπ2 before and after optimisation."""
    opt = optimised(quick)[2]["named"]
    w = np.logspace(0, 4, 1000)
    rows = []
    fig, ax = plt.subplots(2, 1, figsize=(7, 7), sharex=True)
    for named, style in ((START[2], "--"), (opt, "-")):
        c = controller(2, named)
        fr = frequency_responses(2, c, jnp.asarray(w))
        lab = _label(2, named)
        ax[0].semilogx(w, _db(fr["N"]), style, label=f"N, {lab}")
        ax[0].semilogx(w, _db(_weighted(fr, w)), style, label=f"w_N N, {lab}")
        ax[1].semilogx(w, _db(fr["D"]), style, label=f"D, {lab}")
        ev = evaluate(2, c)
        rows.append([lab, ev.hinf, ev.peak_frequency])
    ax[0].semilogx(w, _db(150.0 / (1j * w + 100.0) ** 3), "k:", label="w_N = 150/(s+100)³")
    ax[0].set_ylabel("|u/n| [dB re 1 N m/rad]")
    ax[1].set_ylabel("|u/τ_ext| [dB]")
    ax[1].set_xlabel("frequency ω [rad/s]")
    for a in ax:
        a.grid(alpha=0.3, which="both")
        a.legend(fontsize=7)
    ax[0].set_title("Fig 3.11 / 4.5 / 4.6: noise and disturbance of ESπ2, start vs optimum")
    f = _save(fig, out, "fig4_5_4_6_noise_disturbance")
    table = _markdown(["ESπ2", "‖[w_N N, D]‖∞", "peak at [rad/s]"], rows)
    return Artifact("noise_disturbance", "Noise and disturbance of ESπ2 (Fig 3.11, 4.5, 4.6)", [f], table)


# --------------------------------------------------------------------------- 6


def fig_comparison(out: Path, quick: bool) -> Artifact:
    """Fig 4.7: ESπ0 and optimised ESπ1–4: step, impedance, noise, disturbance, with a table."""
    opt = optimised(quick)
    w = np.logspace(-1, 4, 900)
    t = np.linspace(0, 1.0, 300 if quick else 1500)
    fig, ax = plt.subplots(2, 2, figsize=(11, 8))
    rows = []
    ref = None
    for v in range(5):
        named = {} if v == 0 else opt[v]["named"]
        c = controller(v, named)
        fr = frequency_responses(v, c, jnp.asarray(w))
        tfs = transfer_functions(v, c)
        lab = _label(v, named)
        y = step_response(tfs["R"], t)
        ax[0, 0].plot(t, y, label=lab)
        ax[0, 1].semilogx(w, _db(fr["Z"]), label=lab)
        ax[1, 0].semilogx(w, _db(fr["N"]), label=lab)
        ax[1, 1].semilogx(w, _db(fr["D"]), label=lab)
        ev = evaluate(v, c)
        n_peak = float(np.max(np.abs(_weighted(fr, w))))
        ref = n_peak if v == 0 else ref
        dev = float(np.max(np.abs(_db(fr["Z"]) - _db(fr["Z_V"]))[(w >= 0.1) & (w <= 1000)]))
        rows.append(
            [Variant(v).label, ev.ms_db, ev.mt_db, 20 * math.log10(ref / n_peak), dev, 100 * (y.max() - 1), ev.hinf]
        )
    ax[0, 1].fill_between(w, _db(fr["Z_V"]) - 6, _db(fr["Z_V"]) + 6, color="tab:green", alpha=0.15, label="±6 dB")
    titles = [
        ("step response", "time [s]", "q / q_d [-]"),
        ("impedance", "ω [rad/s]", "|Z| [dB]"),
        ("noise response", "ω [rad/s]", "|u/n| [dB]"),
        ("disturbance response", "ω [rad/s]", "|u/τ_ext| [dB]"),
    ]
    for a, (ti, xl, yl) in zip(ax.flat, titles, strict=True):
        a.set_title(ti)
        a.set_xlabel(xl)
        a.set_ylabel(yl)
        a.grid(alpha=0.3, which="both")
    ax[0, 1].legend(fontsize=6)
    ax[0, 0].legend(fontsize=6)
    fig.suptitle("Fig 4.7: optimised ESπ1–4 against ESπ0 (K_q = K_V)")
    fig.tight_layout()
    f = _save(fig, out, "fig4_7_comparison")
    table = _markdown(
        [
            "variant",
            "M_S [dB]",
            "M_T [dB]",
            "weighted-noise peak vs ESπ0 [dB]",
            "max deviation from Z_V [dB]",
            "overshoot [%]",
            "‖[w_N N, D]‖∞",
        ],
        rows,
    )
    return Artifact(
        "comparison",
        "Comparison of the optimised models (Fig 4.7)",
        [f],
        table,
        summary="noise improvement of the weighted noise peak over ESπ0 per variant in the table",
    )


# --------------------------------------------------------------------------- 7


def detuned_espi4(plant: Plant = Plant(), ref: Reference = Reference()) -> Controller:
    """Fig 4.1's detuned ESπ4: K_q = K_V, D_q = 0.1·2√(K_q M), K_m = 5 K_q, m = 2.5 M, D_η by (3.26)."""
    Kq = float(ref.Kv)
    return Controller(
        Kq=jnp.asarray(Kq),
        Km=jnp.asarray(5.0 * Kq),
        Dq=jnp.asarray(0.1 * 2.0 * math.sqrt(Kq * float(plant.M))),
        Deta=jnp.asarray(default_deta(plant)),
        m=jnp.asarray(2.5 * float(plant.M)),
    )


#: Fig 4.2's motor-inertia case: B = 5 kg m², D_η = 0.1·2√(K B)
HEAVY_MOTOR = Plant(B=5.0)


def resonance_modes(variant: int, c: Controller, plant: Plant = Plant()) -> list[dict]:
    """Oscillatory closed-loop modes (roots λ of P with Im λ > 0), lowest first.

    Each: natural frequency |λ|, damping ratio -Re λ/|λ|, the forced frequency
    ω_d = Im λ, and the substitution-model responses q, η, q_m to τ_ext there.
    """
    poles = closed_loop_poles(variant, c, plant).poles
    modes = []
    for lam in sorted((p for p in poles if p.imag > 1e-9), key=lambda p: p.imag):
        st = substitution_states(variant, c, [lam.imag], plant)
        modes.append(
            {
                "omega_n": float(abs(lam)),
                "zeta": float(-lam.real / abs(lam)),
                "omega_d": float(lam.imag),
                **{k: complex(v[0]) for k, v in st.items()},
            }
        )
    return modes


def impedance_extrema(variant: int, c: Controller, plant: Plant = Plant(), lo=0.1, hi=1000.0) -> list[dict]:
    """Stationary points of |Z(jω)| in [lo, hi]: dips (resonances) and peaks (anti-resonances)."""
    tf = transfer_functions(variant, c, plant)["Z"]
    st = stationary_points(tf.num, tf.den)
    out = []
    for w, val, curv, ok in zip(*(np.asarray(a) for a in st), strict=True):
        if ok and lo <= w <= hi:
            out.append({"omega": float(w), "Z_db": float(_db(val)), "kind": "peak" if curv < 0 else "dip"})
    return sorted(out, key=lambda e: e["omega"])


def _phase_deg(a: complex, b: complex) -> float:
    """Phase of a relative to b in degrees, in (-180, 180]."""
    d = math.degrees(np.angle(a / b))
    return 180.0 if d <= -180.0 + 1e-9 else d


def fig_resonances(out: Path, quick: bool) -> Artifact:
    """Fig 4.1–4.3: resonances of a detuned ESπ4 with the oscillations of q and q_m; the motor anti-resonance."""
    plant = Plant()
    c = detuned_espi4(plant)
    modes = resonance_modes(4, c, plant)
    ext = impedance_extrema(4, c, plant)
    w = np.logspace(-1, 3, 800 if quick else 4000)
    fr = frequency_responses(4, c, jnp.asarray(w), plant)
    fig, axes = plt.subplots(2, 2, figsize=(11, 8))
    ax = axes[0, 0]
    _band_plot(ax, w, np.asarray(fr["Z_V"]))
    ax.semilogx(w, _db(fr["Z"]), label="ESπ4 (D_q=0.1·2√(K_q M), K_m=5K_q, m=2.5M)")
    for k, md in enumerate(modes):
        ax.axvline(md["omega_d"], color=f"C{k + 1}", ls=":", lw=1.2)
        ax.annotate(f"{md['omega_d']:.1f}", (md["omega_d"], ax.get_ylim()[0]), color=f"C{k + 1}", fontsize=8)
    ax.set_title("(a) impedance, closed-loop modes dotted")
    ax.legend(fontsize=7)
    t_unit = np.linspace(0, 2, 400)  # two periods
    rows = []
    for k, md in enumerate(modes[:3]):
        ax = axes.flat[k + 1]
        wd = md["omega_d"]
        t = t_unit * 2 * np.pi / wd
        scale = max(abs(md["q"]), abs(md["qm"]))
        for key, lab, style in (("q", "q (link M)", "-"), ("qm", "q_m (virtual mass m)", "--")):
            ax.plot(t, np.real(md[key] * np.exp(1j * wd * t)) / scale, style, label=lab)
        ph = _phase_deg(md["qm"], md["q"])
        ax.set_title(f"({'bcd'[k]}) mode at {wd:.2f} rad/s, ζ={md['zeta']:.3f}: q_m − q phase {ph:.0f}°", fontsize=9)
        ax.set_xlabel("time [s]")
        ax.set_ylabel("normalised position [-]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
        rows.append(
            [
                f"mode {k + 1}",
                md["omega_n"],
                md["zeta"],
                wd,
                abs(md["qm"] / md["q"]),
                ph,
                "in phase" if abs(ph) < 90 else "out of phase",
            ]
        )
    fig.suptitle("Fig 4.1: resonances of ESπ4 and oscillations of q and q_m under τ_ext = sin(ω_d t)")
    fig.tight_layout()
    f1 = _save(fig, out, "fig4_1_resonances_espi4")

    # Fig 4.2/4.3: heavy motor with little motor damping, ESπ4 at its Table 3.4 start point
    heavy = HEAVY_MOTOR
    cs = from_thesis(4, thesis_vector(4, {}), heavy)._replace(
        Deta=jnp.asarray(0.1 * 2.0 * math.sqrt(float(heavy.K) * float(heavy.B)))
    )
    cn = from_thesis(4, thesis_vector(4, {}), plant)
    peaks = [e for e in impedance_extrema(4, cs, heavy) if e["kind"] == "peak"]
    w_motor = math.sqrt(float(heavy.K) / float(heavy.B))
    anti = min(peaks, key=lambda e: abs(math.log(e["omega"] / w_motor)))
    fig, ax = plt.subplots(figsize=(7, 4))
    frh = frequency_responses(4, cs, jnp.asarray(w), heavy)
    frn = frequency_responses(4, cn, jnp.asarray(w), plant)
    _band_plot(ax, w, np.asarray(frh["Z_V"]))
    ax.semilogx(w, _db(frn["Z"]), label=f"ESπ4 start, B={plant.B}, D_η=0.3·2√(KB)")
    ax.semilogx(w, _db(frh["Z"]), label=f"ESπ4 start, B={heavy.B}, D_η=0.1·2√(KB)")
    ax.axvline(anti["omega"], color="C1", ls=":")
    ax.annotate(f"motor anti-resonance {anti['omega']:.2f} rad/s", (anti["omega"], anti["Z_db"]), fontsize=8)
    ax.legend(fontsize=7)
    ax.set_title("Fig 4.2: increased impedance at the resonance of the motor inertia B")
    f2 = _save(fig, out, "fig4_2_motor_antiresonance")

    wa = anti["omega"]
    st = substitution_states(4, cs, [wa], heavy)
    eta, q = complex(st["eta"][0]), complex(st["q"][0])
    t = t_unit * 2 * np.pi / wa
    fig, ax = plt.subplots(figsize=(7, 3.5))
    tau = np.sin(wa * t)
    ax.plot(t, tau, label="τ_ext / 1 N m")
    ax.plot(t, np.imag(eta * np.exp(1j * wa * t)) / abs(eta), "--", label=f"η / {abs(eta):.3g} rad (motor B)")
    ax.plot(t, np.imag(q * np.exp(1j * wa * t)) / abs(eta), ":", label="q / same scale (link)")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("normalised [-]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    ph_eta = _phase_deg(eta, 1.0)
    ax.set_title(f"Fig 4.3: τ_ext and motor position at {wa:.2f} rad/s: phase {ph_eta:.1f}°")
    f3 = _save(fig, out, "fig4_3_motor_absorber")

    zv_db = float(_db(np.asarray(freqresp(transfer_functions(4, cs, heavy)["Z_V"], jnp.asarray([wa])))[0]))
    table = _markdown(
        ["ESπ4 detuned", "ω_n [rad/s]", "ζ", "ω_d [rad/s]", "amplitude q_m/q", "phase q_m − q [°]", "M and m"], rows
    )
    table += "\n\n" + _markdown(
        ["stationary point of the impedance [rad/s]", "impedance [dB]", "kind"],
        [[e["omega"], e["Z_db"], e["kind"]] for e in ext],
    )
    table += "\n\n" + _markdown(
        ["motor case (B=5, D_η=0.1·2√(KB))", "value"],
        [
            ["√(K/B) [rad/s]", w_motor],
            ["impedance peak [rad/s]", wa],
            ["Z over Z_V there [dB]", anti["Z_db"] - zv_db],
            ["phase η − τ_ext [°]", ph_eta],
            ["amplitude η/q", abs(eta / q)],
        ],
    )
    summary = (
        "Resonances are the oscillatory roots of the characteristic polynomial P (poles of the admittance 1/Z); "
        "the oscillations are steady-state responses of the substitution model (3.6)-(3.8) to τ_ext = sin(ω_d t)."
    )
    return Artifact(
        "resonances",
        "Resonances of ESπ4 and the motor anti-resonance (Fig 4.1–4.3)",
        [f1, f2, f3],
        table,
        summary,
        data={"modes": modes, "extrema": ext, "motor_peak": wa, "motor_phase": ph_eta, "w_motor": w_motor},
    )


# --------------------------------------------------------------------------- 8, 9


def fig_pole_zero(out: Path, quick: bool) -> Artifact:
    """Fig 4.4: the plant's undamped poles are zeros of S (ESπ2 at its start point)."""
    c = controller(2)
    tfs = transfer_functions(2, c)

    def roots(p):
        r = np.roots(np.trim_zeros(np.asarray(p)[::-1], "f"))
        return r

    pg, zs, ps = roots(tfs["G"].den), roots(tfs["S"].num), roots(tfs["S"].den)
    fig, ax = plt.subplots(figsize=(6, 5))
    ax.plot(ps.real, ps.imag, "x", ms=9, label="poles of S (closed loop)")
    ax.plot(zs.real, zs.imag, "o", mfc="none", ms=9, label="zeros of S")
    ax.plot(pg.real, pg.imag, "+", ms=12, color="k", label="poles of G (plant)")
    ax.axvline(0, color="gray", lw=0.5)
    ax.set_xlabel("real part [1/s]")
    ax.set_ylabel("imaginary part [rad/s]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("Fig 4.4: pole-zero cancellation of the plant's undamped poles (ESπ2)")
    f = _save(fig, out, "fig4_4_pole_zero")
    dist = max(float(np.min(np.abs(zs - p))) for p in pg)
    table = _markdown(["quantity", "value"], [["max distance plant pole ↔ zero of S [rad/s]", dist]])
    return Artifact("pole_zero", "Pole-zero cancellation (Fig 4.4)", [f], table)


def fig_table41(out: Path, quick: bool) -> Artifact:
    """Table 4.1 side by side with the certified optima."""
    opt = optimised(quick)
    rows = []
    for v in (1, 2, 3, 4):
        thesis = evaluate(v, controller(v, TABLE_4_1[v]))
        ours = evaluate(v, controller(v, opt[v]["named"]))
        fmt = lambda d: ", ".join(f"{'m/M' if k == 'm' else k}={x:.5g}" for k, x in d.items())  # noqa: E731
        rows.append(
            [
                Variant(v).label,
                fmt(TABLE_4_1[v]),
                fmt(opt[v]["named"]),
                thesis.hinf,
                ours.hinf,
                thesis.impedance_margin_db,
                ours.impedance_margin_db,
                100 * (ours.hinf / thesis.hinf - 1),
            ]
        )
    table = _markdown(
        [
            "variant",
            "Table 4.1",
            "espijax (certified)",
            "‖·‖∞ thesis",
            "‖·‖∞ ours",
            "margin thesis [dB]",
            "margin ours [dB]",
            "Δ‖·‖∞ [%]",
        ],
        rows,
    )
    return Artifact("table41", "Table 4.1 side by side", [], table)


# --------------------------------------------------------------------------- 10


@jax.jit  # traced variant: ESπ2 and ESπ4 share one compilation
def _landscape_values(variant, theta: jax.Array):
    from ._analysis import impedance_margin_grid, objective

    def one(th):
        c = from_thesis(variant, th)
        return objective(variant, c).value, impedance_margin_grid(variant, c)

    return jax.vmap(one)(theta)


def fig_landscape(out: Path, quick: bool) -> Artifact:
    """Exact-objective heat maps of ESπ2 over (X, m) and ESπ4 over (K_m, m)."""
    opt = optimised(quick)
    n = 14 if quick else 60
    figs = []
    rows = []
    for v, (lo, hi), name in ((2, (1.0, 20.0), "X"), (4, (300.0, 4000.0), "K_m [N m/rad]")):
        p1 = np.geomspace(lo, hi, n)
        m = np.geomspace(0.01, 1.5, n)
        P1, Mm = np.meshgrid(p1, m)
        J, g = _landscape_values(v, jnp.asarray(np.stack([P1.ravel(), Mm.ravel()], axis=1)))
        J, g = np.asarray(J).reshape(P1.shape), np.asarray(g).reshape(P1.shape)
        fig, ax = plt.subplots(figsize=(6.5, 5))
        pc = ax.pcolormesh(P1, Mm, np.log10(J), shading="auto", cmap="viridis")
        fig.colorbar(pc, label="log10 ‖[w_N N, D]‖∞")
        ax.contour(P1, Mm, g, levels=[0.0], colors="w", linewidths=1.5)
        ax.plot([], [], "w-", label="feasible-region boundary (grid margin 0)")
        for o in opt[v]["result"].distinct_optima:
            ax.plot(o.named[list(o.named)[0]], o.named["m"], "r*", ms=12)
        ax.plot([], [], "r*", label="certified local optima")
        s = START[v]
        t41 = TABLE_4_1[v]
        ax.plot(list(s.values())[0], s["m"], "ws", label="thesis start (Table 3.4)")
        ax.plot(list(t41.values())[0], t41["m"], "c^", label="Table 4.1")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())  # minor labels overlap
        ax.set_xlabel(name)
        ax.set_ylabel("m/M [-]")
        ax.legend(fontsize=7, loc="lower left")
        ax.set_title(f"{Variant(v).label}: exact objective landscape")
        figs.append(_save(fig, out, f"landscape_espi{v}"))
        feasible = g <= 0
        rows.append(
            [
                Variant(v).label,
                n * n,
                int(feasible.sum()),
                float(np.min(np.where(feasible, J, np.inf))),
                len(opt[v]["result"].distinct_optima),
            ]
        )
    table = _markdown(["variant", "grid points", "feasible", "best feasible grid value", "distinct optima"], rows)
    return Artifact("landscape", "Optimisation landscapes", figs, table)


# --------------------------------------------------------------------------- 11

SENSITIVITY_PARAMS = ("M", "B", "K", "Kv", "band", "KN", "wc")
#: the default problem in those parameters (Plant, Reference, Weight and band defaults)
SENSITIVITY_BASE = {"M": 1.0, "B": 0.598, "K": 374.0, "Kv": 200.0, "band": 6.0, "KN": 150.0, "wc": 100.0}


def _problem_from(p: dict):
    from ._model import Weight
    from ._surrogate import Problem

    return Problem(
        jnp.asarray(2, dtype=jnp.int64),
        Plant(p["M"], p["B"], p["K"]),
        Reference(p["Kv"], 0.7),
        Weight(p["KN"], p["wc"]),
        p["band"],
    )


def optimum_sensitivity(variant: int, z_opt: np.ndarray, base: dict | None = None) -> dict[str, np.ndarray]:
    """Derivatives of the optimal value and parameters by implicit differentiation.

    At a certified optimum with the peak of the objective at ω → ∞ (smooth there)
    and active grid constraints at fixed frequencies ω_i, the KKT system

        ∇_z log J + Σ λ_i ∇_z r_i(z, p) = 0,   r_i(z, p) = |20 log10|Z/Z_V|(ω_i)| - band = 0

    (one row per active grid constraint; with as many active constraints as
    parameters the optimum is a vertex) is differentiated in p:
    [[H, Aᵀ], [A, 0]] [dz/dp; dλ/dp] = -[∂²L/∂z∂p; ∂r/∂p], A = ∂r/∂z,
    H = ∇²_zz L. Then ``d log J*/dp = ∂ log J/∂p + ∂ log J/∂z · dz/dp``. Returns
    ``dlogJ`` (n_p,), ``dz`` (d, n_p) with d the active dimension, for p in
    `SENSITIVITY_PARAMS` (log-parameter derivatives: elasticities for J).
    """
    from ._model import objective_row
    from ._surrogate import controller_from_z, impedance_db

    base = base or SENSITIVITY_BASE
    dims = [0, 1] if variant in (2, 4) else [0]
    z0 = jnp.asarray(z_opt)
    lp0 = jnp.log(jnp.asarray([base[k] for k in SENSITIVITY_PARAMS]))

    def full_z(y):
        return z0.at[jnp.asarray(dims)].set(y)

    def problem(lp):
        p = dict(zip(SENSITIVITY_PARAMS, jnp.exp(lp), strict=True))
        return _problem_from(p)._replace(variant=jnp.asarray(variant))

    prob0 = problem(lp0)
    r0 = np.asarray(impedance_db(prob0, controller_from_z(prob0, z0, False), jnp.asarray(THESIS_GRID)))
    # active set: every grid point within 1e-6 dB of the band edge (on the thesis grid the
    # ESπ2 optimum is a vertex of two grid constraints, at 40 and 41 rad/s)
    active = np.flatnonzero(np.abs(r0) >= np.max(np.abs(r0)) - 1e-6)[: len(dims)]
    w_act = jnp.asarray(THESIS_GRID[active])
    signs = jnp.asarray(np.sign(r0[active]))

    def log_j(y, lp):  # exact value at infinity (the certified peak location)
        prob = problem(lp)
        c = controller_from_z(prob, full_z(y), False)
        row = objective_row(prob.variant, c, prob.plant, prob.weight)
        lim = jax.vmap(lambda n: poly.limit_at_infinity(n, row.den))(row.num)
        return 0.5 * jnp.log(jnp.sum(lim**2))

    def con(y, lp):  # active constraints r_i(z, p) = |20 log10|Z/Z_V|(ω_i)| - band = 0
        prob = problem(lp)
        c = controller_from_z(prob, full_z(y), False)
        return signs * impedance_db(prob, c, w_act) - prob.band

    @jax.jit
    def kkt_solve(y0, lp0):
        # derivatives in x = (y, log p) at once: one gradient, one Jacobian, one Hessian
        d = y0.shape[0]
        x0 = jnp.concatenate([y0, lp0])
        lj = lambda x: log_j(x[:d], x[d:])  # noqa: E731
        cn = lambda x: con(x[:d], x[d:])  # noqa: E731
        g_full = jax.grad(lj)(x0)
        C_full = jax.jacfwd(cn)(x0)  # (m, d + n_p)
        gJ, A, cp = g_full[:d], C_full[:, :d], C_full[:, d:]
        lam = -jnp.linalg.lstsq(A.T, gJ)[0]  # ∇J + Aᵀλ = 0
        H_full = jax.hessian(lambda x: lj(x) + jnp.dot(lam, cn(x)))(x0)
        H, Lzp = H_full[:d, :d], H_full[:d, d:]
        m = A.shape[0]
        kkt = jnp.block([[H, A.T], [A, jnp.zeros((m, m))]])
        sol = jnp.linalg.solve(kkt, -jnp.concatenate([Lzp, cp], axis=0))
        dz = sol[:d]
        return g_full[d:] + gJ @ dz, dz, lam

    dlogJ, dz, lam = kkt_solve(z0[jnp.asarray(dims)], lp0)
    return {
        "dlogJ": np.asarray(dlogJ),
        "dz": np.asarray(dz),
        "lambda": np.asarray(lam),
        "active_frequencies": np.asarray(w_act),
    }


def reoptimised(variant: int, z_opt: np.ndarray, changes: list[dict]) -> np.ndarray:
    """Exact re-optimisation (`polish` from z_opt) for perturbed problems; returns (len, 2) z and J."""
    from ._optimize import OptimizeConfig, _certify_batch, _polish_batch

    probs = [_problem_from(SENSITIVITY_BASE | ch)._replace(variant=jnp.asarray(variant)) for ch in changes]
    # the test suite's optimize() compiled _polish_batch for (4 problems, 6 points): reuse that shape
    while len(probs) % 4:
        probs.append(probs[0])
    out = []
    cfg = OptimizeConfig()
    for i in range(0, len(probs), 4):
        # numpy leaves: strongly typed, so the avals equal optimize()'s and its compilation is reused
        batch = jax.tree.map(lambda *x: jnp.asarray(np.stack([np.asarray(a) for a in x])), *probs[i : i + 4])
        z = jnp.broadcast_to(jnp.asarray(z_opt), (4, cfg.max_clusters, 2))
        zp = _polish_batch(False, cfg.polish_steps, batch, z)
        cert = _certify_batch(False, batch, zp)
        for j in range(4):
            if not bool(cert.certified[j, 0]):
                raise RuntimeError(f"re-optimisation for {changes[min(i + j, len(changes) - 1)]} not certified")
            out.append((np.asarray(zp[j, 0]), float(cert.hinf[j, 0])))
    return out[: len(changes)]


def fig_sensitivity(out: Path, quick: bool) -> Artifact:
    """Elasticities of the ESπ2 optimum (implicit differentiation), checked by re-optimisation."""
    opt = optimised(quick)[2]["result"].best
    sens = optimum_sensitivity(2, opt.z)
    names = list(SENSITIVITY_PARAMS)
    h = 1e-3
    checked = ["M", "Kv"] if quick else names
    fd = {}
    changes = [{k: SENSITIVITY_BASE[k] * math.exp(sign * h)} for k in checked for sign in (1, -1)]
    results = reoptimised(2, opt.z, changes)  # one batch of 4 problems per two parameters
    for i, k in enumerate(checked):
        (zp, Jp), (zm, Jm) = results[2 * i], results[2 * i + 1]
        fd[k] = ((math.log(Jp) - math.log(Jm)) / (2 * h), (zp - zm) / (2 * h))
    fig, ax = plt.subplots(1, 3, figsize=(12, 4), sharey=True)
    labels = ["‖·‖∞*", "X*", "m*/M"]
    series = [sens["dlogJ"], sens["dz"][0], sens["dz"][1]]
    order = np.argsort(-np.abs(sens["dlogJ"]))
    for a, lab, s in zip(ax, labels, series, strict=True):
        a.barh([names[i] for i in order], s[order], color=["tab:red" if x < 0 else "tab:blue" for x in s[order]])
        a.set_title(f"elasticity of {lab}")
        a.set_xlabel("(∂y/∂p)(p/y) [-]")
        a.grid(alpha=0.3, axis="x")
    fig.suptitle("Sensitivity of the certified ESπ2 optimum (implicit differentiation of the KKT system)")
    f = _save(fig, out, "sensitivity_espi2")
    rows = []
    for i, k in enumerate(names):
        row = [k, sens["dlogJ"][i], sens["dz"][0][i], sens["dz"][1][i]]
        if k in fd:
            row += [fd[k][0], fd[k][1][0], fd[k][1][1]]
        else:
            row += ["—", "—", "—"]
        rows.append(row)
    table = _markdown(["p", "ε(‖·‖∞*)", "ε(X*)", "ε(m*)", "FD ε(‖·‖∞*)", "FD ε(X*)", "FD ε(m*)"], rows)
    data = {
        "implicit": {k: (sens["dlogJ"][i], sens["dz"][0][i], sens["dz"][1][i]) for i, k in enumerate(names)},
        "fd": {k: (fd[k][0], fd[k][1][0], fd[k][1][1]) for k in fd},
    }
    return Artifact(
        "sensitivity",
        "Gradient sensitivity of the ESπ2 optimum",
        [f],
        table,
        data=data,
        summary=f"active grid constraints at {sens['active_frequencies']} rad/s, "
        f"multipliers λ = {np.round(sens['lambda'], 5)}; FD: exact re-optimisation at p·e^(±1e-3)",
    )


STUDIES: dict[str, Callable[[Path, bool], Artifact]] = {
    "plant": fig_plant,
    "reference": fig_reference,
    "loop": fig_loop,
    "band": fig_band,
    "noise_disturbance": fig_noise_disturbance,
    "comparison": fig_comparison,
    "resonances": fig_resonances,
    "pole_zero": fig_pole_zero,
    "table41": fig_table41,
    "landscape": fig_landscape,
    "sensitivity": fig_sensitivity,
}


def write_artifact(a: Artifact, out: Path) -> Path:
    path = out / f"{a.name}.md"
    path.write_text(f"## {a.title}\n\n{a.table}\n\n{a.summary}\n")
    return path


def reproduce(out: Path, quick: bool, names: list[str] | None = None, progress=None) -> Path:
    """Run every study and write ``out/report.md`` with the figures and tables embedded."""
    out.mkdir(parents=True, exist_ok=True)
    parts = [
        "# espijax: reproduction of the thesis's analysis\n",
        f"Mode: {'quick' if quick else 'full'}; figures and tables written by `espijax reproduce`.\n",
    ]
    for name in names or list(STUDIES):
        if progress:
            progress(f"study {name}")
        a = STUDIES[name](out, quick)
        write_artifact(a, out)
        parts.append(f"## {a.title}\n")
        parts += [f"![{p.stem}]({p.name})\n" for p in a.figures]
        parts.append(a.table + "\n")
        if a.summary:
            parts.append(a.summary + "\n")
    report = out / "report.md"
    report.write_text("\n".join(parts))
    return report


def run_script(name: str, argv: list[str] | None = None) -> int:
    """Entry point of ``experiments/<name>.py [--out DIR] [--quick]``."""
    import argparse

    ap = argparse.ArgumentParser(description=STUDIES[name].__doc__.splitlines()[0])
    ap.add_argument("--out", default="out", help="output folder (default ./out)")
    ap.add_argument("--quick", action="store_true", help="small grids and few starts (seconds)")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    a = STUDIES[name](out, args.quick)
    md = write_artifact(a, out)
    print("\n".join(str(p) for p in [*a.figures, md]))
    return 0
