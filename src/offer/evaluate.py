"""Exact stratified evaluation on the original MDP: J = sum_z p(z) J(z) (DESIGN.md s.1).

Each stratum of z is evaluated with z fixed (``episodes`` episodes of the current stochastic
policy) and the strata are combined with their true probabilities p(z). This gives the
per-event curves for free and has far lower variance than sampling z from p.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from offer.rollout import rollout_batch
from offer.tasks import Task


def evaluate_strata(keys: jax.Array, task: Task, theta: jax.Array, episodes: int) -> jax.Array:
    """Mean total penalty per stratum of z for a batch of R runs: shape (R, n_strata).

    ``keys`` is (R,) and ``theta`` (R, ...); all R x n_strata x episodes episodes run as one
    batch.
    """
    strata = jnp.asarray(task.envvars.strata())
    runs, n_strata = keys.shape[0], strata.shape[0]
    shape = (runs, n_strata, episodes)
    episode_keys = jax.vmap(lambda k: jax.random.split(k, n_strata * episodes))(keys)
    z = jnp.broadcast_to(strata[None, :, None, :], (*shape, strata.shape[1]))
    owner = jnp.broadcast_to(jnp.arange(runs)[:, None, None], shape)
    trajs = rollout_batch(
        episode_keys.reshape(-1, *keys.shape[1:]),
        task,
        theta,
        z.reshape(-1, strata.shape[1]),
        owner.reshape(-1),
    )
    return jnp.sum(trajs.penalty, axis=1).reshape(shape).mean(axis=2)


def combine_strata(task: Task, penalty_strata: jax.Array) -> jax.Array:
    """The expected penalty on the original MDP, sum_z p(z) J(z), over the last axis."""
    return penalty_strata @ jnp.asarray(task.envvars.stratum_p(), jnp.float32)
