"""Exact stratified evaluation on the original MDP: J = sum_z p(z) J(z) (DESIGN.md s.1).

Each stratum of z is evaluated with z fixed (``episodes`` episodes of the current stochastic
policy) and the strata are combined with their true probabilities p(z). This gives the
per-event curves for free and has far lower variance than sampling z from p.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from offer.rollout import rollout
from offer.tasks import Task


def evaluate_strata(key: jax.Array, task: Task, theta: jax.Array, episodes: int) -> jax.Array:
    """Mean total penalty per stratum of z, shape (n_strata,)."""
    strata = jnp.asarray(task.envvars.strata())
    keys = jax.random.split(key, (strata.shape[0], episodes))

    def total_penalty(k: jax.Array, z: jax.Array) -> jax.Array:
        return jnp.sum(rollout(k, task, theta, z).penalty)

    per_episode = jax.vmap(jax.vmap(total_penalty, (0, None)), (0, 0))(keys, strata)
    return jnp.mean(per_episode, axis=1)


def combine_strata(task: Task, penalty_strata: jax.Array) -> jax.Array:
    """The expected penalty on the original MDP, sum_z p(z) J(z), over the last axis."""
    return penalty_strata @ jnp.asarray(task.envvars.stratum_p(), jnp.float32)
