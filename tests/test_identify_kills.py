"""Identification checks that kill the mutation audit's identification mutants (experiments/mutation_audit.py):
the ±σ box of a plant file (`sigma-box-clip`) and the per-output coherence floor of the fit's weights
(`coherence-floor`), each against a reference computed here, not by the code under test."""

from __future__ import annotations

import numpy as np
import pytest

import espijax as ej
from espijax.identification import FRFData, identify

TRUTH = {"M": 1.0, "B": 0.598, "K": 374.0, "dK": 0.8, "dtheta": 0.3, "dq": 0.05}
OMEGA = np.logspace(0, 2.5, 60)  # 1 … 316 rad/s, the resonances in the middle


def responses_by_hand(p: dict, omega: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """q/u = k/d_G and θ/u = (M s² + dq s + k)/d_G with k = K + dK s, d_G = (M s² + dq s + k)(B s² + dθ s + k) − k²
    (the joint's equations of motion, thesis §3.1), in numpy: the reference the fit's data is made from."""
    s = 1j * omega
    k = p["K"] + p["dK"] * s
    link = p["M"] * s**2 + p["dq"] * s + k
    d = link * (p["B"] * s**2 + p["dtheta"] * s + k) - k**2
    return k / d, link / d


@pytest.mark.parametrize("sigma", [1.0, 2.0, 3.5])
def test_the_sigma_box_spans_the_plant_plus_and_minus_sigma_standard_errors(sigma):
    """The box's corners are p ± σ·se on both sides (a damper's lower corner clipped at 0), by hand."""
    plant = ej.Plant(M=1.0, B=0.598, K=374.0, dK=0.8, dtheta=0.3, dq=0.05)
    se = {"M": 0.01, "K": 2.5, "dK": 0.04, "dq": 0.03}
    box = ej.sigma_box(plant, se, sigma)
    assert set(box) == set(se)
    assert box["M"] == pytest.approx([1.0 - 0.01 * sigma, 1.0 + 0.01 * sigma], rel=1e-15)
    assert box["K"] == pytest.approx([374.0 - 2.5 * sigma, 374.0 + 2.5 * sigma], rel=1e-15)
    assert box["dK"] == pytest.approx([0.8 - 0.04 * sigma, 0.8 + 0.04 * sigma], rel=1e-15)
    # dq = 0.05 - 0.03σ is negative for σ > 5/3: clipped at 0, the upper corner untouched
    assert box["dq"] == pytest.approx([max(0.05 - 0.03 * sigma, 0.0), 0.05 + 0.03 * sigma], rel=1e-15, abs=1e-18)
    # symmetric about the plant where nothing is clipped
    for k in ("M", "K", "dK"):
        lo, hi = box[k]
        assert hi - getattr(plant, k) == pytest.approx(getattr(plant, k) - lo, rel=1e-12), k


def test_an_outputs_bins_below_the_coherence_floor_carry_no_weight_where_the_other_output_keeps_them():
    """θ's data is wrong (×3 in magnitude, +1 rad) at every third bin, where θ's coherence is 0.5, below
    `MIN_COHERENCE`, while q's coherence keeps those bins. Weighted γ²/(1 - γ²) = 1 they would pull the
    fit away from the truth (the good bins' weight is 99); with no weight the rest of the data is exact,
    so every parameter comes back to 1e-6 of the plant the data was made from (by hand, above)."""
    q, th = responses_by_hand(TRUTH, OMEGA)
    bad = np.arange(OMEGA.size) % 3 == 0
    th = np.where(bad, 3.0 * th * np.exp(1j), th)
    coherence = {"q": np.full(OMEGA.size, 0.99), "theta": np.where(bad, 0.5, 0.99)}
    r = identify(FRFData(OMEGA, {"q": q, "theta": th}, coherence, "synthetic, θ wrong at its low coherence"))
    for k, v in TRUTH.items():
        assert r.params[k] == pytest.approx(v, rel=1e-6), k
