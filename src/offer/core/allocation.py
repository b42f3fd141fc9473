"""How a batch's m draws of z are allocated over the proposal's strata: i.i.d. or systematic.

``allocation="iid"`` draws each z on its own (``Algorithm.sample``), as Alg. 3 does.
``"systematic"`` (systematic sampling, Madow 1949; the systematic resampling of particle
filters) allocates the batch over the strata of an all-discrete Product: one uniform U and the m
points (U + i) / m through the inverse CDF of the proposal's stratum probabilities q_s. Stratum s
then gets floor(m q_s) or ceil(m q_s) of the draws, and each draw alone is z ~ q, so the weights
p / q and every weighted mean stay unbiased (docs/design.md s.14); what falls is the variance
of the batch's count in each stratum.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp


def systematic(u: jax.Array, q: jax.Array, m: int) -> jax.Array:
    """The strata of the m points (u + i) / m, i < m, under probabilities q (any positive
    scale), for u in [0, 1): stratum s floor(m q_s) or ceil(m q_s) of them, in order."""
    cdf = jnp.cumsum(q) / jnp.sum(q)
    points = (u + jnp.arange(m)) / m
    return jnp.minimum(jnp.searchsorted(cdf, points, side="right"), q.shape[0] - 1)


def systematic_indices(key: jax.Array, q: jax.Array, m: int) -> jax.Array:
    """Systematic allocation of m draws over strata of probabilities q, u ~ U[0, 1), the
    draws in a random order."""
    k_u, k_order = jax.random.split(key)
    return jax.random.permutation(k_order, systematic(jax.random.uniform(k_u), q, m))


def discrete_only(envvars: Any) -> str:
    """'' where systematic allocation applies (every member discrete, the strata its values),
    else why not."""
    continuous = [n for n, m in envvars.members.items() if m.continuous]
    if continuous:
        return f"its environment variable(s) {', '.join(map(repr, continuous))} are continuous"
    if envvars.n_strata <= 1:
        return "it has no strata (one value, or more combinations than the strata allow)"
    return ""


def draw_z(
    algorithm: Any, envvars: Any, config: Any, key: jax.Array, psi: jax.Array, m: int
) -> jax.Array:
    """One run's m draws of z from the algorithm's proposal (Alg. 3 line 1, m times), allocated
    by ``config.allocation``: i.i.d., or systematically over the strata."""
    if config.allocation == "iid":
        keys = jax.random.split(key, m)
        return jax.vmap(lambda k: algorithm.sample(envvars, config, k, psi))(keys)
    values = jnp.asarray(envvars.strata())
    log_q = jax.vmap(lambda z: algorithm.log_q(envvars, config, psi, z))(values)
    return values[systematic_indices(key, jnp.exp(log_q - jnp.max(log_q)), m)]
