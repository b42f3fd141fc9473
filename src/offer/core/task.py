"""The Task of Alg. 3, and the two environment protocols it is checked against.

A task's environment is one of:

- a **JAX environment** (``JaxEnvironment``, a ``typing.Protocol``): ``max_steps``, and pure
  ``reset(key, z) -> state`` (a pytree with a scalar bool ``done``), ``observation(state) ->
  obs`` (a float vector) and ``step(key, state, action) -> (state, penalty, done)`` that keeps
  the state's structure. Rolled out inside jit. ``reset`` gets z as a dict by name, as the
  adapters' ``apply`` does (``Product.unflatten``), unless the environment sets ``flat_z =
  True`` and indexes the flat vector itself (the built-in environments do). Subclassing
  ``Environment`` is optional; it adds what ``to_gymnasium`` can use (bounds, the env's own
  termination) with safe defaults.
- a **host environment** (a subclass of ``HostEnvironment``, such as the Gymnasium adapter's):
  it rolls a batch of episodes out itself, on the host, outside any jit.
"""

from __future__ import annotations

import os
import traceback
from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any, ClassVar, Protocol, runtime_checkable

import jax
import jax.numpy as jnp
import numpy as np

from offer.core.config import Config, ConfigError
from offer.envvars import Product
from offer.policies import Policy


@runtime_checkable
class JaxEnvironment(Protocol):
    """The JAX environment protocol: pure functions of a pytree state (see the module doc)."""

    @property
    def max_steps(self) -> int: ...

    def reset(self, key: jax.Array, z: jax.Array) -> Any: ...

    def observation(self, state: Any) -> jax.Array: ...

    def step(self, key: jax.Array, state: Any, action: jax.Array) -> tuple[Any, Any, Any]: ...


NO_CAP = 2**30  # a step cap no episode reaches: the environment's own termination only


class Environment:
    """A base for JAX environments: what exporting to Gymnasium may ask, with safe defaults."""

    flat_z: ClassVar[bool] = False  # reset gets z as a dict by name; True: the flat vector

    def observation_bounds(self, size: int) -> tuple[np.ndarray, np.ndarray]:
        """Exact bounds of every observation entry (default: unbounded)."""
        return np.full(size, -np.inf), np.full(size, np.inf)

    def action_bounds(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """Bounds of a continuous action's ``n`` entries beyond which nothing changes (default:
        unbounded)."""
        return np.full(n, -np.inf), np.full(n, np.inf)

    def terminates(self, key: jax.Array, state: Any, action: jax.Array) -> jax.Array | None:
        """Whether this step ends the episode by the environment's own termination, ignoring
        the step cap (a goal reached on the last step); None when it cannot be told apart.
        A subclass that ends its episodes in another way overrides it (or returns None)."""
        return None


class HostEnvironment(ABC):
    """An environment stepped on the host: it rolls out a batch of episodes itself."""

    max_steps: int

    @abstractmethod
    def observation_length(self) -> int:
        """The length of the observations the task's features read."""

    @abstractmethod
    def rollout_batch(
        self, keys: jax.Array, task: Task, theta: Any, z: jax.Array, owner: jax.Array | None
    ) -> Any:
        """B episodes as a ``rollout.Trajectory``, as ``rollout.rollout_batch`` runs them for a
        JAX environment."""


def takes_flat_z(env: Any) -> bool:
    """Whether ``env.reset`` takes the flat z vector (``flat_z = True``) rather than a dict."""
    return bool(getattr(env, "flat_z", False))


def reset_env(env: Any, envvars: Product, key: jax.Array, z: jax.Array) -> Any:
    """``env.reset(key, z)`` with the flat z given as the environment takes it (module doc)."""
    return env.reset(key, z if takes_flat_z(env) else envvars.unflatten(z))


def is_host(env: Any) -> bool:
    """Whether ``env`` is stepped on the host (``HostEnvironment``), not inside jit."""
    return isinstance(env, HostEnvironment)


class TaskError(ConfigError):
    """A task whose parts do not fit together; the message names the part and the shape."""


@dataclass(frozen=True)
class PolicyDefaults:
    """A policy kind's settings on a task: its own fields (a network's ``hidden``) and, per
    learner, the Config fields that learner takes with it, over the task's ``learner_defaults``
    (``learner_defaults_of``)."""

    fields: Mapping[str, Any] = field(default_factory=dict)
    learners: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)


