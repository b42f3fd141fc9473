"""A Gaussian policy with a learned, state-independent log std (PPO's, as in PureJaxRL and brax).

``LearnedStd(inner)`` keeps ``inner``'s mean action and replaces its fixed sigma by a parameter
``log_std`` per action dimension, starting at the inner policy's own: params are
``{"mean": inner's params, "log_std": (A,)}``. The action is mean + exp(log_std) eps with the
inner policy's standard normal noise, so at the start it acts exactly as ``inner`` does. The
score of log_std is ((a - mu)^2 / sigma^2 - 1) per dimension (tests/test_ppo.py).
``with_learned_std`` wraps the Gaussian policies the package has (linear, MLP, residual, and a
squashed one's inner policy) and leaves discrete ones as they are.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import jax
import jax.numpy as jnp

from offer.errors import InputError
from offer.policies.base import Params, Policy
from offer.policies.linear import LinearGaussian
from offer.policies.mlp import MLP
from offer.policies.residual import Residual
from offer.policies.squashed import Squashed

LOG_2PI = math.log(2 * math.pi)


@dataclass(frozen=True)
class LearnedStd(Policy):
    """N(inner's mean, diag exp(log_std)^2) with log_std learned, from ``log_std0``."""

    inner: Policy
    log_std0: tuple[float, ...]

    @property
    def dim(self) -> int:
        """The inner policy's number of features."""
        return self.inner.dim

    @property
    def n_actions(self) -> int:
        """The number of action dimensions."""
        return self.inner.n_actions

    def init(self, key: jax.Array) -> Params:
        """The inner policy's parameters and log_std0."""
        return {"mean": self.inner.init(key), "log_std": jnp.asarray(self.log_std0, jnp.float32)}

    def mean(self, params: Params, idx: jax.Array, val: jax.Array) -> jax.Array:
        """The inner policy's mean action (what its ``act`` returns as the distribution)."""
        return self.inner.act(params["mean"], idx, val, jnp.zeros((self.n_actions,)))[1]

    def noise(self, key: jax.Array, steps: int) -> jax.Array:
        """The inner policy's standard normal noise."""
        return self.inner.noise(key, steps)

    def act(self, params: Params, idx: jax.Array, val: jax.Array, eps: jax.Array):
        """a = mean + exp(log_std) eps; returns the action and the mean."""
        mu = self.mean(params, idx, val)
        return mu + jnp.exp(params["log_std"]) * eps, mu

    def log_prob(self, params: Params, idx: jax.Array, val: jax.Array, action: jax.Array):
        """log N(a; mean, diag exp(log_std)^2)."""
        log_std = params["log_std"]
        z = (action - self.mean(params, idx, val)) * jnp.exp(-log_std)
        return jnp.sum(-0.5 * z**2 - log_std - 0.5 * LOG_2PI)

    def entropy(self, params: Params) -> jax.Array:
        """The Gaussian's entropy, the same at every state: sum(log_std) + A (1 + log 2 pi) / 2."""
        return jnp.sum(params["log_std"]) + 0.5 * self.n_actions * (1.0 + LOG_2PI)

    def update(self, params: Params, trajs: Any) -> Params:
        """The inner policy's statistics (an MLP's input normalisation)."""
        return {**params, "mean": self.inner.update(params["mean"], trajs)}

    def explored(self, params: Params) -> Params:
        """The inner policy's learned leaves, and log_std."""
        return {"mean": self.inner.explored(params["mean"]), "log_std": True}

    def describe(self) -> dict[str, Any]:
        """The inner policy, and the learned log std's start."""
        return {"kind": "learned-std", "inner": self.inner.describe(), "log_std0": self.log_std0}


def fixed_log_std(policy: Policy) -> tuple[float, ...] | None:
    """The fixed log std per action dimension of a Gaussian policy the package has, or None."""
    n = policy.n_actions
    if isinstance(policy, LinearGaussian):
        return (math.log(policy.sigma),) * n
    if isinstance(policy, Residual):
        return (math.log(policy.linear.sigma),) * n
    if isinstance(policy, MLP) and not policy.discrete and not policy.actions.learn_std:
        return (float(policy.actions.log_std),) * n
    return None


def with_learned_std(policy: Policy) -> Policy:
    """``policy`` with its Gaussian's log std learned (``LearnedStd``); a discrete policy, or an
    MLP that learns its own log std, as it is; a squashed one with its inner policy wrapped."""
    if policy.discrete or isinstance(policy, LearnedStd):
        return policy
    if isinstance(policy, MLP) and policy.actions.learn_std:
        return policy
    if isinstance(policy, Squashed):
        return replace(policy, inner=with_learned_std(policy.inner))
    log_std = fixed_log_std(policy)
    if log_std is None:
        raise InputError(
            f"a learned log std needs a Gaussian policy of mean + sigma * eps (LinearGaussian, "
            f"MLP, Residual or Squashed of one); {type(policy).__name__} is not one"
        )
    return LearnedStd(policy, log_std)
