"""The learners: how a weighted batch of episodes becomes a policy step, and the table of them.

Two axes are kept apart (docs/design.md s.12): the *sampler* (``core/algorithm.py``: where z
comes from and each episode's weight) and the *learner* (this module's ``Learner``: which
parameters each episode follows, and the step from the episodes and their weights). A learner
never looks at how z was drawn, only at the weights, so every sampler works with every learner.
The learners themselves live in ``offer.learners`` (one module each), registered in this module's
``Registry`` as the algorithms are in theirs.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any, NamedTuple, Protocol

import jax
import jax.numpy as jnp

from offer.core.registry import Registry
from offer.policies import Params, Policy


class Step(NamedTuple):
    """A learner's step on one run's batch: the new parameters and states, and for Alg. 5 and
    the weights' diagnostics one entry per draw of z: its z, its weight and ||g||^2 of its
    gradient estimate without the weight (g_raw; a pair's summand under PGPE)."""

    theta: Params
    primary: Any
    critic: Any
    z: jax.Array
    w: jax.Array
    g_sqnorm: jax.Array


@dataclass(frozen=True)
class Learning:
    """A learner's pure functions for one task and config (``Learner.build``).

    A run's batch is its draws' episodes in order, draw-major (``Learner.spread`` per draw).
    ``explore(theta, primary, keys)`` gives every episode of one run its own parameters (a
    leading axis on every leaf), or is None when every episode follows theta.
    ``learn(theta, primary, critic, trajs, w, keys)`` is the step on one run's batch of
    trajectories with the sampler's weights w and the episodes' keys.
    """

    init: Callable[[Params], tuple[Any, Any]]  # theta -> the primary's and the critic's state
    explore: Callable[[Params, Any, jax.Array], Params] | None
    learn: Callable[[Params, Any, Any, Any, jax.Array, jax.Array], Step]  # trajs: a Trajectory


class Learner(Protocol):
    """One learner (see the module doc): a name, and its functions for a task and config."""

    name: str
    spread: int  # episodes per draw of z, sharing z and the episode's keys (PGPE's pairs: 2)
    defaults: dict[str, Any]  # fields the learner sets when chosen (PGPE's pairs per step)
    batched: bool  # an iteration is a batch of episodes by design: a task's budget converts

    def policy(self, policy: Policy) -> Policy:
        """The policy this learner trains from the task's (PPO's learns a Gaussian's log std)."""
        ...

    def build(self, task: Any, config: Any) -> Learning:
        """The learner's pure functions on ``task`` (a Task whose policy is ``policy``'s)
        under ``config`` (a Config)."""
        ...


def weighted_mean(w: jax.Array, trees: Params) -> Params:
    """mean_j w_j x_j over the leading axis of every leaf (Alg. 4 lines 7-8)."""
    return jax.tree.map(lambda x: jnp.mean(w.reshape(-1, *[1] * (x.ndim - 1)) * x, axis=0), trees)


def squared_norms(trees: Params) -> jax.Array:
    """||g_j||^2 of each trajectory's gradient (a leading axis on every leaf), for Alg. 5."""
    leaves = jax.tree.leaves(trees)
    return sum(jnp.sum(x**2, axis=tuple(range(1, x.ndim))) for x in leaves)


LEARNERS: Registry[Learner] = Registry("offer.learners")
register = LEARNERS.register  # ``Config.learner`` selects a learner by its name
learners = LEARNERS.names
get_learner = LEARNERS.get


def trained_task(task: Any, learner: str) -> Any:
    """``task`` (a Task) as the learner called ``learner`` trains it: with the learner's policy
    (PPO's learned log std), or ``task`` itself. Training, evaluation and saved policies use it."""
    policy = get_learner(learner).policy(task.policy)
    return task if policy is task.policy else dataclasses.replace(task, policy=policy)


def episodes_per_iteration(config: Any) -> int:
    """Episodes one iteration of Alg. 3 rolls out per run: ``batch_size`` draws x the spread."""
    return config.batch_size * get_learner(config.learner).spread


BUDGET = ("episodes", "eval_every")  # the fields a batched learner's switch converts


def with_learner(
    config: Any, explicit: Iterable[str] = (), task: Mapping[str, Mapping[str, Any]] | None = None
) -> Any:
    """``config`` (a Config whose ``learner`` is set) with the learner's ``defaults``, then the
    task's own for it (``task``: a Task's ``learner_defaults``), on every field not in
    ``explicit``; for a batched learner, ``episodes`` and ``eval_every`` not in ``explicit`` then
    count episodes of the task's budget, so each is divided by the episodes per iteration (at
    least 1): ``offer run helicopter-gust --set learner=pgpe`` trains its 10,000 episodes
    whatever the pairs per step. Nothing changes for the paper's learner."""
    learner, explicit = get_learner(config.learner), set(explicit)
    chosen = {**learner.defaults, **(task or {}).get(config.learner, {})}
    config = config.replace(**{k: v for k, v in chosen.items() if k not in explicit})
    if not learner.batched:
        return config
    per = episodes_per_iteration(config)
    return config.replace(
        **{name: max(1, getattr(config, name) // per) for name in BUDGET if name not in explicit}
    )
