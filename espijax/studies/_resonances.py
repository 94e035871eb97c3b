"""Fig 4.1–4.3: resonances of a detuned ESπ4, the oscillations of q and q_m, the motor anti-resonance."""

from __future__ import annotations

import math
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from .._plot import band_plot, db, new_figure
from ..model import (
    Controller,
    Plant,
    Reference,
    default_deta,
    from_thesis,
    thesis_vector,
    transfer_functions,
)
from ..response import (
    freqresp,
    frequency_responses,
    impedance_extrema,
    resonance_modes,
    substitution_states,
)
from ._common import Artifact, StudyContext, markdown, save


def detuned_espi4(plant: Plant = Plant(), ref: Reference = Reference()) -> Controller:
    """Fig 4.1's detuned ESπ4: K_q = K_V, D_q = 0.1·2√(K_q M), K_m = 5 K_q, m = 2.5 M, D_η by (3.26).

    Parameters
    ----------
    plant : Plant
        The plant (its M, B, K; default the thesis's).
    ref : Reference
        The ESπV reference (its K_V; default Kv = 200).

    Returns
    -------
    Controller
        The detuned controller's physical parameters.

    Raises
    ------
    Nothing.
    """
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


def _phase_deg(a: complex, b: complex) -> float:
    """Phase of a relative to b in degrees, in (-180, 180]."""
    d = math.degrees(np.angle(a / b))
    return 180.0 if d <= -180.0 + 1e-9 else d


_T_UNIT = np.linspace(0, 2, 400)  # two periods


def _fig_modes(
    ctx: StudyContext, out: Path, c, plant: Plant, modes: list[dict], w: np.ndarray
) -> tuple[list[Path], list[list]]:
    """Fig 4.1: the impedance with the closed-loop modes, and q, q_m of the three lowest modes; their table rows."""
    fr = frequency_responses(4, c, jnp.asarray(w), plant)
    fig, axes = new_figure(2, 2, figsize=(11, 8))
    ax = axes[0, 0]
    band_plot(ax, w, np.asarray(fr["Z_V"]))
    ax.semilogx(w, db(fr["Z"]), label="ESπ4 (D_q=0.1·2√(K_q M), K_m=5K_q, m=2.5M)")
    for k, md in enumerate(modes):
        ax.axvline(md["omega_d"], color=f"C{k + 1}", ls=":", lw=1.2)
        ax.annotate(f"{md['omega_d']:.1f}", (md["omega_d"], ax.get_ylim()[0]), color=f"C{k + 1}", fontsize=8)
    ax.set_title("(a) impedance, closed-loop modes dotted")
    handles, labels = ax.get_legend_handles_labels()
    rows = []
    for k, md in enumerate(modes[:3]):
        ax = axes.flat[k + 1]
        wd = md["omega_d"]
        t = _T_UNIT * 2 * np.pi / wd
        scale = max(abs(md["q"]), abs(md["qm"]))
        for key, lab, style in (("q", "q (link M)", "-"), ("qm", "q_m (virtual mass m)", "--")):
            ax.plot(t, np.real(md[key] * np.exp(1j * wd * t)) / scale, style, label=lab)
        ph = _phase_deg(md["qm"], md["q"])
        ax.set_title(f"({'bcd'[k]}) mode at {wd:.2f} rad/s, ζ={md['zeta']:.3f}: q_m − q phase {ph:.0f}°", fontsize=9)
        ax.set_xlabel("time [s]")
        ax.set_ylabel("normalised position [-]")
        ax.grid(alpha=0.3)
        phase = "in phase" if abs(ph) < 90 else "out of phase"
        rows.append([f"mode {k + 1}", md["omega_n"], md["zeta"], wd, abs(md["qm"] / md["q"]), ph, phase])
    more, names = axes[0, 1].get_legend_handles_labels()
    # one legend below the panels: every panel's curves fill its height
    fig.legend(handles + more, labels + names, loc="lower center", ncol=3, fontsize=8, frameon=False)
    fig.suptitle("Fig 4.1: resonances of ESπ4 and oscillations of q and q_m under τ_ext = sin(ω_d t)")
    fig.tight_layout(rect=(0, 0.06, 1, 1))
    return save(ctx, fig, out, "fig4_1_resonances_espi4"), rows


