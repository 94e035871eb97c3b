"""The figures' content, not their file sizes: the landscapes' feasible region against the exact band
test, the phases on the physical branch, the data on the model's branch, the quick-mode stamp, the
formats, the resolution read from the PNG header, and the testbed's figure. Cheap: the session's quick
studies (`quick_report`, no figure files: the plotted arrays are in each `Artifact.data`) and a few
small matplotlib figures drawn here."""

from __future__ import annotations

import math
import struct
from types import SimpleNamespace

import numpy as np
import pytest
from conftest import KV, PLANT, thesis_physical

import espijax as ej
from espijax._plot import anchored_phase_deg, new_figure, rational_phase_deg, save
from espijax.studies._common import QUICK_STAMP
from espijax.studies._common import save as study_save
from espijax.studies._landscape import M_RANGE, WINDOWS, draw_landscape


def png_dpi(path) -> float:
    """The horizontal resolution of a PNG from its pHYs chunk (pixels per metre) [dpi]; 0 without one."""
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", path
    at = 8
    while at < len(data):
        (length,), kind = struct.unpack(">I", data[at : at + 4]), data[at + 4 : at + 8]
        if kind == b"pHYs":
            x, _, unit = struct.unpack(">IIB", data[at + 8 : at + 17])
            assert unit == 1  # metres
            return x * 0.0254
        at += 12 + length
    return 0.0


def exactly_feasible(variant: int, p: float, m: float) -> bool:
    """Stable and inside ±6 dB on the thesis grid, proven in rational arithmetic (the proof stage, fed
    the physical controller of Section 3.6.2 written out by hand in conftest)."""
    phys = thesis_physical(variant, X=p, m_ratio=m) if variant in (1, 2) else thesis_physical(variant, Km=p, m_ratio=m)
    problem = ej.ExactProblem.of((PLANT["M"], PLANT["B"], PLANT["K"]), (KV, 0.7), (150.0, 100.0), 6.0)
    loop = ej.exact_siso_loop(
        variant, ej.exact_controller(variant, phys), problem.plants[0], problem.ref, problem.weight
    )
    return ej.prove_stability(loop.characteristic).stable and ej.prove_grid_band(*loop.band, 6.0).inside is True


