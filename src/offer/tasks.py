"""The paper's tasks: an environment, its environment variables, features, policy, defaults."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from importlib.metadata import entry_points
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from offer.config import Config, ConfigError
from offer.envs import MountainCar
from offer.envs.helicopter import BASELINE_GAINS, Gust, Helicopter, HelicopterParams
from offer.envs.robot_arm import RobotArm, RobotArmParams
from offer.envvars import Bernoulli, Normal, Product
from offer.features import Linear, ModulatedTileCoding, Raw, TileCoding
from offer.policies import MLP, Discrete, Gaussian, LinearGaussian, LinearSoftmax, Policy


class TaskError(ConfigError):
    """A task whose parts do not fit together; the message names the part and the shape."""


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

    def __post_init__(self) -> None:
        validate(self)

    def with_p(self, **p: float) -> Task:
        """The same task with some true probabilities of environment variables replaced."""
        return replace(self, envvars=self.envvars.with_p(**p))


def first_line(err: BaseException) -> str:
    """The type and first line of an error's message."""
    text = str(err).strip().splitlines()
    return f"{type(err).__name__}: {text[0] if text else ''}".rstrip(": ")


def _shape(tree: Any) -> str:
    return str(jax.tree.map(lambda x: tuple(x.shape), tree))


def _spec(tree: Any) -> str:
    return str(jax.tree.map(lambda x: f"{x.dtype}{list(x.shape)}", tree))


