"""Random numbers without a compiled program: `jax.random`'s threefry2x32 stream in numpy.

An eager `jax.random` call compiles one program per function and shape (a cold ``optimize``
compiled five: the seed, ``split``, ``fold_in``, ``uniform`` and ``normal``) for microseconds of
work. The functions here compute the same bits as jax's default PRNG, threefry2x32 with
``jax_threefry_partitionable`` (the default since jax 0.5), in numpy; a test checks them
against `jax.random` bit for bit. A key is raw key data: uint32, shape (2,), the layout of
`jax.random.PRNGKey`, so jax.random takes these keys too (and `raw_key` takes a typed one).

Threefry-2x32 (Salmon et al., "Parallel random numbers: as easy as 1, 2, 3", SC 2011) with 20
rounds hashes a counter pair ``(x1, x2)`` under a key ``(k1, k2)``; a key's stream at shape ``s``
hashes the row-major counters ``0 … prod(s) - 1``, split into their high and low 32 bits.
"""

from __future__ import annotations

import jax
import numpy as np

from ._errors import InputError

__all__ = ["prng_key", "raw_key", "split", "fold_in", "uniform", "normal"]

_ROTATIONS = ((13, 15, 26, 6), (17, 29, 16, 24))
_PARITY = np.uint32(0x1BD11BDA)  # Threefry's key-schedule constant
_LOW = 0xFFFFFFFF


def _rotl(x: np.ndarray, r: int) -> np.ndarray:
    return (x << np.uint32(r)) | (x >> np.uint32(32 - r))


def threefry2x32(key: np.ndarray, x1: np.ndarray, x2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Threefry-2x32, 20 rounds: the hash of the counter pairs ``(x1, x2)`` (uint32 arrays of one
    shape) under ``key`` (uint32 (2,)); numpy's uint32 arithmetic wraps modulo 2³², as the hash needs."""
    k1, k2 = (np.asarray(key[i], dtype=np.uint32).reshape(1) for i in range(2))
    ks = (k1, k2, k1 ^ k2 ^ _PARITY)
    x1 = np.asarray(x1, dtype=np.uint32) + ks[0]
    x2 = np.asarray(x2, dtype=np.uint32) + ks[1]
    for i in range(5):
        for r in _ROTATIONS[i % 2]:
            x1 = x1 + x2
            x2 = _rotl(x2, r) ^ x1
        x1 = x1 + ks[(i + 1) % 3]
        x2 = x2 + ks[(i + 2) % 3] + np.uint32(i + 1)
    return x1, x2


def _counters(shape: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
    """The row-major counters of ``shape`` as (high, low) uint32 halves of a uint64 iota."""
    count = np.arange(int(np.prod(shape, dtype=np.int64)), dtype=np.uint64).reshape(shape)
    return (count >> np.uint64(32)).astype(np.uint32), (count & np.uint64(_LOW)).astype(np.uint32)


def prng_key(seed: int) -> np.ndarray:
    """`jax.random.PRNGKey(seed)` for a 64-bit integer seed: its two 32-bit halves, high first."""
    seed = int(seed)
    return np.array([(seed >> 32) & _LOW, seed & _LOW], dtype=np.uint32)


def raw_key(key) -> np.ndarray:
    """Key data as uint32 (2,): a raw key (jax or numpy) as it is, a typed `jax.random.key` as its
    data; anything else is an `InputError` naming ``key``."""
    if isinstance(key, jax.Array) and jax.dtypes.issubdtype(key.dtype, jax.dtypes.prng_key):
        key = jax.random.key_data(key)
    data = np.asarray(key)
    if data.shape != (2,) or data.dtype != np.uint32:
        shape = list(data.shape)
        raise InputError(f"key must be a PRNG key (uint32, shape (2,), as jax.random.PRNGKey), got {data.dtype}{shape}")
    return data


def split(key, num: int = 2) -> np.ndarray:
    """`jax.random.split(key, num)`: ``num`` new keys, shape (num, 2)."""
    b1, b2 = threefry2x32(raw_key(key), *_counters((int(num),)))
    return np.stack([b1, b2], axis=1)


def fold_in(key, data: int) -> np.ndarray:
    """`jax.random.fold_in(key, data)` for ``0 ≤ data < 2³²``: the hash of the counter pair (0, data)."""
    b1, b2 = threefry2x32(raw_key(key), np.zeros(1, np.uint32), np.array([int(data)], dtype=np.uint32))
    return np.concatenate([b1, b2])


def uniform(key, shape: tuple[int, ...]) -> np.ndarray:
    """`jax.random.uniform(key, shape, float64)`: u ∈ [0, 1) from 64 random bits per entry, the top
    52 as the mantissa of a number in [1, 2), minus 1."""
    b1, b2 = threefry2x32(raw_key(key), *_counters(tuple(shape)))
    bits = (b1.astype(np.uint64) << np.uint64(32)) | b2.astype(np.uint64)
    one = np.array(1.0).view(np.uint64)
    return ((bits >> np.uint64(12)) | one).view(np.float64) - 1.0


def normal(key, shape: tuple[int, ...]) -> np.ndarray:
    """Standard normal draws by Box–Muller, ``sqrt(-2 log(1 - u₁)) cos(2π u₂)`` with ``(u₁, u₂)`` =
    `uniform` at shape ``(2, *shape)``. Not the bits of `jax.random.normal` (which inverts the error
    function with XLA's own approximation); the same distribution."""
    u1, u2 = uniform(key, (2, *tuple(shape)))
    return np.sqrt(-2.0 * np.log1p(-u1)) * np.cos(2.0 * np.pi * u2)
