"""Our tasks as Gymnasium environments, for other libraries (Stable-Baselines3, CleanRL, ...).

``to_gymnasium(task, seed=None)`` wraps a task whose environment is a JAX environment
(``offer.core.task.JaxEnvironment``: a built-in task, a gymnax-adapted one or your own; a
``HostEnvironment`` already is a Gymnasium environment and is refused) in a ``gymnasium.Env``.
What it knows of the environment it asks the environment (``offer.core.task.Environment``'s
methods, whose defaults apply to an environment that does not subclass it); the one exception
is a gymnax-adapted environment, whose observation bounds come from gymnax (see Spaces):

- **Episodes.** ``reset`` draws the environment variables z from the *true* p
  (``envvars.sample_p``), with a JAX key drawn from the env's seeded ``np_random``; the
  variables named in ``options={"offer_z": {name: value, ...}}`` take the values given instead
  (any subset, the others still drawn from p: the variables are independent under p, so this is
  p given the named ones). A name that is not a variable is an error naming it; each value is
  checked for its shape and against the variable's support (flags 0/1, categories 0..K-1, Beta
  values in [low, high], all finite). ``info["offer_z"]`` reports all of z as Python values
  (flags as 0.0/1.0, categories as ints, shaped Normals as lists) at reset and at every step.
  The same seed gives the same episode: the z key and the start-state key are drawn in the same
  way whether or not z is given, so ``reset(seed=s, options=...)`` forces the named variables
  and keeps the start and the other variables' draws.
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
  continuous one; by default unbounded; the tasks' tile codings clip, so their low/high are not
  bounds of the state). A gymnax-adapted task (``offer.adapters.gymnax``) whose env does not
  answer ``observation_bounds`` itself gets gymnax's ``observation_space(params)`` bounds
  (Pendulum: [-1, 1], [-1, 1], [-8, 8]), then [0, values - 1] for the observed variables' joint
  index (``observe=``). ``apply`` may move them (Pendulum's ``max_speed``), so they are taken
  under the params ``apply`` makes of every stratum's z (``Product.strata``) and of 32 draws
  from p: with discrete variables only (at most 256 joint values), that is every z, and the
  bounds are their union; otherwise an entry whose bound moves between them is unbounded.
  Actions: ``Discrete(n_actions)`` for a softmax policy (linear or MLP); for a Gaussian one a
  ``Box`` of ``n_actions`` float32 bounded by ``action_bounds(n)``: [-1, 1] for the robot arm
  (it clips actions there), the gymnax action space's bounds under the task's base params for
  gymnax tasks (Pendulum: [-2, 2]), by default unbounded. Box actions are passed to the env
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

from offer.adapters.common import check_observed
from offer.adapters.gymnax_adapter import GymnaxEnv
from offer.core.config import ConfigError
from offer.core.task import Environment, Task, first_line, is_host, reset_env
from offer.envvars import Product
from offer.policies import MLP, LinearGaussian, LinearSoftmax, Residual, Squashed
from offer.policies.learned_std import LearnedStd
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
    if isinstance(policy, LearnedStd):  # PPO's: the inner policy's actions, its std learned
        policy = policy.inner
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


def _space_bounds(space: Any, size: int) -> tuple[np.ndarray, np.ndarray] | None:
    """A gymnax space's bounds flattened to ``size`` entries: a Box's low/high, 0..n-1 for a
    Discrete; None for another space or another size."""
    if hasattr(space, "low") and hasattr(space, "high"):
        shape = tuple(getattr(space, "shape", np.shape(space.low)))
        low = np.broadcast_to(np.asarray(space.low, np.float64), shape).reshape(-1)
        high = np.broadcast_to(np.asarray(space.high, np.float64), shape).reshape(-1)
    elif hasattr(space, "n"):
        low, high = np.zeros(1), np.array([float(space.n) - 1.0])
    else:
        return None
    return (low.copy(), high.copy()) if low.size == size else None


BOUNDS_DRAWS = 32  # z drawn from p (beyond the strata) to see whether apply moves gymnax's bounds


def _gymnax_observation_bounds(
    env: GymnaxEnv, envvars: Product, size: int
) -> tuple[np.ndarray, np.ndarray]:
    """gymnax's ``observation_space`` bounds under the params ``apply`` makes of z, then the
    observed variables' joint index in [0, values - 1]; see the module docstring ("Spaces")."""
    unbounded = np.full(size, -np.inf), np.full(size, np.inf)
    n_obs = size - (1 if env.observe else 0)
    space = env.env.observation_space(env.params)
    if _space_bounds(space, n_obs) is None:
        return unbounded
    if hasattr(space, "low"):  # a Box: its bounds may depend on the params, so on z

        def under(z: jax.Array) -> tuple[jax.Array, jax.Array]:
            space = env.env.observation_space(env.apply(env.params, envvars.unflatten(z)))
            shape = tuple(getattr(space, "shape", jnp.shape(space.low)))
            low, high = (
                jnp.broadcast_to(jnp.asarray(b, jnp.float32), shape).reshape(-1)
                for b in (space.low, space.high)
            )
            return low, high

        def each(key: jax.Array, rows: jax.Array) -> tuple[jax.Array, jax.Array]:
            draws = jax.vmap(envvars.sample_p)(jax.random.split(key, BOUNDS_DRAWS))
            return jax.vmap(under)(jnp.concatenate([rows, draws]))

        rows = np.zeros((0, envvars.size), np.float32)
        if envvars.stratified:  # every value of the discrete variables, cells of the others
            rows = np.asarray(envvars.strata(), np.float32)
        try:
            lows, highs = jax.jit(each)(jax.random.PRNGKey(0), rows)
        except Exception:  # noqa: BLE001 - bounds we cannot compute are not bounds
            return unbounded
        lows, highs = np.asarray(lows, np.float64), np.asarray(highs, np.float64)
        if lows.shape[1:] != (n_obs,) or highs.shape[1:] != (n_obs,):
            return unbounded
        low, high = lows.min(axis=0), highs.max(axis=0)
        every_z = envvars.stratified and not any(m.continuous for m in envvars.members.values())
        if not every_z:  # a bound that moves with a value we cannot enumerate: no bound
            moved = np.any(lows != lows[0], axis=0) | np.any(highs != highs[0], axis=0)
            low[moved], high[moved] = -np.inf, np.inf
    else:  # a Discrete: 0..n-1
        low, high = _space_bounds(space, n_obs)
    if env.observe:
        values = check_observed(envvars, env.observe)
        low, high = np.append(low, 0.0), np.append(high, float(values - 1))
    return low, high


