"""Our tasks as Gymnasium environments, for other libraries (Stable-Baselines3, CleanRL, ...).

``to_gymnasium(task, seed=None)`` wraps a task whose environment is a JAX environment
(``offer.core.task.JaxEnvironment``: a built-in task, a gymnax-adapted one or your own; a
``HostEnvironment`` already is a Gymnasium environment and is refused) in a ``gymnasium.Env``.
What it knows of the environment it asks the environment (``offer.core.task.Environment``'s
methods, whose defaults apply to an environment that does not subclass it); it never looks at
the environment's class:

- **Episodes.** ``reset`` draws the environment variables z from the *true* p
  (``envvars.sample_p``), with a JAX key drawn from the env's seeded ``np_random``, or takes them
  from ``options={"offer_z": {name: value, ...}}``: every variable by name, checked by
  ``Product.flatten`` and against each variable's support (flags 0/1, categories 0..K-1, Beta
  values in [low, high], all finite). ``info["offer_z"]`` reports z as Python values (flags as
  0.0/1.0, categories as ints, shaped Normals as lists) at reset and at every step. The same
  seed gives the same episode: the z key and the start-state key are drawn in the same way
  whether or not z is given, so ``reset(seed=s, options=...)`` forces z and keeps the start.
- **Steps.** ``env.step`` jitted (with the env's observation and a key split for the next step)
  once per wrapper instance; reward = -penalty.
- **terminated / truncated.** ``terminated`` means the env reached a terminal state by itself,
  ``truncated`` that the step count reached ``max_steps`` (the env's cap) first. Where the env
  answers ``terminates(key, state, action)`` (the built-in environments step a copy of
  themselves with the cap lifted; gymnax-adapted ones lift gymnax's cap too), a goal reached or
  a wall hit on the very last step is ``terminated=True, truncated=False``. Where it answers
  None (the default), the rule is: ``done`` before ``max_steps`` steps is ``terminated``; at
  ``max_steps`` steps the episode is ``truncated`` (a natural end on the last step cannot be
  told apart there). Stepping after the episode ended warns and returns reward 0.
- **Spaces.** Observations: ``Box(float32)`` of the observation's shape, bounded by
  ``observation_bounds(size)`` (mountain car: position, velocity clip, rare flag in [0, 1];
  robot arm: joint limits, the wall at near or far for the flag task and unbounded for the
  continuous one; default and gymnax-adapted tasks: unbounded, since ``apply`` may change the
  params that gymnax's bounds depend on; the tasks' tile codings clip, so their low/high are not
  bounds of the state). Actions: ``Discrete(n_actions)`` for a softmax policy (linear or MLP);
  for a Gaussian one a ``Box`` of ``n_actions`` float32 bounded by ``action_bounds(n)``: [-1, 1]
  for the robot arm (it clips actions there), the gymnax action space's bounds under the task's
  base params for gymnax tasks, by default unbounded. Box actions are passed to the env
  unclipped.
- **Registered ids** (``register_envs()``, idempotent, called when this module is imported):
  ``offer/MountainCarRare-v0`` (mountain-car-unaliased), ``offer/MountainCarRareAliased-v0``,
  ``offer/MountainCar4Feature-v0``, ``offer/RobotArm-v0``, ``offer/RobotArmContinuous-v0``,
  with ``max_episode_steps = env.max_steps``. ``gymnasium.make(id, seed=..., p={"rare": 0.3})``
  passes keyword arguments to ``OfferEnv``. Gymnasium 1.x has no plugin entry points; use
  ``gymnasium.make("offer.adapters.export:offer/MountainCarRare-v0")`` (Gymnasium imports the
  module first) or import this module (or call ``register_envs()``) before ``gymnasium.make``.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from typing import Any

import gymnasium
import jax
import jax.numpy as jnp
import numpy as np
from gymnasium import logger, spaces
from gymnasium.utils import seeding

from offer.core.config import ConfigError
from offer.core.task import Environment, Task, is_host
from offer.policies import MLP, LinearGaussian, LinearSoftmax, Residual, Squashed
from offer.tasks.loading import make as make_task

GYMNASIUM_IDS: dict[str, str] = {
    "offer/MountainCarRare-v0": "mountain-car-unaliased",
    "offer/MountainCarRareAliased-v0": "mountain-car-aliased",
    "offer/MountainCar4Feature-v0": "mountain-car-4feature",
    "offer/RobotArm-v0": "robot-arm",
    "offer/RobotArmContinuous-v0": "robot-arm-continuous",
}
"""Gymnasium ids of the built-in tasks, and the tasks' names."""

ENTRY_POINT = "offer.adapters.export:OfferEnv"


def _asked(env: Any) -> Environment:
    """What to ask about the environment: itself, or (not an ``Environment``) the defaults."""
    return env if isinstance(env, Environment) else Environment()


