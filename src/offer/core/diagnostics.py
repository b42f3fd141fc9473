"""Weight diagnostics over an evaluation interval: the effective sample size fraction
(sum w)^2 / (n sum w^2) (Kong 1992), the largest weight and the mean of w^2.

ESS / n is 1 when every weight is equal and 1/n when one episode carries all the weight; when
E_f[w] = 1 it is about 1 / E_f[w^2], so a fraction below ``ESS_WARNING`` says that the weighted
gradient has the variance of fewer than one episode in a hundred.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

# Below this ESS fraction at any evaluation ``offer`` warns. A proposal that puts 0.99 on an event
# of probability 0.01 (near the paper's ideal for mountain car, q ~ 0.8-0.9) has E_f[w^2] ~ 98,
# a fraction of about 0.01: that is the edge of what the paper's design does on purpose; below
# it (helicopter-gust: median E_f[w^2] of 20 to 1e31) a few episodes carry the whole gradient.
ESS_WARNING = 0.01


class WeightStats(NamedTuple):
    """Running sums of one run's importance weights since the last evaluation; the sums in log
    space (a weight of 1e20 has a square beyond float32)."""

    count: jax.Array
    log_sum_w: jax.Array
    log_sum_w2: jax.Array
    max_w: jax.Array


def weight_stats_init() -> WeightStats:
    """No weights seen yet."""
    zero, none = jnp.zeros((), jnp.float32), jnp.full((), -jnp.inf, jnp.float32)
    return WeightStats(zero, none, none, zero)


def weight_stats_fresh(runs: int) -> WeightStats:
    """No weights seen yet, for each of a batch of runs (a leading axis)."""
    return jax.tree.map(lambda x: jnp.broadcast_to(x, (runs,)), weight_stats_init())


def weight_stats_add(stats: WeightStats, w: jax.Array) -> WeightStats:
    """Add a batch of weights (leading axis m)."""
    log_w = jnp.log(w)
    return WeightStats(
        stats.count + w.shape[0],
        jnp.logaddexp(stats.log_sum_w, jax.nn.logsumexp(log_w)),
        jnp.logaddexp(stats.log_sum_w2, jax.nn.logsumexp(2 * log_w)),
        jnp.maximum(stats.max_w, jnp.max(w)),
    )


def ess_fraction(stats: WeightStats) -> jax.Array:
    """(sum w)^2 / (n sum w^2), in [1/n, 1]; NaN before any weight."""
    log_ess = 2 * stats.log_sum_w - jnp.log(jnp.maximum(stats.count, 1)) - stats.log_sum_w2
    return jnp.where(stats.count > 0, jnp.exp(log_ess), jnp.nan)


def mean_w2(stats: WeightStats) -> jax.Array:
    """The mean of w^2 (an estimate of E_f[w^2]); NaN before any weight."""
    log_mean = stats.log_sum_w2 - jnp.log(jnp.maximum(stats.count, 1))
    return jnp.where(stats.count > 0, jnp.exp(log_mean), jnp.nan)


def max_weight(stats: WeightStats) -> jax.Array:
    """The largest weight; NaN before any weight."""
    return jnp.where(stats.count > 0, stats.max_w, jnp.nan)