def learner_defaults_of(task: Task) -> dict[str, dict[str, Any]]:
    """Per learner, the fields it takes on ``task`` with the policy the task has now: the
    task's ``learner_defaults``, then its ``policy_defaults`` for that policy's kind."""
    kind = task.policy.describe().get("kind")
    extra = task.policy_defaults.get(kind, PolicyDefaults()).learners
    return {
        name: {**task.learner_defaults.get(name, {}), **extra.get(name, {})}
        for name in {**task.learner_defaults, **extra}
    }


@dataclass(frozen=True, eq=False)
class Task:
    """What Alg. 3 needs to know about a problem; bring your own by constructing one.

    Construction checks the parts against each other with ``jax.eval_shape`` (``validate``), so
    a missing method or a wrong shape is reported here, not from inside a jitted loop.
    """

    name: str
    env: Any
    envvars: Product
    features: Any  # a feature map: obs -> (idx, val), with ``dim`` (see ``features.py``)
    policy: Policy
    defaults: Config = field(default_factory=Config)
    description: str = ""
    # per learner, the fields it takes on this task when chosen (``with_learner``), where they
    # were measured better than the learner's own defaults: {"pgpe": {"adam_lr": 0.01}}
    learner_defaults: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    # per policy kind put in place of the task's own (``offer run --policy KIND``), its settings
    # measured best on this task: {"residual": PolicyDefaults({"hidden": (64, 64)}, {...})}
    policy_defaults: Mapping[str, PolicyDefaults] = field(default_factory=dict)

    def __post_init__(self) -> None:
        validate(self)

    def with_p(self, **p: float) -> Task:
        """The same task with some true probabilities of environment variables replaced."""
        return replace(self, envvars=self.envvars.with_p(**p))


def first_line(err: BaseException) -> str:
    """The type and first line of an error's message."""
    text = str(err).strip().splitlines()
    return f"{type(err).__name__}: {text[0] if text else ''}".rstrip(": ")


_LIBRARIES = tuple(  # JAX's own frames and offer's
    os.path.dirname(os.path.abspath(path)) + os.sep
    for path in (jax.__file__, os.path.dirname(os.path.abspath(__file__)))
)


def user_frame(err: BaseException) -> str:
    """Where in the user's code ``err`` was raised: ``file:line in function: source``, the
    innermost frame of its traceback outside JAX and offer ('' when there is none)."""
    frames = traceback.extract_tb(err.__traceback__)
    for frame in reversed(frames):
        path = os.path.abspath(frame.filename)
        if not path.startswith(_LIBRARIES) and not frame.filename.startswith("<"):
            where = f"{frame.filename}:{frame.lineno} in {frame.name}"
            return f"{where}: {frame.line}" if frame.line else where
    return ""


def _shape(tree: Any) -> str:
    return str(jax.tree.map(lambda x: tuple(x.shape), tree))


def _spec(tree: Any) -> str:
    return str(jax.tree.map(lambda x: f"{x.dtype}{list(x.shape)}", tree))