def _action_space(task: Task) -> spaces.Space:
    """Discrete for a softmax policy; a Box (bounded where the env says so) for a Gaussian."""
    policy, env = task.policy, task.env
    if isinstance(policy, LinearSoftmax | MLP) and policy.discrete:
        return spaces.Discrete(int(policy.n_actions))
    if isinstance(policy, Squashed):
        low, high = np.asarray(policy.low), np.asarray(policy.high)
        return spaces.Box(low.astype(np.float32), high.astype(np.float32), low.shape, np.float32)
    if not isinstance(policy, LinearGaussian | MLP | Residual):
        raise ConfigError(
            f"task {task.name!r}: to_gymnasium knows the action space of linear and MLP "
            f"policies (softmax: Discrete, Gaussian: Box), not of {type(policy).__name__}"
        )
    n = int(policy.n_actions)
    low, high = _asked(env).action_bounds(n)
    return spaces.Box(low.astype(np.float32), high.astype(np.float32), (n,), np.float32)


def _python(value: Any) -> Any:
    """A value as Python scalars (or nested lists)."""
    return np.asarray(value).tolist()


class OfferEnv(gymnasium.Env):
    """A task as a ``gymnasium.Env``; see the module docstring.

    ``task`` is a ``Task`` or a built-in task's name; ``seed`` seeds ``np_random`` for the first
    ``reset()`` without a seed; ``p`` replaces flags' true probabilities (``Task.with_p``).
    """

    metadata = {"render_modes": []}

    def __init__(
        self, task: Task | str, seed: int | None = None, p: Mapping[str, float] | None = None
    ) -> None:
        if isinstance(task, str):
            task = make_task(task)
        if not isinstance(task, Task):
            raise ConfigError(f"to_gymnasium needs an offer.Task or a task name, got {type(task)}")
        if p:
            try:
                task = task.with_p(**dict(p))
            except ValueError as err:
                raise ConfigError(f"task {task.name!r}: p={dict(p)!r}: {err}") from None
        env = task.env
        if is_host(env):
            raise ConfigError(
                f"task {task.name!r} has a host environment (a HostEnvironment, stepped by "
                "Gymnasium on the host); to_gymnasium wraps JAX environments only: use the "
                "Gymnasium environment you built the task from"
            )
        self.task = task
        self.envvars = task.envvars
        self.max_steps = int(env.max_steps)

        key_shape = jax.random.PRNGKey(0)
        z_shape = jax.ShapeDtypeStruct((self.envvars.size,), jnp.float32)
        obs_shape = jax.eval_shape(
            lambda k, z: env.observation(env.reset(k, z)), key_shape, z_shape
        )
        low, high = _asked(env).observation_bounds(int(np.prod(obs_shape.shape)))
        low, high = np.asarray(low, np.float32), np.asarray(high, np.float32)
        self.observation_space = spaces.Box(low, high, (low.size,), np.float32)
        self.action_space = _action_space(task)
        self._discrete = isinstance(self.action_space, spaces.Discrete)

        envvars, asked = self.envvars, _asked(env)

        def start(a: jax.Array, b: jax.Array, given: jax.Array, use_given: jax.Array):
            key = jax.random.fold_in(jax.random.PRNGKey(a), b)
            k_z, k_reset, k_run = jax.random.split(key, 3)
            z = jnp.where(use_given, given, envvars.sample_p(k_z))
            state = env.reset(k_reset, z)
            return state, env.observation(state), envvars.unflatten(z), k_run

        def step(key: jax.Array, state: Any, action: jax.Array):
            k_step, k_run = jax.random.split(key)
            new, penalty, done = env.step(k_step, state, action)
            own = asked.terminates(k_step, state, action)
            own = jnp.array(False) if own is None else own
            return new, env.observation(new), penalty, done, own, k_run

        self._start, self._step = jax.jit(start), jax.jit(step)
        action_shape = jax.ShapeDtypeStruct(
            () if self._discrete else self.action_space.shape,
            jnp.int32 if self._discrete else jnp.float32,
        )
        self._has_own_done = (
            jax.eval_shape(
                lambda k, z, a: asked.terminates(k, env.reset(k, z), a),
                key_shape,
                z_shape,
                action_shape,
            )
            is not None
        )
        if seed is not None:
            self._np_random, self._np_random_seed = seeding.np_random(seed)
        self._state: Any = None
        self._key: Any = None
        self._obs: np.ndarray | None = None
        self._z: dict[str, Any] = {}
        self._elapsed = 0
        self._ended: tuple[bool, bool] | None = None

    @property
    def state(self) -> Any:
        """The current JAX state of the task's environment (None before the first reset)."""
        return self._state

    def _info(self) -> dict[str, Any]:
        return {"offer_z": copy.deepcopy(self._z)}

    def _given_z(self, options: Mapping[str, Any]) -> jax.Array | None:
        """z from ``options["offer_z"]``, checked; None when not given."""
        unknown = sorted(set(options) - {"offer_z"})
        if unknown:
            raise ConfigError(
                f"task {self.task.name!r}: unknown reset option(s) {unknown}; the only option is "
                f"'offer_z', a dict of the environment variables {list(self.envvars.names)}"
            )
        values = options.get("offer_z")
        if values is None:
            return None
        where = f"task {self.task.name!r}: options['offer_z']"
        if not isinstance(values, Mapping):
            raise ConfigError(
                f"{where} must be a dict {{name: value}} of {list(self.envvars.names)}, got "
                f"{type(values).__name__}"
            )
        try:
            z = self.envvars.flatten(dict(values))
        except (ValueError, TypeError) as err:
            raise ConfigError(f"{where}: {err}") from None
        flat, start = np.asarray(z), 0
        for name, member in self.envvars.members.items():
            part, start = flat[start : start + member.size], start + member.size
            support = ""
            if not np.all(np.isfinite(part)):
                support = "finite values"
            elif not member.continuous:
                allowed = np.asarray(member.stratum_values(), np.float32)
                if not np.any(np.all(allowed == part[None, :], axis=1)):
                    shown = allowed[:, 0] if allowed.shape[1] == 1 else allowed
                    support = f"one of {shown.tolist()}"
            elif hasattr(member, "low") and hasattr(member, "high"):
                if np.any(part < member.low) or np.any(part > member.high):
                    support = f"values in [{member.low}, {member.high}]"
            if support:
                raise ConfigError(
                    f"{where}[{name!r}] = {_python(values[name])} is outside the support of "
                    f"{member!r}: it takes {support}"
                )
        return z

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """A new episode: z ~ p, or ``options["offer_z"]``; info has ``offer_z``."""
        super().reset(seed=seed)
        given = self._given_z(options or {})
        a, b = self.np_random.integers(0, 2**32, size=2, dtype=np.uint64).astype(np.uint32)
        use_given = np.bool_(given is not None)
        # numpy either way: a device array would be a second jit signature (a retrace)
        z = np.zeros(self.envvars.size, np.float32) if given is None else np.asarray(given)
        self._state, obs, values, self._key = self._start(a, b, z, use_given)
        self._obs = np.asarray(obs, np.float32)
        values = jax.device_get(values)
        self._z = {name: _python(values[name]) for name in self.envvars.names}
        self._elapsed, self._ended = 0, None
        return self._obs.copy(), self._info()

    def _action(self, action: Any) -> np.ndarray:
        if self._discrete:
            if not self.action_space.contains(action):
                raise ValueError(f"action {action!r} is not in {self.action_space}")
            return np.asarray(action, np.int32).reshape(())
        a = np.asarray(action, np.float32)
        if a.size != self.action_space.shape[0]:
            raise ValueError(
                f"action of shape {a.shape}; {self.task.name!r} takes "
                f"{self.action_space.shape[0]} values"
            )
        return a.reshape(self.action_space.shape)

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """One step: reward = -penalty; see the module docstring for terminated/truncated."""
        if self._state is None:
            raise gymnasium.error.ResetNeeded("call reset() before step()")
        a = self._action(action)
        if self._ended is not None:
            logger.warn(
                "step() called after the episode ended (terminated or truncated); call reset()"
            )
            return self._obs.copy(), 0.0, *self._ended, self._info()
        state, obs, penalty, done, own, key = self._step(self._key, self._state, a)
        obs, penalty, done, own = jax.device_get((obs, penalty, done, own))
        self._state, self._key, self._elapsed = state, key, self._elapsed + 1
        self._obs = np.asarray(obs, np.float32)
        done, capped = bool(done), self._elapsed >= self.max_steps
        terminated = bool(own) if self._has_own_done else done and not capped
        truncated = not terminated and (done or capped)
        if terminated or truncated:
            self._ended = (terminated, truncated)
        return self._obs.copy(), -float(penalty), terminated, truncated, self._info()


def to_gymnasium(task: Task | str, seed: int | None = None) -> OfferEnv:
    """The task (or built-in task name) as a ``gymnasium.Env``; see the module docstring."""
    return OfferEnv(task, seed=seed)


def register_envs() -> list[str]:
    """Register the built-in tasks' Gymnasium ids (``GYMNASIUM_IDS``); safe to call again."""
    registry = gymnasium.envs.registration.registry
    for env_id, name in GYMNASIUM_IDS.items():
        spec = registry.get(env_id)
        if spec is not None and spec.entry_point == ENTRY_POINT and spec.kwargs == {"task": name}:
            continue
        gymnasium.register(
            id=env_id,
            entry_point=ENTRY_POINT,
            max_episode_steps=int(make_task(name).env.max_steps),
            kwargs={"task": name},
        )
    return list(GYMNASIUM_IDS)


register_envs()

__all__ = ["GYMNASIUM_IDS", "OfferEnv", "register_envs", "to_gymnasium"]
