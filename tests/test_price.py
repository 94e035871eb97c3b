"""The price of robustness as defined (issue 33, item 4).

It printed robust worst case / nominal optimum - 1: the spread of the plant set even where the robust
controller is the nominal one ("+4.569 %" for a controller that did not change). Now: the design
plant's objective at the robust optimum against the nominal optimum, and beside it the worst case
over the set at both. References: `ej.objective` of each controller on each plant, independently.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import espijax as ej
from espijax.cli._render import price_lines

PLANTS = ej.Plant(M=np.array([1.0, 1.0]), B=np.array([0.598, 0.598]), K=np.array([350.0, 400.0]))


def _optimum(variant: int, named: dict) -> ej.Optimum:
    c = ej.from_thesis(variant, ej.thesis_vector(variant, named))
    pk = ej.objective(variant, c)
    return ej.Optimum(
        np.zeros(2), c, named, ej.physical_dict(variant, c), float(pk.value), float(pk.frequency), -1.0, True
    )


def _price(robust, nominal):
    table = ej.price_of_robustness(2, robust, nominal, PLANTS, ej.Reference(), ej.Weight(), 6.0)
    return ej.robustness_price(2, robust, nominal, ej.Plant(), table, ej.Reference(), ej.Weight(), 6.0)


def test_the_same_controller_costs_nothing():
    nominal = _optimum(2, ej.TABLE_4_1[2])
    price = _price(nominal, nominal)
    assert price["design_plant"]["relative"] == 0.0 and price["worst_case"]["relative"] == 0.0
    # the old figure: the set's worst case against the design plant's optimum, the set's spread
    worst = max(float(ej.objective(2, nominal.controller, ej.Plant(K=k)).value) for k in (350.0, 400.0))
    assert worst / nominal.hinf - 1 > 1e-3
    assert "+0.000 % in ‖·‖∞ on the design plant" in price_lines(price)[0]


def test_a_changed_controller_is_priced_on_the_design_plant_and_over_the_set():
    nominal = _optimum(2, ej.TABLE_4_1[2])
    robust = _optimum(2, {"X": ej.TABLE_4_1[2]["X"] * 1.1, "m": ej.TABLE_4_1[2]["m"]})
    price = _price(robust, nominal)
    j_rob = float(ej.objective(2, robust.controller).value)
    assert price["design_plant"]["relative"] == pytest.approx(j_rob / nominal.hinf - 1, rel=1e-9)
    worst = {
        key: max(float(ej.objective(2, o.controller, ej.Plant(K=k)).value) for k in (350.0, 400.0))
        for key, o in (("robust", robust), ("nominal", nominal))
    }
    assert price["worst_case"]["robust"] == pytest.approx(worst["robust"], rel=1e-9)
    assert price["worst_case"]["nominal"] == pytest.approx(worst["nominal"], rel=1e-9)
    assert math.isclose(price["worst_case"]["relative"], worst["robust"] / worst["nominal"] - 1, rel_tol=1e-6)
    text = "\n".join(price_lines(price))
    assert "on the design plant" in text and "worst case over the set" in text