def _motor_case(ctx: StudyContext, out: Path, plant: Plant, w: np.ndarray) -> tuple[list[Path], dict]:
    """Fig 4.2/4.3: a heavy motor with little motor damping, ESπ4 at its Table 3.4 start point."""
    heavy = HEAVY_MOTOR
    cs = from_thesis(4, thesis_vector(4, {}), heavy)._replace(
        Deta=jnp.asarray(0.1 * 2.0 * math.sqrt(float(heavy.K) * float(heavy.B)))
    )
    cn = from_thesis(4, thesis_vector(4, {}), plant)
    peaks = [e for e in impedance_extrema(4, cs, heavy) if e["kind"] == "peak"]
    w_motor = math.sqrt(float(heavy.K) / float(heavy.B))
    anti = min(peaks, key=lambda e: abs(math.log(e["omega"] / w_motor)))
    fig, ax = new_figure(figsize=(7, 4))
    frh = frequency_responses(4, cs, jnp.asarray(w), heavy)
    frn = frequency_responses(4, cn, jnp.asarray(w), plant)
    band_plot(ax, w, np.asarray(frh["Z_V"]))
    ax.semilogx(w, db(frn["Z"]), label=f"ESπ4 start, B={plant.B}, D_η=0.3·2√(KB)")
    ax.semilogx(w, db(frh["Z"]), label=f"ESπ4 start, B={heavy.B}, D_η=0.1·2√(KB)")
    ax.axvline(anti["omega"], color="C1", ls=":")
    ax.annotate(f"motor anti-resonance {anti['omega']:.2f} rad/s", (anti["omega"], anti["Z_db"]), fontsize=8)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(0.0, -0.16), ncol=2, frameon=False)  # below: clear of data
    ax.set_title("Fig 4.2: increased impedance at the resonance of the motor inertia B")
    f2 = save(ctx, fig, out, "fig4_2_motor_antiresonance")

    wa = anti["omega"]
    st = substitution_states(4, cs, [wa], heavy)
    eta, q = complex(st["eta"][0]), complex(st["q"][0])
    t = _T_UNIT * 2 * np.pi / wa
    fig, ax = new_figure(figsize=(7, 3.5))
    ax.plot(t, np.sin(wa * t), label="τ_ext / 1 N m")
    ax.plot(t, np.imag(eta * np.exp(1j * wa * t)) / abs(eta), "--", label=f"η / {abs(eta):.3g} rad (motor B)")
    ax.plot(t, np.imag(q * np.exp(1j * wa * t)) / abs(eta), ":", label="q / same scale (link)")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("normalised [-]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)  # beside: clear of data
    ph_eta = _phase_deg(eta, 1.0)
    ax.set_title(f"Fig 4.3: τ_ext and motor position at {wa:.2f} rad/s: phase {ph_eta:.1f}°")
    f3 = save(ctx, fig, out, "fig4_3_motor_absorber")
    zv_db = float(db(np.asarray(freqresp(transfer_functions(4, cs, heavy)["Z_V"], jnp.asarray([wa])))[0]))
    figures = {
        "w_motor": w_motor,
        "peak": wa,
        "excess_db": anti["Z_db"] - zv_db,
        "phase": ph_eta,
        "ratio": abs(eta / q),
    }
    return f2 + f3, figures


def fig_resonances(ctx: StudyContext, out: Path) -> Artifact:
    """Fig 4.1–4.3: resonances of a detuned ESπ4 with the oscillations of q and q_m; the motor anti-resonance."""
    plant = Plant()
    c = detuned_espi4(plant)
    modes = resonance_modes(4, c, plant)
    ext = impedance_extrema(4, c, plant)
    w = np.logspace(-1, 3, 800 if ctx.quick else 4000)
    f1, rows = _fig_modes(ctx, out, c, plant, modes, w)
    f23, motor = _motor_case(ctx, out, plant, w)
    table = markdown(
        ["ESπ4 detuned", "ω_n [rad/s]", "ζ", "ω_d [rad/s]", "amplitude q_m/q", "phase q_m − q [°]", "M and m"], rows
    )
    table += "\n\n" + markdown(
        ["stationary point of the impedance [rad/s]", "impedance [dB]", "kind"],
        [[e["omega"], e["Z_db"], e["kind"]] for e in ext],
    )
    table += "\n\n" + markdown(
        ["motor case (B=5, D_η=0.1·2√(KB))", "value"],
        [
            ["√(K/B) [rad/s]", motor["w_motor"]],
            ["impedance peak [rad/s]", motor["peak"]],
            ["Z over Z_V there [dB]", motor["excess_db"]],
            ["phase η − τ_ext [°]", motor["phase"]],
            ["amplitude η/q", motor["ratio"]],
        ],
    )
    summary = (
        "Resonances are the oscillatory roots of the characteristic polynomial P (poles of the admittance 1/Z); "
        "the oscillations are steady-state responses of the substitution model (3.6)-(3.8) to τ_ext = sin(ω_d t)."
    )
    data = {"modes": modes, "extrema": ext, "motor_peak": motor["peak"], "motor_phase": motor["phase"]}
    captions = {
        "fig4_1_resonances_espi4": "A detuned ESπ4 (D_q = 0.1·2√(K_q M), K_m = 5 K_q, m = 2.5 M; thesis Fig 4.1): "
        "(a) its impedance in the ±6 dB band around Z_V, the closed-loop modes' damped frequencies dotted; (b)–(d) the "
        "link q and the virtual mass q_m over two periods of τ_ext = sin(ω_d t) at the three lowest modes.",
        "fig4_2_motor_antiresonance": "ESπ4 at its Table 3.4 start on the nominal plant and on a heavy motor "
        f"(B = {HEAVY_MOTOR.B:g} kg m², D_η = 0.1·2√(K B); thesis Fig 4.2): the impedance rises above the band at the "
        "motor inertia's resonance.",
        "fig4_3_motor_absorber": "At that impedance peak the motor (η) moves against τ_ext while the link (q, same "
        "scale) nearly stands still: the motor inertia acts as a vibration absorber (thesis Fig 4.3).",
    }
    table_captions = [
        "The detuned ESπ4's closed-loop modes: natural and damped frequency, damping, and the amplitude and phase "
        "of the virtual mass q_m relative to the link q.",
        "The stationary points of the detuned ESπ4's impedance |Z(jω)| (exact roots of d|Z|²/dω).",
        "The heavy-motor case of Figs 4.2 and 4.3.",
    ]
    return Artifact(
        "resonances",
        "Resonances of ESπ4 and the motor anti-resonance (Fig 4.1–4.3)",
        f1 + f23,
        table,
        summary,
        data=data | {"w_motor": motor["w_motor"]},
        captions=captions,
        table_captions=table_captions,
    )
