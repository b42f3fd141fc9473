"""Sampling one trajectory with pi_theta and fixed environment variables z (Alg. 3 line 2).

Speed (see ``offer bench``): all the episode's randomness is drawn up front (the reset key and
one uniform per step; actions are sampled by inverting pi's CDF, which is exactly categorical
sampling), and the episode is stepped in blocks of ``BLOCK`` steps inside a while loop that stops
once every episode of the batch (``rollout_batch``) has ended, instead of always padding to
the cap.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import jax
import jax.numpy as jnp

if TYPE_CHECKING:
    from offer.tasks import Task

BLOCK = 25


class Trajectory(NamedTuple):
    """A fixed-length trajectory; steps after the episode ended have ``mask`` 0 and penalty 0.

    Their other entries are padding of no meaning: everything downstream is weighted by ``mask``.
    """

    idx: jax.Array  # int32[T, k] active feature indices of s_t
    val: jax.Array  # float32[T, k] their values
    action: jax.Array  # int32[T] a_t
    pi: jax.Array  # float32[T, A] pi(.|s_t)
    penalty: jax.Array  # float32[T] penalty of step t (the negative of r_t)
    mask: jax.Array  # float32[T] 1 where step t was taken
    z: jax.Array  # float32[n_z] the episode's environment variables


def episode_noise(key: jax.Array, horizon: int) -> tuple[jax.Array, jax.Array, jax.Array]:
    """The reset key, the environment-step key and one uniform per (padded) step."""
    key_reset, key_env, key_u = jax.random.split(key, 3)
    padded = -(-horizon // BLOCK) * BLOCK
    return key_reset, key_env, jax.random.uniform(key_u, (padded,))


def sample_action(pi: jax.Array, u: jax.Array) -> jax.Array:
    """The action whose interval of pi's CDF contains the uniform u."""
    return jnp.sum(u > jnp.cumsum(pi)[:-1]).astype(jnp.int32)


def rollout_batch(
    keys: jax.Array, task: Task, theta: jax.Array, z: jax.Array, owner: jax.Array | None = None
) -> Trajectory:
    """Run a batch of episodes (leading axis B) until every one has ended or hit the cap.

    ``keys`` and ``z`` have a leading axis B; episode b follows ``theta[owner[b]]`` (``owner``
    defaults to ``arange(B)``, i.e. one theta per episode), so runs can share parameters
    without copying them. The while loop's condition is over the whole batch, which is why the
    batch is explicit here rather than left to ``vmap``.
    """
    env, features, policy = task.env, task.features, task.policy
    horizon = env.max_steps
    batch = keys.shape[0]
    owner = jnp.arange(batch) if owner is None else owner
    key_reset, key_env, uniforms = jax.vmap(episode_noise, (0, None))(keys, horizon)

    def step_one(state, t, u_t, key_env_b, owner_b):
        idx, val = features(env.observation(state))
        pi = policy.probs(theta[owner_b], idx, val)
        action = sample_action(pi, u_t)
        alive = ~state.done & (t < horizon)
        new, penalty, _ = env.step(jax.random.fold_in(key_env_b, t), state, action)
        new = jax.tree.map(lambda a, b: jnp.where(alive, a, b), new, state)
        record = (idx, val, action, pi, jnp.where(alive, penalty, 0.0), alive.astype(jnp.float32))
        return new, record

    def step(carry, u_t):
        state, t = carry
        state, record = jax.vmap(step_one, (0, None, 0, 0, 0))(state, t, u_t, key_env, owner)
        return (state, t + 1), record

    def block(carry):
        b, state, buffers = carry
        u = jax.lax.dynamic_slice_in_dim(uniforms, b * BLOCK, BLOCK, axis=1).T
        (state, _), records = jax.lax.scan(step, (state, b * BLOCK), u)
        buffers = jax.tree.map(
            lambda buf, rec: jax.lax.dynamic_update_slice_in_dim(buf, rec, b * BLOCK, 0),
            buffers,
            records,
        )
        return b + 1, state, buffers

    def running(carry):
        b, state, _ = carry
        return (b * BLOCK < horizon) & jnp.any(~state.done)

    state = jax.vmap(env.reset)(key_reset, z)
    idx0, val0 = jax.vmap(lambda s: features(env.observation(s)))(state)
    n = uniforms.shape[1]
    buffers = (
        jnp.zeros((n, *idx0.shape), idx0.dtype),
        jnp.zeros((n, *val0.shape), val0.dtype),
        jnp.zeros((n, batch), jnp.int32),
        jnp.zeros((n, batch, policy.n_actions), jnp.float32),
        jnp.zeros((n, batch), jnp.float32),
        jnp.zeros((n, batch), jnp.float32),
    )
    _, _, buffers = jax.lax.while_loop(running, block, (jnp.zeros((), jnp.int32), state, buffers))
    idx, val, action, pi, penalty, mask = (jnp.swapaxes(b[:horizon], 0, 1) for b in buffers)
    return Trajectory(idx, val, action, pi, penalty, mask, z)


def rollout(key: jax.Array, task: Task, theta: jax.Array, z: jax.Array) -> Trajectory:
    """Run one episode of at most ``task.env.max_steps`` steps from a reset with variables z."""
    batch = rollout_batch(key[None], task, theta[None], z[None])
    return jax.tree.map(lambda x: x[0], batch)
