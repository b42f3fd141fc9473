"""Sampling one trajectory with pi_theta and fixed environment variables z (Alg. 3 line 2)."""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import jax
import jax.numpy as jnp

if TYPE_CHECKING:
    from offer.tasks import Task


class Trajectory(NamedTuple):
    """A fixed-length trajectory; steps after the episode ended have ``mask`` 0 and penalty 0."""

    idx: jax.Array  # int32[T, k] active feature indices of s_t
    val: jax.Array  # float32[T, k] their values
    action: jax.Array  # int32[T] a_t
    pi: jax.Array  # float32[T, A] pi(.|s_t)
    penalty: jax.Array  # float32[T] penalty of step t (the negative of r_t)
    mask: jax.Array  # float32[T] 1 where step t was taken
    z: jax.Array  # float32[n_z] the episode's environment variables


def rollout(key: jax.Array, task: Task, theta: jax.Array, z: jax.Array) -> Trajectory:
    """Run one episode of at most ``task.env.max_steps`` steps from a reset with variables z."""
    env, features, policy = task.env, task.features, task.policy
    key_reset, key_steps = jax.random.split(key)

    def body(state, step_key):
        idx, val = features(env.observation(state))
        key_action, key_env = jax.random.split(step_key)
        action, pi = policy.sample(key_action, theta, idx, val)
        alive = ~state.done
        state, penalty, _ = env.step(key_env, state, action)
        return state, (idx, val, action, pi, penalty, alive.astype(jnp.float32))

    state = env.reset(key_reset, z)
    keys = jax.random.split(key_steps, env.max_steps)
    _, (idx, val, action, pi, penalty, mask) = jax.lax.scan(body, state, keys)
    return Trajectory(idx, val, action, pi, penalty, mask, z)
