"""A gymnax environment as an ``offer.Task``: z enters through ``EnvParams``, all in JAX.

``apply(params, z) -> params`` makes the episode's environment variables (a dict by name) part of
the env's parameters, e.g. ``lambda params, z: params.replace(force_mag=10.0 + 30.0 * z["gust"])``.
gymnax's own ``step`` resets automatically; we call ``step_env``/``reset_env`` and freeze the
state once the episode is done, as the rollout expects. The episode cap is the params'
``max_steps_in_episode`` (or ``max_steps``). Penalties are ``-reward`` unless ``penalty`` is
given: a function of a ``Step`` (z, params, state, action, reward, next_state, done).

Alg. 4's diagonal Newton step needs non-negative penalties (its curvature estimate uses the
negative return; see ``primary.py``): for a reward that is positive per step, such as
CartPole's, give a ``penalty`` that is a cost (the example in ``examples/`` does).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from offer.adapters.common import (
    check_observed,
    default_features,
    default_policy,
    observed_index,
    strong,
)
from offer.core.config import ConfigError
from offer.core.task import NO_CAP, Environment, Task, TaskError, first_line
from offer.envvars import Product
from offer.features import Raw
from offer.policies import MLP


class Step(NamedTuple):
    """One transition, as a ``penalty`` function sees it: ``z`` (the dict ``apply`` got), the
    episode's ``params``, the gymnax ``state`` before the step, the ``action``, gymnax's
    ``reward``, ``next_state``, ``done`` (terminated or the step cap) and ``t``, the step's
    0-based index within its episode (as the Gymnasium adapter's ``Step.t``)."""

    z: dict[str, jax.Array]
    params: Any
    state: Any
    action: jax.Array
    reward: jax.Array
    next_state: Any
    done: jax.Array
    t: jax.Array


class GymnaxState(NamedTuple):
    """The gymnax state with what the rollout needs around it."""

    env_state: Any
    obs: jax.Array
    params: Any
    z: jax.Array
    time: jax.Array
    done: jax.Array


@dataclass(frozen=True, eq=False)
class GymnaxEnv(Environment):
    """Our environment protocol over a gymnax environment, its params, and ``apply``."""

    flat_z = True  # reset keeps the flat z in the state and unflattens it for apply

    env: Any
    params: Any
    envvars: Product
    apply: Callable[[Any, dict[str, jax.Array]], Any]
    penalty: Callable[[Step], jax.Array] | None
    observe: tuple[str, ...]
    max_steps: int
    action_shape: tuple[int, ...]

    def action_bounds(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """The gymnax action space's bounds under the base params (``apply`` may change them)."""
        space = self.env.action_space(self.params)
        if not (hasattr(space, "low") and hasattr(space, "high")):
            return super().action_bounds(n)
        low = np.broadcast_to(np.asarray(space.low, np.float64).reshape(-1), (n,)).copy()
        high = np.broadcast_to(np.asarray(space.high, np.float64).reshape(-1), (n,)).copy()
        return low, high

    def terminates(self, key: jax.Array, state: GymnaxState, action: jax.Array) -> jax.Array:
        """gymnax's own termination on this step, with every step cap lifted.

        gymnax 1.x keeps time limits out of ``step_env``'s done; older versions included them.
        """
        params = state.params
        if hasattr(params, "max_steps_in_episode") and hasattr(params, "replace"):
            cap = jnp.asarray(params.max_steps_in_episode)
            state = state._replace(
                params=params.replace(max_steps_in_episode=jnp.full_like(cap, NO_CAP))
            )
        return replace(self, max_steps=NO_CAP).step(key, state, action)[2]

    def reset(self, key: jax.Array, z: jax.Array) -> GymnaxState:
        """gymnax ``reset_env`` under the params that ``apply`` makes of z."""
        values = self.envvars.unflatten(z)
        try:
            params = strong(self.apply(self.params, values))
        except Exception as err:  # noqa: BLE001 - users' apply may raise anything
            raise TaskError(
                f"apply(params, z) failed with z = dict of {list(values)}: {first_line(err)}"
            ) from None
        obs, env_state = self.env.reset_env(key, params)
        zero = jnp.zeros((), jnp.int32)
        return GymnaxState(strong(env_state), obs, params, z, zero, jnp.array(False))

    def step(
        self, key: jax.Array, state: GymnaxState, action: jax.Array
    ) -> tuple[GymnaxState, jax.Array, jax.Array]:
        """gymnax ``step_env``; done at termination or at the cap; frozen afterwards."""
        action = action.reshape(self.action_shape)
        obs, env_state, reward, done, _ = self.env.step_env(
            key, state.env_state, action, state.params
        )
        env_state = strong(env_state)
        time = state.time + 1
        done = jnp.asarray(done, bool) | (time >= self.max_steps)
        if self.penalty is None:
            penalty = -reward
        else:
            z = self.envvars.unflatten(state.z)
            penalty = self.penalty(
                Step(z, state.params, state.env_state, action, reward, env_state, done, state.time)
            )
        penalty = jnp.asarray(penalty, jnp.float32).reshape(())
        new = GymnaxState(env_state, obs.astype(state.obs.dtype), state.params, state.z, time, done)
        new = jax.tree.map(lambda old, nxt: jnp.where(state.done, old, nxt), state, new)
        return new, jnp.where(state.done, 0.0, penalty), new.done

    def observation(self, state: GymnaxState) -> jax.Array:
        """The env's observation, then the joint value of the observed variables (if any)."""
        obs = state.obs.reshape(-1).astype(jnp.float32)
        if not self.observe:
            return obs
        return jnp.concatenate([obs, observed_index(self.envvars, self.observe, state.z)[None]])


def make_task(
    env_or_id: Any,
    envvars: Product,
    apply: Callable[[Any, dict[str, jax.Array]], Any],
    penalty: Callable[[Step], jax.Array] | None = None,
    *,
    params: Any = None,
    observe: tuple[str, ...] = (),
    features: Any = None,
    policy: Any = None,
    max_steps: int | None = None,
    name: str | None = None,
    defaults: Any = None,
    learner_defaults: Any = None,
    description: str = "",
) -> Task:
    """A Task over a gymnax environment (an id for ``gymnax.make`` or an env instance).

    ``observe`` names discrete variables the policy may see (appended to the observation as
    one joint index; default features then keep a copy of the weights per joint value).
    Default features: tile coding over the observation space's bounds where they are finite,
    else dense normalised features (``offer.features.Linear``). Default policy: linear softmax
    for discrete actions, linear Gaussian for a box (actions clipped by the env, not squashed).
    """
    import gymnax

    if not isinstance(envvars, Product):
        raise ConfigError(f"envvars must be an offer.envvars.Product, got {type(envvars)}")
    if isinstance(env_or_id, str):
        try:
            env, default_params = gymnax.make(env_or_id)
        except (ValueError, KeyError) as err:
            raise ConfigError(f"gymnax has no environment {env_or_id!r}: {err}") from None
    else:
        env, default_params = env_or_id, env_or_id.default_params
    params = default_params if params is None else params
    observe = tuple(observe)
    copies = check_observed(envvars, observe)
    space = env.observation_space(params)
    if features is None and isinstance(policy, MLP):  # a network reads the raw observation
        features = Raw(int(np.prod(space.shape)) + (1 if observe else 0))
    elif features is None:
        features = default_features(space.low, space.high, copies)
    action_space = env.action_space(params)
    if policy is None:
        policy = default_policy(features.dim, action_space)
    steps = int(params.max_steps_in_episode) if max_steps is None else int(max_steps)
    wrapped = GymnaxEnv(
        env, params, envvars, apply, penalty, observe, steps, tuple(action_space.shape)
    )
    label = env_or_id if isinstance(env_or_id, str) else type(env).__name__
    extra = {} if defaults is None else {"defaults": defaults}
    if learner_defaults:  # a learner's fields on this task (``Task.learner_defaults``)
        extra["learner_defaults"] = learner_defaults
    return Task(
        name=name or f"gymnax:{label}",
        env=wrapped,
        envvars=envvars,
        features=features,
        policy=policy,
        description=description or f"gymnax {label} with environment variables {envvars}",
        **extra,
    )