@pytest.mark.parametrize("variant", [2, 4])
def test_the_landscape_s_feasible_region_is_the_exact_band_test_s(quick_report, variant):
    """At sample points on both sides of the drawn boundary (the nearest feasible and infeasible grid
    points to it, and the certified optimum) and at spread grid points, the landscape's feasibility is
    the exact proof's."""
    d = quick_report[1]["landscape"].data[variant]
    n = d["grid"] ** 2
    g, feasible = d["g"][:n], d["feasible"][:n]
    near_in = np.flatnonzero(feasible)[np.argsort(-g[feasible])[:2]]  # feasible, closest to the boundary
    near_out = np.flatnonzero(~feasible)[np.argsort(g[~feasible])[:2]]
    spread = np.arange(n // 6, n, n // 3)
    picks = [*near_in, *near_out, *spread, len(d["g"]) - 1]  # the last sample is the optimum itself
    assert feasible[near_in].all() and not feasible[near_out].any() and d["feasible"][-1]
    for i in picks:
        p, m = d["points"][i]
        assert bool(d["feasible"][i]) == exactly_feasible(variant, p, m), (variant, p, m, d["g"][i])


@pytest.mark.parametrize("variant", [2, 4])
def test_the_landscape_s_outline_is_closed_and_holds_every_certified_optimum(quick_report, variant):
    """The drawn outline is closed, contains exactly the feasible samples (those clear of it), and each
    certified optimum lies inside it or on it: within 1e-4 decades, a thousandth of a grid cell (the
    quick ESπ4 optimum was two cells outside the 14 x 14 grid's contour)."""
    d = quick_report[1]["landscape"].data[variant]
    fig, ax = new_figure()
    outline, _ = draw_landscape(ax, variant, d)
    codes = outline.codes
    assert codes is not None and codes[-1] == outline.CLOSEPOLY
    assert np.count_nonzero(codes == outline.MOVETO) == np.count_nonzero(codes == outline.CLOSEPOLY)
    logs = np.log10(d["points"])
    (lo, hi), (mlo, mhi) = np.log10(WINDOWS[variant][2]), np.log10(M_RANGE)
    interior = (
        (logs[:, 0] > lo + 1e-9) & (logs[:, 0] < hi - 1e-9) & (logs[:, 1] > mlo + 1e-9) & (logs[:, 1] < mhi - 1e-9)
    )
    clear = (np.abs(d["g"]) > 1e-3) & interior  # off the outline: neither at the zero level nor on the window's edge
    inside = outline.contains_points(logs[clear])
    np.testing.assert_array_equal(inside, d["feasible"][clear])
    vertices = outline.vertices
    for p, m in d["optima"]:
        at = np.log10([p, m])
        gap = np.min(np.hypot(*(vertices - at).T))
        assert outline.contains_point(at) or gap < 1e-4, (variant, p, m, gap)


def test_the_plant_s_phase_is_on_the_physical_branch(quick_report):
    """Figs 3.1 and 3.3: −180° from the double integrator at low frequency, damped and undamped on
    that branch; the undamped plant at −90° per order of relative degree above its resonance (G: 4 →
    −360°, G_d: 2 → −180°), its steps 180° and no more; each equal modulo 360° to the angle of the
    thesis's G and G_d, written out here (the damped ones with the spring damper of ζ = 0.01)."""
    d = quick_report[1]["plant"].data
    w, phase = d["omega"], d["phase"]
    M, B, K = PLANT["M"], PLANT["B"], PLANT["K"]
    s = 1j * w
    exact = {}
    for suffix, dk in (("", 0.0), (" damped", 2 * 0.01 * math.sqrt(K * B * M / (B + M)))):
        den = s**2 * (B * M * s**2 + dk * (B + M) * s + (B + M) * K)
        exact |= {"G" + suffix: (K + dk * s) / den, "Gd" + suffix: (B * s**2 + dk * s + K) / den}
    for name, h in exact.items():
        ph = phase[name]
        assert abs(ph[0] + 180.0) < 1.0, (name, ph[0])
        assert np.max(np.abs(np.diff(ph))) <= 180.0 + 1e-9, name
        wrapped = (ph - np.degrees(np.angle(h)) + 180.0) % 360.0 - 180.0
        assert np.max(np.abs(wrapped)) < 1e-6, name
    assert abs(phase["G"][-1] + 360.0) < 1e-6 and abs(phase["Gd"][-1] + 180.0) < 1e-6
    # the old unwrap drew the undamped G's step at its resonance as a jump up to 0°
    assert phase["G"].max() < -179.0


def test_the_reference_and_loop_phases_are_continuous_on_their_branch(quick_report):
    """Fig 3.6: Z_V = M s + D_V + K_V/s from −90° to +90°, R_V from 0° to −180°; Fig 3.9's L agrees
    with its frequency response modulo 360°."""
    d = quick_report[1]["reference"].data
    zv, rv = d["phase"]["Z_V"], d["phase"]["R_V"]
    assert abs(zv[0] + 90) < 10 and abs(zv[-1] - 90) < 2 and abs(rv[0]) < 10 and abs(rv[-1] + 180) < 2
    assert max(np.max(np.abs(np.diff(zv))), np.max(np.abs(np.diff(rv)))) < 5.0  # damped: no step at all
    loop = quick_report[1]["loop"].data
    h = ej.freqresp(ej.transfer_functions(2, ej.controller(2))["L"], loop["omega"])
    wrapped = (loop["phase"]["L"] - np.degrees(np.angle(h)) + 180.0) % 360.0 - 180.0
    assert np.max(np.abs(wrapped)) < 1e-6


def test_rational_phase_handles_right_half_plane_roots_and_integrators():
    """(1 − s)/((1 + s) s): −90° at 0+, then the all-pass's −180°, continuous, equal to the angle."""
    w = np.logspace(-3, 3, 400)
    ph = rational_phase_deg([-1.0, 1.0], [1.0, 1.0, 0.0], w)
    h = (1 - 1j * w) / ((1 + 1j * w) * 1j * w)
    assert abs(ph[0] + 90) < 1 and abs(ph[-1] + 270) < 1 and np.max(np.abs(np.diff(ph))) < 5
    np.testing.assert_allclose((ph - np.degrees(np.angle(h)) + 180) % 360 - 180, 0, atol=1e-9)


def test_measured_phase_is_put_on_the_model_s_branch():
    """Noisy samples of a model far below −180° come out beside it, not wrapped 360° away."""
    model = np.linspace(-100.0, -500.0, 50)
    noise = np.random.default_rng(1).normal(0, 20, 50)
    h = 3.0 * np.exp(1j * np.radians(model + noise))
    np.testing.assert_allclose(anchored_phase_deg(h, model), model + noise, atol=1e-9)


def test_a_quick_study_stamps_its_figures_and_writes_each_format_at_150_dpi(tmp_path):
    """The studies' `save`: the quick stamp on the figure (none in a full run); PNG at ≥ 150 dpi read
    from its header, SVG and PDF by their signatures."""
    for quick, fmt in ((True, "png"), (False, "svg"), (True, "pdf")):
        fig, ax = new_figure(figsize=(2, 1.5))
        ax.plot([0, 1], [0, 1])
        (path,) = study_save(ej.StudyContext(quick=quick, format=fmt), fig, tmp_path, f"f{fmt}")
        texts = [t.get_text() for t in fig.texts]
        assert (QUICK_STAMP in texts) == quick and path.suffix == f".{fmt}"
        head = path.read_bytes()[:200]
        if fmt == "png":
            assert png_dpi(path) >= 150 - 0.5
        else:
            assert head.startswith(b"%PDF") if fmt == "pdf" else b"<svg" in path.read_bytes()[:2000]
    with pytest.raises(ej.InputError, match="format"):
        save(new_figure()[0], tmp_path, "x", "jpg")


def test_the_testbed_figure_draws_h1_over_the_models_with_its_phase_and_incoherent_bins():
    """`frf_figure` on a synthetic experiment: magnitude, phase and coherence axes; the H1 markers
    above the model lines; the bins with γ² < 0.9 (and only those) drawn as the incoherent series;
    the H1 phase on the model's branch."""
    from espijax.cli._render import frf_figure

    w = np.linspace(0, 100, 51)
    model = 1.0 / (1j * w + 1) ** 8  # −506° to −715° over the bins: −146° to −355° unwrapped from the first
    coh = np.where(np.arange(51) % 7 == 0, 0.5, 0.99)
    est = SimpleNamespace(omega=w, h1=model * 1.01, coherence=coh, segments=4)
    exp = SimpleNamespace(signal="noise", estimate=est, miso=model, siso=model, sampled=model)
    fig = frf_figure(exp, 0.9)
    mag, phase, gamma = fig.axes[:3]
    assert "phase" in phase.get_ylabel() and "γ²" in gamma.get_ylabel()
    for ax in (mag, phase):
        lines = {ln.get_label(): ln for ln in ax.get_lines()}
        good, bad = lines["H1 estimate, γ² ≥ 0.9"], lines["H1 estimate, γ² < 0.9"]
        assert good.get_zorder() > lines["MISO, continuous"].get_zorder() and good.get_linestyle() == "None"
        np.testing.assert_array_equal(bad.get_xdata(), w[1:][coh[1:] < 0.9])
    ph = {ln.get_label(): np.asarray(ln.get_ydata()) for ln in phase.get_lines()}
    ok = coh[1:] >= 0.9
    np.testing.assert_allclose(ph["H1 estimate, γ² ≥ 0.9"], ph["MISO, continuous"][ok], atol=1e-9)
    assert np.min(ph["H1 estimate, γ² ≥ 0.9"]) < -300  # on the model's branch, not wrapped to ±180°


@pytest.mark.parametrize("verb", [["reproduce"], ["testbed", "--variant", "2"], ["identify", "data.csv"]])
def test_an_unknown_figure_format_is_refused_before_any_work(capsys, tmp_path, verb):
    from espijax.cli import main

    code = main([*verb, "--out", str(tmp_path / "o"), "--figure-format", "jpg"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and err.startswith("espijax: error: argument --figure-format:"), err
    assert not (tmp_path / "o").exists()
