"""Critics that turn a trajectory into advantage estimates u_t (Alg. 1).

``critic_reinforce`` is Alg. 1: u_t is the discounted return-to-go minus a baseline b_t. Our
baseline is a running mean of the return-to-go indexed by (stratum of z, time step t). It may
depend on z because z is fixed before any action is taken, so subtracting it leaves the
gradient unbiased; it is what keeps the 1000x penalties of rare events from swamping the
baseline of normal ones. Each (stratum, t) cell starts as an exact mean of what it has seen and
becomes an exponential moving average with rate ``lr`` once it has seen ``1/lr`` episodes.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from offer.rollout import Trajectory


class Baseline(NamedTuple):
    """Time-indexed running mean of returns-to-go per stratum, and how many it has seen."""

    value: jax.Array  # float32[n_strata, T]
    count: jax.Array  # float32[n_strata, T]


def init_baseline(n_strata: int, horizon: int) -> Baseline:
    """An empty baseline."""
    zeros = jnp.zeros((n_strata, horizon), jnp.float32)
    return Baseline(zeros, zeros)


def returns_to_go(rewards: jax.Array, gamma: float) -> jax.Array:
    """G_t = sum_{i >= t} gamma^(i-t) r_i."""

    def body(following, r):
        g = r + gamma * following
        return g, g

    _, g = jax.lax.scan(body, jnp.zeros((), rewards.dtype), rewards, reverse=True)
    return g


def critic_reinforce(
    traj: Trajectory, baseline_row: jax.Array, gamma: float
) -> tuple[jax.Array, jax.Array]:
    """Alg. 1: u_t = G_t - b_t; also returns G_t (the q_t of the Hessian estimate)."""
    q = returns_to_go(-traj.penalty, gamma) * traj.mask
    return (q - baseline_row) * traj.mask, q


def update_baseline(
    baseline: Baseline, stratum: jax.Array, q: jax.Array, mask: jax.Array, lr: float
) -> Baseline:
    """Move the baseline row of ``stratum`` towards the returns-to-go q at the steps taken."""
    count = baseline.count[stratum] + mask
    rate = jnp.where(mask > 0, jnp.maximum(1.0 / jnp.maximum(count, 1.0), lr), 0.0)
    value = baseline.value[stratum] + rate * (q - baseline.value[stratum])
    return Baseline(baseline.value.at[stratum].set(value), baseline.count.at[stratum].set(count))