def _observation_bounds(task: Task, size: int) -> tuple[np.ndarray, np.ndarray]:
    """What the environment answers (``observation_bounds``); for a gymnax-adapted env that
    does not answer itself, gymnax's own bounds."""
    env = task.env
    answers = type(_asked(env)).observation_bounds is not Environment.observation_bounds
    if isinstance(env, GymnaxEnv) and not answers:
        return _gymnax_observation_bounds(env, task.envvars, size)
    return _asked(env).observation_bounds(size)


def _python(value: Any) -> Any:
    """A value as Python scalars (or nested lists)."""
    return np.asarray(value).tolist()


def _outside(member: Any, part: np.ndarray) -> str:
    """'' when a variable's flat value is in its support, else what the support is."""
    if not np.all(np.isfinite(part)):
        return "finite values"
    if not member.continuous:
        allowed = np.asarray(member.stratum_values(), np.float32)
        if not np.any(np.all(allowed == part[None, :], axis=1)):
            shown = allowed[:, 0] if allowed.shape[1] == 1 else allowed
            return f"one of {shown.tolist()}"
    elif hasattr(member, "low") and hasattr(member, "high"):
        if np.any(part < member.low) or np.any(part > member.high):
            return f"values in [{member.low}, {member.high}]"
    return ""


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
            lambda k, z: env.observation(reset_env(env, task.envvars, k, z)), key_shape, z_shape
        )
        low, high = _observation_bounds(task, int(np.prod(obs_shape.shape)))
        low, high = np.asarray(low, np.float32), np.asarray(high, np.float32)
        self.observation_space = spaces.Box(low, high, (low.size,), np.float32)
        self.action_space = _action_space(task)
        self._discrete = isinstance(self.action_space, spaces.Discrete)

        envvars, asked = self.envvars, _asked(env)

        def start(a: jax.Array, b: jax.Array, given: jax.Array, use_given: jax.Array):
            key = jax.random.fold_in(jax.random.PRNGKey(a), b)
            k_z, k_reset, k_run = jax.random.split(key, 3)
            z = jnp.where(use_given, given, envvars.sample_p(k_z))  # entry by entry
            state = reset_env(env, envvars, k_reset, z)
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
                lambda k, z, a: asked.terminates(k, reset_env(env, envvars, k, z), a),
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

    def _given_z(self, options: Mapping[str, Any]) -> tuple[np.ndarray, np.ndarray]:
        """z's entries from ``options["offer_z"]``, checked, and which entries they are (the
        others are drawn from p); zeros and no entries when it is not given."""
        unknown = sorted(set(options) - {"offer_z"})
        if unknown:
            raise ConfigError(
                f"task {self.task.name!r}: unknown reset option(s) {unknown}; the only option is "
                f"'offer_z', a dict of the environment variables {list(self.envvars.names)}"
            )
        size = self.envvars.size
        values = options.get("offer_z")
        if values is None:
            return np.zeros(size, np.float32), np.zeros(size, bool)
        where = f"task {self.task.name!r}: options['offer_z']"
        if not isinstance(values, Mapping):
            raise ConfigError(
                f"{where} must be a dict {{name: value}} of {list(self.envvars.names)}, got "
                f"{type(values).__name__}"
            )
        unknown = [name for name in values if name not in self.envvars.members]
        if unknown:
            raise ConfigError(
                f"{where} names unknown environment variable(s) {unknown}; the task's are "
                f"{list(self.envvars.names)} (any left out are drawn from p)"
            )
        flat, given, start = np.zeros(size, np.float32), np.zeros(size, bool), 0
        for name, member in self.envvars.members.items():
            end = start + member.size
            if name in values:
                try:
                    part = np.asarray(values[name], np.float32).reshape(-1)
                except (ValueError, TypeError) as err:
                    raise ConfigError(f"{where}[{name!r}]: {first_line(err)}") from None
                if part.shape != (member.size,):
                    raise ConfigError(
                        f"{where}: z[{name!r}] needs {member.size} value(s), got shape "
                        f"{np.shape(values[name])}"
                    )
                support = _outside(member, part)
                if support:
                    raise ConfigError(
                        f"{where}[{name!r}] = {_python(values[name])} is outside the support of "
                        f"{member!r}: it takes {support}"
                    )
                flat[start:end], given[start:end] = part, True
            start = end
        return flat, given

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """A new episode: z ~ p, the variables named in ``options["offer_z"]`` as given;
        info has ``offer_z``."""
        super().reset(seed=seed)
        z, given = self._given_z(options or {})  # numpy: one jit signature (no retrace)
        a, b = self.np_random.integers(0, 2**32, size=2, dtype=np.uint64).astype(np.uint32)
        self._state, obs, values, self._key = self._start(a, b, z, given)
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
