"""A pseudo-random permutation without a sort: PPO's minibatch shuffle (docs/design.md s.13).

``jax.random.permutation`` sorts random keys twice, and on a CPU XLA's sort costs hundreds of
nanoseconds per element: with four epochs per batch it was most of PPO's update
(docs/performance.md). Here a 4-round Feistel network on h + h bits, its round function an
integer hash of the right half and a random 32-bit round key, is a bijection of [0, 4^h); with
4^h >= n, its values below n, taken in the order of their inputs, are a permutation of [0, n)
(a cumsum and a scatter, no sort). It is Luby and Rackoff's construction with a fixed hash in
place of their random functions, so not a proven pseudo-random permutation; what a minibatch
shuffle needs is measured instead (tests/test_shuffle.py: a permutation for every n, positions
and neighbours' co-occurrence as under a uniform one, within their s.e.; 1 or 2 rounds fail).
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

ROUNDS = 4


def mix(x: jax.Array) -> jax.Array:
    """An invertible 32-bit integer hash (xor-shift-multiply, Wellons' lowbias32 constants)."""
    x = x ^ (x >> 16)
    x = x * jnp.uint32(0x7FEB352D)
    x = x ^ (x >> 15)
    x = x * jnp.uint32(0x846CA68B)
    return x ^ (x >> 16)


def half_bits(n: int) -> int:
    """The smallest h >= 1 with 4^h >= n."""
    return max(1, math.ceil(math.log2(max(n, 2)) / 2))


def feistel(key: jax.Array, x: jax.Array, h: int) -> jax.Array:
    """The Feistel network's bijection of [0, 4^h) at x (uint32), round keys drawn from key."""
    mask = jnp.uint32((1 << h) - 1)
    round_keys = jax.random.bits(key, (ROUNDS,), jnp.uint32)
    left, right = x >> h, x & mask
    for r in range(ROUNDS):
        left, right = right, left ^ (mix(right ^ round_keys[r]) & mask)
    return (left << h) | right


def permutation(key: jax.Array, n: int) -> jax.Array:
    """A pseudo-random permutation of 0..n-1 (int32, shape (n,)), the same for the same key."""
    h = half_bits(n)
    y = feistel(key, jnp.arange(1 << (2 * h), dtype=jnp.uint32), h)
    keep = y < n
    slot = jnp.where(keep, jnp.cumsum(keep) - 1, n)
    return jnp.zeros((n,), jnp.int32).at[slot].set(y.astype(jnp.int32), mode="drop")
