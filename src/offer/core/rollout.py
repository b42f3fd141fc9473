"""Sampling one trajectory with pi_theta and fixed environment variables z (Alg. 3 line 2).

Speed (see ``offer bench``): the episode is stepped in equal blocks of at most ``BLOCK`` steps
(``block_steps``) inside a while loop that stops once every episode of the batch
(``rollout_batch``) has ended, instead of always padding to the cap. The policy's noise for every
step is one draw from the episode's key (``policies/base.py``): a block at a time where the
policy can draw a block alone with the same numbers (one uniform per step), else all of it up
front.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from offer.core.task import Task, is_host, reset_env

BLOCK = 25  # the longest block; other caps are split evenly (30 steps: 2 of 15, not 25 + 25)


class Trajectory(NamedTuple):
    """A fixed-length trajectory; steps after the episode ended have ``mask`` 0 and penalty 0.

    Their other entries are padding of no meaning: everything downstream is weighted by ``mask``.
    """

    idx: jax.Array  # int32[T, k] active feature indices of s_t
    val: jax.Array  # float32[T, k] their values
    action: jax.Array  # int32[T] (discrete) or float32[T, A] (continuous) a_t
    dist: jax.Array  # float32[T, A] pi(.|s_t): probabilities (softmax) or mean (Gaussian)
    penalty: jax.Array  # float32[T] penalty of step t (the negative of r_t)
    mask: jax.Array  # float32[T] 1 where step t was taken
    z: jax.Array  # float32[n_z] the episode's environment variables


def block_steps(horizon: int) -> int:
    """Steps per block: the cap split evenly into as few blocks of at most ``BLOCK`` as cover it."""
    blocks = -(-horizon // BLOCK)
    return -(-horizon // blocks)


def padded_steps(horizon: int) -> int:
    """The episode's cap rounded up to whole blocks (by fewer steps than there are blocks)."""
    block = block_steps(horizon)
    return -(-horizon // block) * block


def episode_keys(key: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
    """The reset key, the environment-step key and the policy's key of an episode."""
    key_reset, key_env, key_policy = jax.random.split(key, 3)
    return key_reset, key_env, key_policy


def episode_noise(
    key: jax.Array, task: Task, horizon: int
) -> tuple[jax.Array, jax.Array, jax.Array]:
    """The reset key, the environment-step key and the policy's noise for every (padded) step."""
    key_reset, key_env, key_policy = episode_keys(key)
    return key_reset, key_env, task.policy.noise(key_policy, padded_steps(horizon))


def blockwise(task: Task, key_policy: jax.Array) -> bool:
    """Whether the policy draws its noise a block at a time (``Policy.noise_block``)."""
    block = block_steps(task.env.max_steps)
    return jax.eval_shape(lambda k: task.policy.noise_block(k, 0, block), key_policy) is not None


def rollout_batch(
    keys: jax.Array, task: Task, theta: Any, z: jax.Array, owner: jax.Array | None = None
) -> Trajectory:
    """Run a batch of episodes (leading axis B) until every one has ended or hit the cap.

    ``keys`` and ``z`` have a leading axis B; episode b follows ``theta[owner[b]]`` (every leaf of
    the policy's parameters indexed so; ``owner``
    defaults to ``arange(B)``, i.e. one theta per episode), so runs can share parameters
    without copying them. The while loop's condition is over the whole batch, which is why the
    batch is explicit here rather than left to ``vmap``. An environment stepped on the host
    (``HostEnvironment``, the Gymnasium adapter) rolls the batch out itself, outside any jit.
    """
    if is_host(task.env):
        return task.env.rollout_batch(keys, task, theta, z, owner)
    env, features, policy = task.env, task.features, task.policy
    horizon = env.max_steps
    batch = keys.shape[0]
    owner = jnp.arange(batch) if owner is None else owner
    key_reset, key_env, key_policy = jax.vmap(episode_keys)(keys)
    n, size = padded_steps(horizon), block_steps(horizon)
    if blockwise(task, key_policy[0]):

        def block_noise(b: jax.Array) -> jax.Array:
            return jax.vmap(lambda k: policy.noise_block(k, b * size, size))(key_policy)

    else:
        noise = jax.vmap(lambda k: policy.noise(k, n))(key_policy)

        def block_noise(b: jax.Array) -> jax.Array:
            return jax.lax.dynamic_slice_in_dim(noise, b * size, size, 1)

    def step_one(state, t, noise_t, key_env_b, owner_b):
        idx, val = features(env.observation(state))
        params = jax.tree.map(lambda x: x[owner_b], theta)
        action, dist = policy.act(params, idx, val, noise_t)
        alive = ~state.done & (t < horizon)
        key_t = jax.random.fold_in(key_env_b, t)
        new, penalty, _ = env.step(key_t, state, policy.env_action(action))
        new = jax.tree.map(lambda a, b: jnp.where(alive, a, b), new, state)
        record = (idx, val, action, dist, jnp.where(alive, penalty, 0.0), alive.astype(jnp.float32))
        return new, record

    def step(carry, noise_t):
        state, t = carry
        state, record = jax.vmap(step_one, (0, None, 0, 0, 0))(state, t, noise_t, key_env, owner)
        return (state, t + 1), record

    def block(carry):
        b, state, buffers = carry
        noise_b = jnp.swapaxes(block_noise(b), 0, 1)
        (state, _), records = jax.lax.scan(step, (state, b * size), noise_b)
        buffers = jax.tree.map(
            lambda buf, rec: jax.lax.dynamic_update_slice_in_dim(
                buf, jnp.swapaxes(rec, 0, 1), b * size, 1
            ),
            buffers,
            records,
        )
        return b + 1, state, buffers

    def running(carry):
        b, state, _ = carry
        return (b * size < horizon) & jnp.any(~state.done)

    state = jax.vmap(lambda k, z: reset_env(env, task.envvars, k, z))(key_reset, z)
    zero = jnp.zeros((), jnp.int32)
    _, record = jax.eval_shape(lambda s: step((s, zero), block_noise(zero)[:, 0]), state)
    buffers = jax.tree.map(lambda r: jnp.zeros((batch, n, *r.shape[1:]), r.dtype), record)
    _, _, buffers = jax.lax.while_loop(running, block, (jnp.zeros((), jnp.int32), state, buffers))
    idx, val, action, dist, penalty, mask = (b[:, :horizon] for b in buffers)
    return Trajectory(idx, val, action, dist, penalty, mask, z)


def rollout(key: jax.Array, task: Task, theta: Any, z: jax.Array) -> Trajectory:
    """Run one episode of at most ``task.env.max_steps`` steps from a reset with variables z."""
    batch = rollout_batch(key[None], task, jax.tree.map(lambda x: x[None], theta), z[None])
    return jax.tree.map(lambda x: x[0], batch)