def validate(task: Task) -> None:
    """Check a task's environment, variables, features and policy fit; raise ``TaskError``.

    The environment is a ``HostEnvironment`` or follows ``JaxEnvironment`` (module doc):
    ``max_steps`` an int >= 1, the methods traced once with ``jax.eval_shape``.
    """
    env, ev, feats, policy = task.env, task.envvars, task.features, task.policy
    where = f"task {task.name!r}"
    if not isinstance(ev, Product):
        raise TaskError(f"{where}: envvars must be an offer.envvars.Product, got {type(ev)}")
    if not isinstance(policy, Policy):
        raise TaskError(
            f"{where}: the policy must subclass offer.policies.Policy, got {type(policy)}"
        )
    steps = getattr(env, "max_steps", None)
    if not isinstance(steps, int | np.integer) or steps < 1:
        raise TaskError(f"{where}: env.max_steps must be an int >= 1, got {steps!r}")
    dims = getattr(feats, "dim", None), getattr(policy, "dim", None)
    if not all(isinstance(d, int | np.integer) for d in dims):
        raise TaskError(f"{where}: features and policy need an int `dim`, got {dims}")
    if dims[0] != dims[1]:
        raise TaskError(f"{where}: features have dim {dims[0]} but the policy {dims[1]}")
    for name, chosen in task.learner_defaults.items():
        try:
            Config(learner=name).replace(**chosen)
        except (ConfigError, TypeError) as err:
            raise TaskError(f"{where}: learner_defaults[{name!r}]: {err}") from None
    for kind, chosen in task.policy_defaults.items():
        if not isinstance(chosen, PolicyDefaults):
            raise TaskError(f"{where}: policy_defaults[{kind!r}] must be a PolicyDefaults")
        for name, fields in chosen.learners.items():
            try:
                Config(learner=name).replace(**fields)
            except (ConfigError, TypeError) as err:
                raise TaskError(f"{where}: policy_defaults[{kind!r}][{name!r}]: {err}") from None
    if is_host(env):
        return  # a host (Gymnasium) environment checks itself when it is built
    if not isinstance(env, JaxEnvironment):
        missing = [
            m for m in ("reset", "step", "observation") if not callable(getattr(env, m, None))
        ]
        raise TaskError(f"{where}: the environment has no method(s) {', '.join(missing)}")
    key = jax.random.PRNGKey(0)
    z = jax.ShapeDtypeStruct((ev.size,), jnp.float32)

    def attempt(what: str, fn, *args):
        try:
            return jax.eval_shape(fn, *args)
        except Exception as err:  # noqa: BLE001 - any failure is reported on one line
            frame = user_frame(err)
            at = f" (at {frame})" if frame else ""
            raise TaskError(f"{where}: {what} failed: {first_line(err)}{at}") from None

    given = (
        f"z of shape ({ev.size},)"
        if takes_flat_z(env)
        else f"z a dict of {list(ev.names)} (flat_z = True gives the flat vector instead)"
    )
    state = attempt(
        f"env.reset(key, z) with {given}", lambda k, z: reset_env(env, ev, k, z), key, z
    )
    done = getattr(state, "done", None)
    if done is None or done.shape != () or done.dtype != jnp.bool_:
        raise TaskError(f"{where}: env.reset must return a state with a scalar bool `done`")
    obs = attempt("env.observation(state)", env.observation, state)
    if not hasattr(obs, "shape") or len(obs.shape) != 1:
        raise TaskError(
            f"{where}: env.observation(state) must return a vector of shape (n,), got {_shape(obs)}"
        )
    out = attempt(f"features(obs) with obs of shape {obs.shape}", feats, obs)
    if not (isinstance(out, tuple) and len(out) == 2):
        raise TaskError(f"{where}: features(obs) must return (indices, values), got {out}")
    idx, val = out
    if idx.shape != val.shape or len(idx.shape) != 1 or not jnp.issubdtype(idx.dtype, jnp.integer):
        raise TaskError(
            f"{where}: features(obs) must return int indices and values of one shape (k,), got "
            f"{idx.shape} {idx.dtype} and {val.shape}"
        )
    noise = attempt("policy.noise(key, 1)", lambda k: policy.noise(k, 1), key)
    theta = attempt("policy.init(key)", policy.init, key)
    acted = attempt(
        "policy.act(theta, idx, val, noise)",
        policy.act,
        theta,
        idx,
        val,
        jax.ShapeDtypeStruct(noise.shape[1:], noise.dtype),
    )
    if not (isinstance(acted, tuple) and len(acted) == 2):
        raise TaskError(f"{where}: policy.act must return (action, dist), got {acted}")
    action = acted[0]
    logp = attempt(
        f"policy.log_prob(theta, idx, val, action) with action {_shape(action)}",
        policy.log_prob,
        theta,
        idx,
        val,
        action,
    )
    if getattr(logp, "shape", None) != ():
        raise TaskError(f"{where}: policy.log_prob must return a scalar, got {_shape(logp)}")
    out = attempt(
        f"env.step(key, state, action) with action {_shape(action)}", env.step, key, state, action
    )
    if not (isinstance(out, tuple) and len(out) == 3):
        raise TaskError(f"{where}: env.step must return (state, penalty, done)")
    new, penalty, new_done = out
    same = jax.tree.structure(new) == jax.tree.structure(state) and all(
        (a.shape, a.dtype) == (b.shape, b.dtype)
        for a, b in zip(jax.tree.leaves(new), jax.tree.leaves(state), strict=True)
    )
    if not same:
        raise TaskError(
            f"{where}: env.step must return a state of reset's shapes and dtypes: "
            f"{_spec(state)}, got {_spec(new)}"
        )
    if getattr(penalty, "shape", None) != ():
        raise TaskError(
            f"{where}: env.step's penalty must be a scalar, got shape {_shape(penalty)}"
        )
    if getattr(new_done, "shape", None) != ():
        raise TaskError(f"{where}: env.step's done must be a scalar, got shape {_shape(new_done)}")


def observation_size(task: Task) -> int:
    """The length of the observations the task's features read."""
    env = task.env
    if is_host(env):
        return env.observation_length()
    z = jax.ShapeDtypeStruct((task.envvars.size,), jnp.float32)
    state = jax.eval_shape(
        lambda k, z: reset_env(env, task.envvars, k, z), jax.random.PRNGKey(0), z
    )
    return int(jax.eval_shape(env.observation, state).shape[0])
