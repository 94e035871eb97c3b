"""The one JSON number policy (espijax._json): what every verb writes."""

from __future__ import annotations

import json
import math

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

import espijax as ej


def strict_loads(text: str):
    """json.loads that refuses the non-standard NaN/Infinity tokens Python's json would accept."""

    def refuse(token):
        raise AssertionError(f"non-standard JSON token {token}")

    return json.loads(text, parse_constant=refuse)


def test_the_policy_on_special_values():
    payload = {"a": math.inf, "b": -math.inf, "c": math.nan, "d": None, "e": 1.5, "f": np.float64(-0.25)}
    assert strict_loads(ej.dumps(payload)) == {"a": "inf", "b": "-inf", "c": None, "d": None, "e": 1.5, "f": -0.25}


def test_numpy_scalars_arrays_and_nesting():
    payload = {"arr": np.array([1.0, np.inf, np.nan]), "t": (np.int64(3), np.bool_(True)), "n": [[np.float32(0.5)]]}
    assert strict_loads(ej.dumps(payload)) == {"arr": [1.0, "inf", None], "t": [3, True], "n": [[0.5]]}


@given(st.floats(allow_nan=False, allow_infinity=False))
def test_finite_floats_round_trip_exactly(x):
    assert strict_loads(ej.dumps({"x": x}))["x"] == x


@given(st.lists(st.floats(), max_size=8))
def test_no_float_ever_gives_invalid_json(xs):
    back = strict_loads(ej.dumps(xs))
    for x, y in zip(xs, back, strict=True):
        if math.isnan(x):
            assert y is None
        elif math.isinf(x):
            assert y == ("inf" if x > 0 else "-inf")
        else:
            assert y == x
