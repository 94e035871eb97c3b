"""The gap study (issue 32): its steps' differences add up, and its sampled prediction with the delay is
the loop closed by hand (plant and controller apart, the delay as z^-1)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_testbed_limits import loop_by_hand

import espijax as ej
from espijax.testbed import make_testbed


def test_each_steps_difference_adds_up(quick_report):
    data = quick_report[1]["gap"].data
    assert set(data["chains"]) == {"torque sensor", "observer"}
    for name, rows in data["chains"].items():
        assert rows[0]["step"].startswith("SISO") and rows[0]["predicted_step_db"] is None
        steps = [r["predicted_step_db"] for r in rows[1:]]
        assert sum(steps) == pytest.approx(rows[-1]["predicted_db"] - rows[0]["predicted_db"], abs=1e-12), name
        for before, r in zip(rows, rows[1:], strict=False):
            assert r["predicted_step_db"] == pytest.approx(r["predicted_db"] - before["predicted_db"], abs=1e-12)
        measured = [r for r in rows if r["measured_db"] is not None]
        if measured:  # the quick run measures the torque-sensor chain
            total = sum(r["measured_step_db"] for r in measured[1:])
            assert total == pytest.approx(measured[-1]["measured_db"] - measured[0]["measured_db"], abs=1e-12)
            assert all(r["figures"][v]["saturated_samples"] == 0 for r in measured for v in ("ESπ0", "ESπ2"))
    assert data["chains"]["torque sensor"][-1]["measured_db"] is not None


def test_the_delayed_prediction_is_the_loop_closed_by_hand(quick_report):
    row = next(r for r in quick_report[1]["gap"].data["chains"]["torque sensor"] if r["step"].startswith("comput"))
    w = np.logspace(-1, math.log10(0.999 * math.pi * 3000.0), 500)  # the quick run's grid
    wn = ej.Weight().KN / (1j * w + ej.Weight().wc) ** 3
    peaks = {}
    for v, named in ((0, {}), (2, ej.TABLE_4_1[2])):
        tb = make_testbed(v, ej.from_thesis(v, ej.thesis_vector(v, named)), delay=1)
        peaks[v] = np.max(np.abs(wn * loop_by_hand(tb, w, 1)[:, 0]))
    assert row["predicted_db"] == pytest.approx(20 * math.log10(peaks[0] / peaks[2]), abs=1e-8)
