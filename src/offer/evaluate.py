"""Stratified evaluation on the original MDP: J = sum_s p(s) J(s) (DESIGN.md s.1).

Each stratum s of z is evaluated with ``episodes`` episodes of the current stochastic policy and
the strata are combined with their true probabilities p(s). For Bernoulli variables a stratum is
one value of z, so the combination is exact; for a Normal variable a stratum is a cell and z is
drawn from p within it (stratified Monte Carlo). This gives the per-event curves for free and has
far lower variance than sampling z from p.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from offer.rollout import rollout_batch
from offer.tasks import Task


def evaluate_strata(keys: jax.Array, task: Task, theta: jax.Array, episodes: int) -> jax.Array:
    """Mean total penalty per stratum of z for a batch of R runs: shape (R, n_strata).

    ``keys`` is (R,) and ``theta`` (R, ...); all R x n_strata x episodes episodes run as one
    batch. Each episode's z is drawn from p within its stratum (``stratum_sample``), which for
    Bernoulli variables is the stratum's single value.
    """
    ev = task.envvars
    runs, n_strata = keys.shape[0], ev.n_strata
    shape = (runs, n_strata, episodes)
    episode_keys = jax.vmap(lambda k: jax.random.split(k, n_strata * episodes))(keys)
    z_keys = jax.vmap(lambda k: jax.random.split(jax.random.fold_in(k, 1), n_strata * episodes))(
        keys
    )
    stratum = jnp.broadcast_to(jnp.arange(n_strata)[None, :, None], shape).reshape(-1)
    z = jax.vmap(ev.stratum_sample)(z_keys.reshape(-1, *keys.shape[1:]), stratum)
    owner = jnp.broadcast_to(jnp.arange(runs)[:, None, None], shape).reshape(-1)
    trajs = rollout_batch(episode_keys.reshape(-1, *keys.shape[1:]), task, theta, z, owner)
    return jnp.sum(trajs.penalty, axis=1).reshape(shape).mean(axis=2)


def combine_strata(task: Task, penalty_strata: jax.Array) -> jax.Array:
    """The expected penalty on the original MDP, sum_z p(z) J(z), over the last axis."""
    return penalty_strata @ jnp.asarray(task.envvars.stratum_p(), jnp.float32)