def validate(task: Task) -> None:
    """Check a task's environment, variables, features and policy fit; raise ``TaskError``.

    The environment protocol (``offer/envs/__init__.py``): ``max_steps`` (int >= 1),
    ``reset(key, z) -> state`` with a boolean ``state.done``, ``observation(state) -> obs``
    (a float vector), ``step(key, state, action) -> (state, penalty, done)`` with the state's
    structure unchanged and scalar penalty and done.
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
    if getattr(env, "host", False):
        if not callable(getattr(env, "rollout_batch", None)):
            raise TaskError(f"{where}: a host environment needs a rollout_batch method")
        return  # a host (Gymnasium) environment checks itself when it is built
    missing = [m for m in ("reset", "step", "observation") if not callable(getattr(env, m, None))]
    if missing:
        raise TaskError(f"{where}: the environment has no method(s) {', '.join(missing)}")
    key = jax.random.PRNGKey(0)
    z = jax.ShapeDtypeStruct((ev.size,), jnp.float32)

    def attempt(what: str, fn, *args):
        try:
            return jax.eval_shape(fn, *args)
        except Exception as err:  # noqa: BLE001 - any failure is reported on one line
            raise TaskError(f"{where}: {what} failed: {first_line(err)}") from None

    state = attempt(f"env.reset(key, z) with z of shape ({ev.size},)", env.reset, key, z)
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
    if getattr(env, "host", False):
        return int(env.obs_size) + (1 if env.observe else 0)
    z = jax.ShapeDtypeStruct((task.envvars.size,), jnp.float32)
    state = jax.eval_shape(env.reset, jax.random.PRNGKey(0), z)
    return int(jax.eval_shape(env.observation, state).shape[0])


def with_mlp(
    task: Task,
    hidden: tuple[int, ...] = (64, 64),
    activation: str = "tanh",
    normalize: bool = True,
    log_std: float | None = None,
    learn_std: bool = False,
    use_bias: bool = True,
) -> Task:
    """The task with an MLP policy on its raw observations (``features.Raw``) in place of its
    policy: a softmax over the same actions, or a Gaussian over the same action dimensions
    whose log-std defaults to that of the task's Gaussian (its sigma's log, else -0.5)."""
    old, where = task.policy, f"task {task.name!r}"
    if isinstance(old, LinearSoftmax) or (isinstance(old, MLP) and old.discrete):
        if log_std is not None or learn_std:
            raise TaskError(f"{where}: log_std and learn_std are for continuous actions only")
        actions: Discrete | Gaussian = Discrete(old.n_actions)
    elif isinstance(old, LinearGaussian | MLP):
        if log_std is None:
            log_std = old.actions.log_std if isinstance(old, MLP) else float(np.log(old.sigma))
        actions = Gaussian(old.n_actions, float(log_std), bool(learn_std))
    else:
        raise TaskError(
            f"{where}: with_mlp replaces a linear or MLP policy (it takes the action type from "
            f"it), not a {type(old).__name__}; build the MLP yourself: offer.policies.MLP"
        )
    n = observation_size(task)
    try:
        policy = MLP(n, actions, tuple(hidden), activation, bool(normalize), bool(use_bias))
    except (TypeError, ValueError) as err:
        raise TaskError(f"{where}: {err}") from None
    shape = "x".join(map(str, policy.hidden)) or "no hidden layer"
    return replace(
        task,
        features=Raw(n),
        policy=policy,
        description=f"{task.description} [policy: MLP {shape} on the raw observations]",
    )


def with_policy(task: Task, spec: dict[str, Any]) -> Task:
    """The task with the policy a record describes (``Policy.describe()``), e.g. an MLP put in
    place by ``offer run --policy mlp``; the task itself when its policy is that one."""
    if task.policy.describe() == spec:
        return task
    if not isinstance(spec, dict) or spec.get("kind") != "mlp":
        raise TaskError(
            f"task {task.name!r} now has the policy {task.policy.describe()}, not the recorded "
            f"{spec}"
        )
    return with_mlp(task, **mlp_fields(spec))


MLP_DEFAULTS = {"hidden": (64, 64), "activation": "tanh", "normalize": True, "use_bias": True}


def mlp_fields(spec: dict[str, Any]) -> dict[str, Any]:
    """``with_mlp``'s arguments from an MLP's ``describe()`` (missing fields: the defaults)."""
    if not isinstance(spec, dict) or not isinstance(spec.get("actions", {}), dict):
        raise TaskError(f"a recorded policy must be a table of an MLP's fields, got {spec!r}")
    unknown = set(spec) - {*MLP_DEFAULTS, "kind", "obs_dim", "actions"}
    if unknown:
        raise TaskError(f"unknown field(s) of the recorded policy: {', '.join(sorted(unknown))}")
    fields = {k: spec.get(k, v) for k, v in MLP_DEFAULTS.items()}
    if not isinstance(fields["hidden"], list | tuple):
        raise TaskError(f"the recorded policy's hidden must be a list of widths, got {spec}")
    actions = spec.get("actions", {})
    return {
        **fields,
        "hidden": tuple(fields["hidden"]),
        "log_std": actions.get("log_std"),
        "learn_std": actions.get("learn_std", False),
    }


def _mountain_car(aliased: bool) -> Task:
    """Mountain car with a rare event; aliased tasks share features across events."""
    features = TileCoding(
        low=(-1.2, -0.07), high=(0.6, 0.07), tiles=6, tilings=4, copies=1 if aliased else 2
    )
    name = "mountain-car-aliased" if aliased else "mountain-car-unaliased"
    how = (
        "one tile coding shared by both events, flag unobserved"
        if aliased
        else "the flag is observed and the tile coding is duplicated per event"
    )
    return Task(
        name=name,
        env=MountainCar(observe_event=not aliased),
        envvars=Product(rare=Bernoulli(0.01, labels=("normal", "rare"))),
        features=features,
        policy=LinearSoftmax(features.dim, 3),
        description=f"Figure 1{'b' if aliased else 'a'}: mountain car, P(rare)=0.01, {how}",
    )


def _mountain_car_4feature() -> Task:
    """Figure 1c: two triggers that make the rare event together, slippery and jittery."""
    features = TileCoding(low=(-1.2, -0.07), high=(0.6, 0.07), tiles=6, tilings=4, copies=2)
    return Task(
        name="mountain-car-4feature",
        env=MountainCar(observe_event=True, rare_from=(0, 1), slippery_from=2, jittery_from=3),
        envvars=Product(
            trigger_a=Bernoulli(0.1),
            trigger_b=Bernoulli(0.1),
            slippery=Bernoulli(0.2),
            jittery=Bernoulli(0.2),
        ),
        features=features,
        policy=LinearSoftmax(features.dim, 3),
        description="Figure 1c: mountain car, rare event iff both triggers (0.1 each, so P=0.01),"
        " slippery (0.2: weaker engine) and jittery (0.2: noisy velocity); rare flag observed",
    )


def _robot_arm() -> Task:
    """Figure 1d: a three-joint arm; the wall is usually far, near with probability 0.02.

    Faithful defaults (the paper does not give the arm's features; q_min is ours). Recommended
    where the paper is silent (docs/robot-arm/README.md, 48 runs each): 8 of OFFER's 48 runs
    learn the near wall and lose it (shared tile weights, saturated actions); separate far and
    near features (``ModulatedTileCoding(shared=False)``) or a floor ``q_min = 0.2`` on P(near)
    leave 1 lost run, at no cost on the far wall.
    """
    pr = RobotArmParams()
    tiling = TileCoding(low=pr.low, high=pr.high, tiles=5, tilings=4)
    features = ModulatedTileCoding(tiling, mod_index=3, mod_low=pr.wall_near, mod_high=pr.wall_far)
    return Task(
        name="robot-arm",
        env=RobotArm(pr),
        envvars=Product(near=Bernoulli(0.02, labels=("far", "near"))),
        features=features,
        policy=LinearGaussian(features.dim, 3, sigma=0.2),
        description="Figure 1d: 3-joint arm reaching a target; the wall is near (x=1.2, in the"
        " way of the direct swing) with probability 0.02, else far; penalty distance, 2000 on a"
        " hit",
    )


def _robot_arm_continuous() -> Task:
    """Beyond the paper: the wall's position is N(3.0, 0.6^2), whose thin tail nears the arm."""
    task = _robot_arm()
    return replace(
        task,
        name="robot-arm-continuous",
        env=RobotArm(task.env.params, wall_from="position"),
        envvars=Product(wall=Normal(3.0, 0.6)),
        description="beyond the paper: the arm with the wall at x ~ N(3.0, 0.6^2), so P(x < 1.5)"
        " = 0.6%; the proposal is a Normal with learned mean and std",
    )


HOVER_STEPS = 600  # 60 s of flight: the competition's 6000 would cost 10x the compute per run
HOVER_WIND_STD = 0.2  # 2008 wind parameters ~ N(0, 0.2^2) per axis: 1 m/s std, 5 m/s at 5 std
HOVER_SIGMA = 0.02  # the policy's exploration noise on each of the four controls in [-1, 1]
# the largest of 0.01, 0.003, 0.001 at which neither OFFER's nor PG's median run diverged on
# helicopter-gust (16 runs, 10,000 episodes, seed 0; docs/helicopter/README.md); at 0.05 both do
HOVER_ALPHA = 0.001
GUST = Gust(speed=15.0, duration=4.0, earliest=5.0, latest=45.0)


def _helicopter(gust: bool) -> Task:
    """Beyond the paper: hovering in a random static wind, with (``gust``) a rare 1-cos gust."""
    features = Linear(center=(0.0,) * 12, scale=(1.0,) * 12)
    envvars = {"wind": Normal(0.0, HOVER_WIND_STD, shape=(2,), cells=1)}
    if gust:
        envvars["gust"] = Bernoulli(0.01, labels=("calm", "gust"))
    what = (
        f"; with probability 0.01 a {GUST.speed:g} m/s 1-cos gust of {GUST.duration:g} s from"
        f" a random direction at a random moment in [{GUST.earliest:g}, {GUST.latest:g}] s"
        if gust
        else ""
    )
    return Task(
        name="helicopter-gust" if gust else "helicopter-hover",
        env=Helicopter(HelicopterParams(max_steps=HOVER_STEPS), GUST if gust else None),
        envvars=Product(**envvars),
        features=features,
        policy=LinearGaussian(features.dim, 4, sigma=HOVER_SIGMA, initial=BASELINE_GAINS),
        defaults=Config(alpha=HOVER_ALPHA, eval_every=500),
        description=f"beyond the paper: XCell Tempest hovering for {HOVER_STEPS // 10} s in a"
        f" static wind ~ N(0, {5 * HOVER_WIND_STD:g} m/s) per axis{what}; linear Gaussian"
        " policy on the 12 observations and a bias, from the competition's baseline controller",
    )


_REGISTRY = {
    "mountain-car-unaliased": lambda: _mountain_car(aliased=False),
    "mountain-car-aliased": lambda: _mountain_car(aliased=True),
    "mountain-car-4feature": _mountain_car_4feature,
    "robot-arm": _robot_arm,
    "robot-arm-continuous": _robot_arm_continuous,
    "helicopter-hover": lambda: _helicopter(gust=False),
    "helicopter-gust": lambda: _helicopter(gust=True),
}


ENTRY_POINTS = "offer.tasks"


def registered() -> dict[str, Any]:
    """Tasks that installed packages register in the ``offer.tasks`` entry-point group."""
    return {ep.name: ep for ep in entry_points(group=ENTRY_POINTS) if ep.name not in _REGISTRY}


def tasks() -> list[str]:
    """Names of the built-in tasks, then those registered by installed packages."""
    return list(_REGISTRY) + sorted(registered())


def make(name: str) -> Task:
    """The built-in or registered task called ``name``."""
    if name in _REGISTRY:
        return _REGISTRY[name]()
    found = registered().get(name)
    if found is None:
        raise TaskError(
            f"unknown task {name!r}; choose from {', '.join(tasks())}, or give "
            "path/to/file.py:function or module:function"
        )
    from offer.loading import task_from

    return task_from(found.load, f"entry point {name} ({found.value})")
