"""Stratified evaluation on the original MDP: J = sum_s p(s) J(s) (docs/design.md s.6).

Each stratum s of z is evaluated with ``episodes`` episodes of the current stochastic policy and
the strata are combined with their true probabilities p(s). For discrete variables a stratum is
one value of z, so the combination is exact; where continuous variables are present a stratum
holds cells and z is drawn from p within it (stratified Monte Carlo). Both give the per-event
curves for free and have far lower variance than sampling z from p. Beyond
``envvars.MAX_STRATA`` strata the product has a single stratum and z is drawn from p (plain
Monte Carlo). Either way the estimate's own standard error is
sqrt(sum_s p(s)^2 var_s / episodes), reported next to the spread over runs.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from offer.core.rollout import rollout_batch
from offer.core.task import Task


class StrataEstimate(NamedTuple):
    """Per stratum, (R, n_strata): the mean total penalty, the variance of one episode's total,
    and the fraction of episodes that ended before ``max_steps`` (a crash, for the helicopter)."""

    mean: jax.Array
    var: jax.Array
    ended_early: jax.Array


def evaluate_strata(keys: jax.Array, task: Task, theta: Any, episodes: int) -> StrataEstimate:
    """Mean (and per-episode variance of) total penalty per stratum for a batch of R runs.

    ``keys`` is (R,) and every leaf of ``theta`` (R, ...); all R x n_strata x episodes
    episodes run as one batch. Each episode's z is drawn from p within its stratum
    (``stratum_sample``).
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
    totals = jnp.sum(trajs.penalty, axis=1).reshape(shape)
    var = jnp.var(totals, axis=2, ddof=1) if episodes > 1 else jnp.full(shape[:2], jnp.nan)
    early = (jnp.sum(trajs.mask, axis=1) < task.env.max_steps).reshape(shape)
    return StrataEstimate(totals.mean(axis=2), var, early.mean(axis=2))


def combine_strata(task: Task, penalty_strata: jax.Array) -> jax.Array:
    """The expected penalty on the original MDP, sum_z p(z) J(z), over the last axis."""
    return penalty_strata @ jnp.asarray(task.envvars.stratum_p(), jnp.float32)


def combined_se(task: Task, var: jax.Array, episodes: int) -> jax.Array:
    """Standard error of ``combine_strata``'s estimate: sqrt(sum_s p(s)^2 var_s / episodes)."""
    p = jnp.asarray(task.envvars.stratum_p(), jnp.float32)
    return jnp.sqrt(var @ p**2 / episodes)
