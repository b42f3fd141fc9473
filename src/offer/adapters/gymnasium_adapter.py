"""A Gymnasium environment as an ``offer.Task``: episodes stepped on the host, the policy in JAX.

``apply(env, z)`` makes the episode's environment variables part of a sub-environment before
each of its resets, e.g. ``lambda env, z: setattr(env.unwrapped, "force_mag", 10 + 30 *
z["gust"])`` (its return value is ignored). ``z`` is a dict by name of Python floats (flags,
Beta and scalar Normal variables), Python ints (categories) or NumPy arrays (shaped Normals);
the same dict is passed to ``reset`` as ``options={"offer_z": z}`` for envs that read it.

The task's env (``GymnasiumEnv``) is a ``HostEnvironment``: instead of the JAX protocol
(``reset``/``step``/``observation``) it provides ``rollout_batch(keys, task, theta, z, owner)``,
which returns the same ``offer.rollout.Trajectory`` as ``offer.rollout.rollout_batch`` would:

* Randomness. Episode b's key is split as ``offer.rollout.episode_noise`` splits it: the policy
  noise of every step is drawn up front from the policy key, the same numbers the JAX rollout
  draws (block by block where the policy can, ``Policy.noise_block``); the environment-step key
  is unused (a Gymnasium env draws from its own generator, seeded at reset); the reset seed is
  the reset key's uint32 words read as one integer, most significant first (for the default
  threefry keys ``seed = k[0] * 2**32 + k[1]``), so the same keys give the same episodes.
* Stepping. The B sub-environments live in a ``gymnasium.vector.SyncVectorEnv`` (one per B,
  cached) made with ``autoreset_mode=DISABLED``: no sub-environment is ever reset except by us,
  before an episode. We reset each sub-environment ourselves (each needs its own seed, ``apply``
  and ``options``, which ``SyncVectorEnv.reset`` cannot give per sub-environment) and step only
  the sub-environments whose episode is still running (``SyncVectorEnv.step`` steps them all,
  and in DISABLED mode refuses once one has ended; NEXT_STEP or SAME_STEP would start new
  episodes in the finished ones). A finished sub-environment adds no steps and no penalties.
* The policy. Each step makes one jitted call for the whole batch: features of the
  observations (with the observed variables' joint index appended, see ``observe``), then
  ``policy.act`` with episode b's ``theta[owner[b]]`` (gathered once per batch) and noise. It
  returns the step's record (``idx``, ``val``, ``action``, ``dist``) packed into one uint32
  array, the only transfer back per step; the host keeps the records, and one jitted call at
  the end unpacks them with the penalties and the mask into the Trajectory's arrays. Box
  actions go to the env as float arrays of the space's shape (unclipped: the env clips),
  Discrete ones as ints (plus the space's ``start``).
* The end. An episode ends when the env says ``terminated`` or ``truncated`` (Gymnasium's
  ``TimeLimit`` truncates at the spec's ``max_episode_steps``, even where ``max_steps`` is
  larger) or after ``max_steps`` steps.

Penalties are ``-reward`` unless ``penalty`` is given: a function of a ``Step`` (t, z, env,
obs, action, reward, next_obs, terminated, truncated, info, done; see its docstring) returning
a float, called on the host for every step taken. As for gymnax, Alg. 4 needs non-negative
penalties: for a reward that is positive per step (CartPole's), give a ``penalty`` that is a
cost.

The host loop is not re-entrant: one ``rollout_batch`` at a time per task (the sub-envs are
shared). ``GymnasiumEnv.close()`` closes the cached vector envs.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from offer.adapters.common import (
    check_observed,
    default_features,
    default_policy,
    observed_index,
)
from offer.core.config import ConfigError
from offer.core.rollout import Trajectory, episode_noise
from offer.core.task import HostEnvironment, Task, first_line
from offer.envvars import Product
from offer.features import Raw, TileCoding
from offer.policies import MLP, Policy


@dataclass(frozen=True, eq=False)
class Step:
    """One transition of one sub-environment, as a ``penalty`` function sees it (host values).

    The fields are the gymnax adapter's ``Step`` (z, params, state, action, reward, next_state,
    done) where Gymnasium has them: the env stands for params and state, its observations for
    the states, and ``done`` is split as Gymnasium splits it. ``penalty`` is called once for
    every step taken (none after an episode's end), in step order within each episode.

    - ``t``: the step's index within its episode, 0-based (0 for the episode's first
      ``env.step``; the penalty lands in the trajectory at ``penalty[b, t]``).
    - ``z``: the episode's environment variables, the dict ``apply`` got (Python floats and
      ints, NumPy arrays for shaped Normals).
    - ``env``: the sub-environment (as the factory made it, wrappers included), already stepped.
    - ``obs``: the observation the action was chosen at (the reset's for ``t = 0``).
    - ``action``: what was passed to ``env.step`` (an int for Discrete, else a NumPy array).
    - ``reward``, ``next_obs``, ``terminated``, ``truncated``, ``info``: what ``env.step``
      returned.
    - ``done``: whether the episode ends with this step: ``terminated``, ``truncated``, or
      ``t + 1 == max_steps`` (the task's cap, as in the gymnax adapter's ``done``).
    """

    t: int
    z: dict[str, Any]
    env: Any
    obs: Any
    action: Any
    reward: float
    next_obs: Any
    terminated: bool
    truncated: bool
    info: dict[str, Any]
    done: bool


def _carrier(dtype: Any) -> Any:
    """The dtype of at least 32 bits that a record field travels as (bit-exact for 32 and 64)."""
    dtype = np.dtype(dtype)
    if dtype.itemsize >= 4:
        return dtype
    if dtype == np.bool_ or np.issubdtype(dtype, np.unsignedinteger):
        return np.dtype(np.uint32)
    return np.dtype(np.int32 if np.issubdtype(dtype, np.integer) else np.float32)


def _name(fn: Any) -> str:
    return getattr(fn, "__qualname__", None) or repr(fn)


def _host_values(values: dict[str, np.ndarray], b: int) -> dict[str, Any]:
    """Episode b's variables: 0-d entries as Python scalars, others as NumPy arrays."""
    out = {}
    for name, v in values.items():
        v = v[b]
        out[name] = v.item() if v.ndim == 0 else np.array(v)
    return out


def _seeds(key_reset: np.ndarray) -> list[int]:
    """Each reset key's uint32 words read as one integer, most significant first."""
    words = np.asarray(key_reset, np.uint64).reshape(key_reset.shape[0], -1)
    seeds = []
    for row in words:
        seed = 0
        for w in row.tolist():
            seed = (seed << 32) | int(w)
        seeds.append(seed)
    return seeds


@dataclass(frozen=True, eq=False)
class GymnasiumEnv(HostEnvironment):
    """A host environment: B Gymnasium sub-environments stepped together; see the module doc."""

    factory: Callable[[], Any]
    envvars: Product
    apply: Callable[[Any, dict[str, Any]], Any]
    penalty: Callable[[Step], float] | None
    observe: tuple[str, ...]
    max_steps: int
    action_space: Any
    obs_size: int
    label: str
    _cache: dict = field(default_factory=dict, init=False, repr=False)

    def observation_length(self) -> int:
        """The observation's length, with the observed variables' joint index if any."""
        return int(self.obs_size) + (1 if self.observe else 0)

    def action_bounds(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """A Box action space's bounds, flattened (unbounded for a discrete space)."""
        if hasattr(self.action_space, "n"):
            return np.full(n, -np.inf), np.full(n, np.inf)
        low = np.asarray(self.action_space.low, float).reshape(-1)
        return low, np.asarray(self.action_space.high, float).reshape(-1)

    # --- the sub-environments ----------------------------------------------------------------

    def vector_env(self, batch: int) -> Any:
        """The cached ``SyncVectorEnv`` of ``batch`` sub-environments (autoreset disabled)."""
        key = ("vec", batch)
        if key not in self._cache:
            from gymnasium.vector import AutoresetMode, SyncVectorEnv

            self._cache[key] = SyncVectorEnv(
                [self.factory] * batch, copy=False, autoreset_mode=AutoresetMode.DISABLED
            )
        return self._cache[key]

    def close(self) -> None:
        """Close the cached vector environments."""
        for key in [k for k in self._cache if k[0] == "vec"]:
            self._cache.pop(key).close()

    def reset_one(self, env: Any, seed: int, z: dict[str, Any]) -> Any:
        """``apply(env, z)``, then ``env.reset(seed=seed, options={"offer_z": z})``: obs."""
        try:
            self.apply(env, z)
        except Exception as err:  # noqa: BLE001 - reported on one line with the variables
            raise ConfigError(
                f"{self.label}: apply {_name(self.apply)} raised {first_line(err)} for z = {z}"
            ) from err
        obs, _ = env.reset(seed=seed, options={"offer_z": z})
        return obs

    # --- the jitted parts ----------------------------------------------------------------------

    def _compiled(self, features: Any, policy: Any) -> tuple[Callable, Callable, Callable]:
        """The jitted start and per-step functions, and ``plan`` (the record's layout).

        ``start`` draws every episode's randomness, gathers its theta and unflattens its z;
        ``step`` acts for the whole batch and returns its record (idx, val, action, dist)
        packed as the 32-bit words of one (B, n) uint32 array, so a step needs one transfer
        back (one array is several times cheaper to fetch than four, and words than bytes).
        """
        try:
            key = ("fns", features, policy)
            hash(key)
        except TypeError:
            key = ("fns", id(features), id(policy))
        if key in self._cache:
            return self._cache[key]
        envvars, observe, horizon = self.envvars, self.observe, self.max_steps

        def observation(obs: jax.Array, z: jax.Array) -> jax.Array:
            obs = obs.reshape(-1).astype(jnp.float32)
            if not observe:
                return obs
            return jnp.concatenate([obs, observed_index(envvars, observe, z)[None]])

        def act(theta_b, obs_b, z_b, noise_b):
            idx, val = features(observation(obs_b, z_b))
            action, dist = policy.act(theta_b, idx, val, noise_b)
            return idx, val, action, dist

        def start(keys, theta, z, owner):
            key_reset, _, noise = jax.vmap(lambda k: episode_noise(k, _TaskView(policy), horizon))(
                keys
            )
            if jnp.issubdtype(key_reset.dtype, jax.dtypes.prng_key):
                key_reset = jax.random.key_data(key_reset)
            owned = jax.tree.map(lambda x: x[owner], theta)
            return key_reset, noise, owned, jax.vmap(envvars.unflatten)(z)

        def as_words(x: jax.Array) -> jax.Array:
            x = x.reshape(x.shape[0], -1).astype(_carrier(x.dtype))
            return jax.lax.bitcast_convert_type(x, jnp.uint32).reshape(x.shape[0], -1)

        def step(t, obs, theta_owned, z, noise):
            noise_t = jax.lax.dynamic_index_in_dim(noise, t, 1, keepdims=False)
            record = jax.vmap(act)(theta_owned, obs, z, noise_t)
            return jnp.concatenate([as_words(r) for r in record], axis=1)

        def plan(batch: int, n_z: int, theta: Any) -> tuple[tuple, Callable]:
            """Each field's (dtype, per-episode shape, carrier, word offset, words), and the
            jitted ``finish`` that turns the host's record, penalties and mask into arrays."""
            theta = jax.tree.map(
                lambda x: jax.ShapeDtypeStruct((batch, *x.shape[1:]), x.dtype), theta
            )
            obs = jax.ShapeDtypeStruct((batch, self.obs_size), jnp.float32)
            z = jax.ShapeDtypeStruct((batch, n_z), jnp.float32)
            noise = jax.eval_shape(lambda k: policy.noise(k, 1), jax.random.PRNGKey(0))
            noise = jax.ShapeDtypeStruct((batch, *noise.shape[1:]), noise.dtype)
            fields, offset = [], 0
            for s in jax.eval_shape(jax.vmap(act), theta, obs, z, noise):
                carrier = np.dtype(_carrier(s.dtype))
                size = int(np.prod(s.shape[1:], dtype=np.int64)) * carrier.itemsize // 4
                fields.append((np.dtype(s.dtype), tuple(s.shape[1:]), carrier, offset, size))
                offset += size

            def finish(record, penalty, lengths):
                parts = []
                for dtype, shape, carrier, start, size in fields:
                    words = record[..., start : start + size]
                    if carrier.itemsize > 4:
                        words = words.reshape(*words.shape[:-1], -1, carrier.itemsize // 4)
                    value = jax.lax.bitcast_convert_type(words, carrier).astype(dtype)
                    parts.append(value.reshape(*record.shape[:2], *shape))
                steps = jnp.arange(record.shape[1])[None, :]
                return (*parts, penalty, (steps < lengths[:, None]).astype(jnp.float32))

            return tuple(fields), jax.jit(finish)

        fns = (jax.jit(start), jax.jit(step), plan)
        self._cache[key] = fns
        return fns

    def _env_action(self, policy: Any) -> Callable | None:
        """The jitted map from a batch's stored actions to the environment's (``Policy.
        env_action``), or None where it is the identity (every policy but a squashed one)."""
        if type(policy).env_action is Policy.env_action:
            return None
        key = ("env_action", policy)
        if key not in self._cache:
            self._cache[key] = jax.jit(jax.vmap(policy.env_action))
        return self._cache[key]

    # --- the rollout ---------------------------------------------------------------------------

    def rollout_batch(
        self,
        keys: jax.Array,
        task: Task,
        theta: Any,
        z: jax.Array,
        owner: jax.Array | None = None,
    ) -> Trajectory:
        """B episodes, as ``offer.rollout.rollout_batch`` runs them for a JAX env (leading B)."""
        batch, horizon = int(keys.shape[0]), self.max_steps
        if not (isinstance(z, jax.Array) and z.dtype == jnp.float32):
            z = jnp.asarray(z, jnp.float32)
        if owner is None:
            owner = np.arange(batch)
        if z.shape[0] != batch or owner.shape[0] != batch:
            raise ConfigError(
                f"rollout_batch: keys, z and owner need one row per episode, got "
                f"{keys.shape}, {z.shape}, {owner.shape}"
            )
        start, step, plan = self._compiled(task.features, task.policy)
        to_env = self._env_action(task.policy)
        layout = tuple((x.shape[1:], str(x.dtype)) for x in jax.tree.leaves(theta))
        shapes = ("plan", batch, z.shape[1], jax.tree.structure(theta), layout, id(start))
        if shapes not in self._cache:
            self._cache[shapes] = plan(batch, z.shape[1], theta)
        fields, finish = self._cache[shapes]
        envs = self.vector_env(batch).envs
        key_reset, noise, theta_owned, values = start(keys, theta, z, owner)
        key_reset, values = jax.device_get((key_reset, values))
        seeds = _seeds(key_reset)
        zs = [_host_values(values, b) for b in range(batch)]
        raw_obs = [self.reset_one(env, seeds[b], zs[b]) for b, env in enumerate(envs)]
        obs = np.asarray(raw_obs, np.float32).reshape(batch, self.obs_size)
        width = fields[-1][3] + fields[-1][4]
        record = np.zeros((batch, horizon, width), np.uint32)
        penalty = np.zeros((batch, horizon), np.float32)
        lengths = np.full(batch, horizon, np.int32)  # steps taken, so mask = t < length
        discrete = hasattr(self.action_space, "n")
        offset = int(getattr(self.action_space, "start", 0)) if discrete else 0
        _, _, a_carrier, a_offset, a_size = fields[2]
        a_shape = () if discrete else tuple(self.action_space.shape)
        custom = self.penalty
        alive, everyone = np.arange(batch), range(batch)
        for t in range(horizon):
            packed = np.asarray(step(t, obs, theta_owned, z, noise))
            record[:, t] = packed
            if a_size == 1:  # one word per episode (an int32 or float32): a column, viewed
                action = packed[:, a_offset].view(a_carrier)
            else:
                action = packed[:, a_offset : a_offset + a_size].copy().view(a_carrier)
            if discrete:
                action = action.reshape(batch)
                actions = (action + offset if offset else action).tolist()
            else:
                if to_env is not None:  # a squashed policy: the stored u, the env gets a
                    action = np.asarray(to_env(action.reshape(batch, -1)))
                actions = action.reshape(batch, *a_shape).astype(self.action_space.dtype)
            full = alive.size == batch
            live = everyone if full else alive.tolist()
            rows = slice(None) if full else alive  # the running episodes' rows
            results = [envs[b].step(actions[b]) for b in live]
            new, reward, terminated, truncated, _ = zip(*results, strict=True)
            if custom is None:
                penalty[rows, t] = np.negative(reward)
            else:
                last = t + 1 == horizon
                penalty[rows, t] = [
                    self._penalty(
                        Step(
                            t,
                            zs[b],
                            envs[b],
                            raw_obs[b],
                            actions[b],
                            r,
                            o,
                            te,
                            tr,
                            i,
                            bool(te or tr or last),
                        )
                    )
                    for b, (o, r, te, tr, i) in zip(live, results, strict=True)
                ]
                for b, o in zip(live, new, strict=True):
                    raw_obs[b] = o
            obs = obs.copy()  # the array handed to the step above is left as it was
            obs[rows] = np.array(new).reshape(alive.size, self.obs_size)  # cast on assignment
            if any(terminated) or any(truncated):
                done = np.logical_or(terminated, truncated)
                lengths[alive[done]] = t + 1
                alive = alive[~done]
                if alive.size == 0:
                    break
        idx, val, action, dist, penalty, mask = finish(record, penalty, lengths)
        return Trajectory(idx, val, action, dist, penalty, mask, z)

    def _penalty(self, step: Step) -> float:
        try:
            return float(self.penalty(step))
        except Exception as err:  # noqa: BLE001 - reported on one line with the variables
            raise ConfigError(
                f"{self.label}: penalty {_name(self.penalty)} raised {first_line(err)} "
                f"for z = {step.z}"
            ) from err


@dataclass(frozen=True)
class _TaskView:
    """What ``episode_noise`` reads of a task (its policy), hashable for jit."""

    policy: Any


def _factory(env_id_or_factory: Any) -> tuple[Callable[[], Any], str]:
    import gymnasium

    if isinstance(env_id_or_factory, str):
        env_id = env_id_or_factory

        def make() -> Any:
            return gymnasium.make(env_id)

        return make, env_id
    if isinstance(env_id_or_factory, gymnasium.Env):
        raise ConfigError(
            f"pass a Gymnasium id or a zero-argument factory, not an env instance "
            f"({type(env_id_or_factory).__name__}): e.g. lambda: MyEnv()"
        )
    if not callable(env_id_or_factory):
        raise ConfigError(
            f"expected a Gymnasium id or a zero-argument factory, got {env_id_or_factory!r}"
        )
    return env_id_or_factory, _name(env_id_or_factory)


def _probe(factory: Callable[[], Any], label: str, is_id: bool) -> Any:
    """One env from the factory, with a clear error if it cannot be made or is not an Env."""
    import gymnasium

    try:
        env = factory()
    except gymnasium.error.UnregisteredEnv as err:
        raise ConfigError(f"Gymnasium has no environment {label!r} ({first_line(err)})") from None
    except gymnasium.error.Error as err:
        raise ConfigError(f"Gymnasium could not make {label!r}: {first_line(err)}") from None
    except Exception as err:
        if is_id:
            raise ConfigError(f"Gymnasium could not make {label!r}: {first_line(err)}") from err
        raise ConfigError(f"the env factory {label} raised {first_line(err)}") from err
    if not isinstance(env, gymnasium.Env):
        raise ConfigError(
            f"the env factory {label} returned {type(env).__name__}, not a gymnasium.Env"
        )
    return env


def _observation_bounds(space: Any) -> tuple[np.ndarray, np.ndarray]:
    from gymnasium import spaces

    if isinstance(space, spaces.Box):
        return np.asarray(space.low, np.float64), np.asarray(space.high, np.float64)
    if isinstance(space, spaces.Discrete):
        start = float(space.start)
        return np.array([start]), np.array([start + float(space.n) - 1.0])
    raise ConfigError(
        f"observation space {space} is not a Box or Discrete; wrap the env to give one "
        "(e.g. gymnasium.wrappers.FlattenObservation)"
    )


def _default_features(space: Any, copies: int) -> Any:
    """Box: as for gymnax (tile coding or dense); Discrete: one-hot, one tile per state (tiles
    of width 1 centred on the states, so rounding cannot move a state to its neighbour's)."""
    from gymnasium import spaces

    if isinstance(space, spaces.Discrete):
        start, n = float(space.start), int(space.n)
        return TileCoding((start - 0.5,), (start + n - 0.5,), tiles=n, tilings=1, copies=copies)
    low, high = _observation_bounds(space)
    return default_features(low, high, copies)


def make_task(
    env_id_or_factory: Any,
    envvars: Product,
    apply: Callable[[Any, dict[str, Any]], Any],
    penalty: Callable[[Step], float] | None = None,
    *,
    observe: tuple[str, ...] = (),
    features: Any = None,
    policy: Any = None,
    max_steps: int | None = None,
    name: str | None = None,
    defaults: Any = None,
    learner_defaults: Any = None,
    description: str = "",
) -> Task:
    """A Task over a Gymnasium env: an id for ``gymnasium.make`` or a zero-argument factory.

    ``observe`` names discrete variables the policy may see (appended to the observation as one
    joint index; default features then keep a copy of the weights per joint value). Default
    features: tile coding over a Box observation space's bounds where they are finite, else
    dense normalised features; one-hot for a Discrete one. Default policy: linear softmax for
    Discrete actions, linear Gaussian for a 1-D Box. ``max_steps`` defaults to the env spec's
    ``max_episode_steps``. The env and ``apply`` are tried once here (one reset), so mistakes
    show now as a ``ConfigError``. See the module docstring for how episodes are run.
    """
    if not isinstance(envvars, Product):
        raise ConfigError(f"envvars must be an offer.envvars.Product, got {type(envvars)}")
    if not callable(apply):
        raise ConfigError(f"apply must be a function (env, z) -> None, got {apply!r}")
    if penalty is not None and not callable(penalty):
        raise ConfigError(f"penalty must be a function of a Step, got {penalty!r}")
    factory, label = _factory(env_id_or_factory)
    env = _probe(factory, label, isinstance(env_id_or_factory, str))
    try:
        if max_steps is None:
            spec = getattr(env, "spec", None)
            max_steps = getattr(spec, "max_episode_steps", None)
            if max_steps is None:
                raise ConfigError(
                    f"cannot find max_steps for {label}: its spec has no max_episode_steps; "
                    "pass max_steps="
                )
        if isinstance(max_steps, bool) or not isinstance(max_steps, int | np.integer):
            raise ConfigError(f"max_steps must be an int >= 1, got {max_steps!r}")
        if max_steps < 1:
            raise ConfigError(f"max_steps must be an int >= 1, got {max_steps}")
        observe = tuple(observe)
        copies = check_observed(envvars, observe)
        obs_space, action_space = env.observation_space, env.action_space
        if features is None and isinstance(policy, MLP):  # a network reads the raw observation
            size = int(np.prod(obs_space.shape)) + (1 if observe else 0)
            features = Raw(size)
        elif features is None:
            with np.errstate(invalid="ignore"):  # inf + -inf in unbounded entries: ignored
                features = _default_features(obs_space, copies)
        if policy is None:
            policy = default_policy(features.dim, action_space)
        if features.dim != policy.dim:
            raise ConfigError(f"features have dim {features.dim} but the policy {policy.dim}")
        n_actions = int(action_space.n) if hasattr(action_space, "n") else None
        if n_actions is not None and getattr(policy, "n_actions", n_actions) != n_actions:
            raise ConfigError(
                f"the policy has {policy.n_actions} actions but the env's space {action_space}"
            )
        low, _ = _observation_bounds(obs_space)
        wrapped = GymnasiumEnv(
            factory, envvars, apply, penalty, observe, int(max_steps), action_space, low.size, label
        )
        z = jax.device_get(envvars.unflatten(envvars.sample_p(jax.random.PRNGKey(0))))
        z = _host_values({k: np.asarray(v)[None] for k, v in z.items()}, 0)
        obs = np.asarray(wrapped.reset_one(env, 0, z), np.float32).reshape(-1)
        if obs.size != low.size:
            raise ConfigError(
                f"{label}: reset gave an observation of {obs.size} entries, but its space "
                f"{obs_space} has {low.size}"
            )
        width = obs.size + (1 if observe else 0)
        try:
            jax.eval_shape(features, jax.ShapeDtypeStruct((width,), jnp.float32))
        except Exception as err:  # noqa: BLE001 - reported on one line
            raise ConfigError(
                f"{label}: features(obs) failed for obs of shape ({width},): {first_line(err)}"
            ) from None
    finally:
        env.close()
    extra = {} if defaults is None else {"defaults": defaults}
    if learner_defaults:  # a learner's fields on this task (``Task.learner_defaults``)
        extra["learner_defaults"] = learner_defaults
    return Task(
        name=name or f"gymnasium:{label}",
        env=wrapped,
        envvars=envvars,
        features=features,
        policy=policy,
        description=description or f"Gymnasium {label} with environment variables {envvars}",
        **extra,
    )
