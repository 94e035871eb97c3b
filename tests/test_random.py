"""jax.random's stream in numpy (espijax._random) against jax.random itself, bit for bit."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import espijax as ej
from espijax import _random

SEEDS = st.integers(0, 2**63 - 1)
# shapes as the callers use them (starts × dim, probes × dim) and odd sizes: jax pads an odd
# count in its unpartitioned layout, so an off-by-one in the counter layout would show here
SHAPES = st.sampled_from([(1,), (3,), (2, 7), (64, 2), (5, 6), (2, 3, 4)])


def bits(x) -> np.ndarray:
    return np.asarray(x).view(np.uint32 if np.asarray(x).dtype == np.uint32 else np.uint64)


# each example compiles jax.random's programs only for a new shape: a few dozen programs in all
@settings(max_examples=40, deadline=None)
@given(seed=SEEDS, num=st.integers(1, 5), data=st.integers(0, 2**32 - 1), shape=SHAPES)
def test_keys_and_uniforms_are_jax_random_bits(seed, num, data, shape):
    key = _random.prng_key(seed)
    np.testing.assert_array_equal(key, np.asarray(jax.random.PRNGKey(seed)))
    jkey = jnp.asarray(key)
    np.testing.assert_array_equal(_random.split(key, num), np.asarray(jax.random.split(jkey, num)))
    np.testing.assert_array_equal(_random.fold_in(key, data), np.asarray(jax.random.fold_in(jkey, data)))
    u = _random.uniform(key, shape)
    assert u.shape == shape and u.dtype == np.float64
    np.testing.assert_array_equal(bits(u), bits(jax.random.uniform(jkey, shape, dtype=jnp.float64)))


def test_a_typed_key_is_its_data_and_anything_else_is_refused():
    typed = jax.random.key(11)
    np.testing.assert_array_equal(_random.raw_key(typed), np.asarray(jax.random.PRNGKey(11)))
    np.testing.assert_array_equal(_random.uniform(typed, (3,)), _random.uniform(jax.random.PRNGKey(11), (3,)))
    for bad in (np.zeros(2, np.int64), np.zeros(3, np.uint32), 7):
        with pytest.raises(ej.InputError, match="^key must be a PRNG key"):
            _random.split(bad)


def test_normal_is_box_muller_of_two_uniform_halves_with_unit_moments():
    key = _random.prng_key(5)
    u1, u2 = _random.uniform(key, (2, 3))
    np.testing.assert_array_equal(_random.normal(key, (3,)), np.sqrt(-2 * np.log1p(-u1)) * np.cos(2 * np.pi * u2))
    x = _random.normal(key, (200_000,))
    # the moments of N(0, 1) within 5 standard errors (mean: 1/√n, variance: √(2/n), 4th moment: √(96/n))
    n = x.size
    assert abs(x.mean()) < 5 / np.sqrt(n)
    assert abs(x.var() - 1) < 5 * np.sqrt(2 / n)
    assert abs(np.mean(x**4) - 3) < 5 * np.sqrt(96 / n)
