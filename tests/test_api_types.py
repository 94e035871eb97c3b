"""A list, an array, a str or a bool where a float is expected: `InputError` naming the argument,
before any work (issue 33, item 6; `ej.optimize(band=array)` raised a raw TypeError)."""

from __future__ import annotations

import re

import numpy as np
import pytest

import espijax as ej

C2 = ej.from_thesis(2, ej.thesis_vector(2, ej.TABLE_4_1[2]))
BAD = {"array": np.array([6.0, 6.0]), "list": [6.0, 6.0], "str": "6", "bool": True, "complex": 6 + 0j}

# (the name the message must carry, the call with the bad value)
CALLS = {
    "band": lambda b: ej.optimize(variants=[2], band=b),
    "plant.M": lambda b: ej.optimize(variants=[2], plant=ej.Plant(M=b)),
    "ref.Kv": lambda b: ej.optimize(variants=[2], ref=ej.Reference(Kv=b)),
    "weight.KN": lambda b: ej.optimize(variants=[2], weight=ej.Weight(KN=b)),
    "plant.dq": lambda b: ej.optimize(variants=[2], plant=ej.Plant(dq=b)),
    "band ": lambda b: ej.evaluate(2, C2, band=b),
    "controller.Kq": lambda b: ej.evaluate(2, C2._replace(Kq=b)),
    "band  ": lambda b: ej.certify_controller(2, C2, band=b),
    "rate": lambda b: ej.make_testbed(2, C2, rate=b),
    "saturation": lambda b: ej.make_testbed(2, C2, saturation=b),
    "seconds": lambda b: ej.plant_test(seconds=b),
    "torque": lambda b: ej.plant_test(torque=b),
    "seconds ": lambda b: ej.run_experiment(2, C2, seconds=b),
    "psd": lambda b: ej.run_experiment(2, C2, psd=b),
    "theta[0]": lambda b: ej.from_thesis(2, [b, 0.3]),
    "X": lambda b: ej.thesis_vector(2, {"X": b}),
    "Kq": lambda b: ej.free_controller(2, {"Kq": b}),
    "plant.K": lambda b: ej.frequency_responses(2, C2, np.array([1.0]), plant=ej.Plant(K=b)),
}


@pytest.mark.parametrize("bad", BAD, ids=list(BAD))
@pytest.mark.parametrize("name", CALLS, ids=[n.strip() + f"-{i}" for i, n in enumerate(CALLS)])
def test_a_non_number_where_a_float_is_expected_is_refused_by_name(name, bad):
    with pytest.raises(ej.InputError, match="^" + re.escape(name.strip()) + " must be"):
        CALLS[name](BAD[bad])


def test_theta_of_the_wrong_length_is_refused():
    with pytest.raises(ej.InputError, match="theta must be 2 numbers"):
        ej.from_thesis(2, [3.0])


def test_numbers_of_every_kind_still_pass():
    """ints, numpy scalars and 0-d arrays are numbers: the same controller as the float."""
    for x in (3, np.float64(3.0), np.array(3.0), np.int64(3)):
        assert ej.from_thesis(1, [x, 1.0]) == ej.from_thesis(1, [3.0, 1.0])
    ej.check_problem(ej.Plant(M=np.float64(1.0)), band=np.array(6.0))
