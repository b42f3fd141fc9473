"""A Gaussian policy's actions squashed into the environment's bounds by tanh.

The stored action is the Gaussian sample u (``act``); the environment receives
a = low + (high - low) (tanh(u) + 1) / 2 (``env_action``). The density of a is the Gaussian's
at u times the Jacobian |da/du|^-1 (``log_prob``); the Jacobian does not depend on theta, so
every gradient and curvature of Alg. 4 is the inner Gaussian's at u, and stays finite however
far the mean is outside the bounds (an action computed back from a saturated a would not).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from offer.errors import InputError
from offer.policies.base import Params, Policy


def log_tanh_jacobian(u: jax.Array) -> jax.Array:
    """log(1 - tanh(u)^2) = 2 (log 2 - u - softplus(-2u)), finite for any u."""
    return 2.0 * (jnp.log(2.0) - u - jax.nn.softplus(-2.0 * u))


@dataclass(frozen=True)
class Squashed(Policy):
    """``inner`` (a Gaussian policy) with its actions squashed into [low, high] per dimension."""

    inner: Policy
    low: tuple[float, ...]
    high: tuple[float, ...]

    def __post_init__(self) -> None:
        if self.inner.discrete:
            raise InputError("a squashed policy needs continuous (Gaussian) actions")
        low, high = np.asarray(self.low, float), np.asarray(self.high, float)
        n = self.inner.n_actions
        if low.shape != (n,) or high.shape != (n,):
            raise InputError(f"low and high need {n} entries (one per action), got {low}, {high}")
        if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high)) and np.all(low < high)):
            raise InputError(f"squashing needs finite bounds with low < high, got {low}, {high}")
        object.__setattr__(self, "low", tuple(map(float, low)))
        object.__setattr__(self, "high", tuple(map(float, high)))

    @property
    def dim(self) -> int:
        """The inner policy's number of features."""
        return self.inner.dim

    @property
    def n_actions(self) -> int:
        """The number of action dimensions."""
        return self.inner.n_actions

    @property
    def exact_hessian(self) -> bool:  # type: ignore[override]
        """Whether the inner policy has a closed-form Hessian diagonal."""
        return self.inner.exact_hessian

    def _half_width(self) -> jax.Array:
        return (jnp.asarray(self.high) - jnp.asarray(self.low)) / 2.0

    def init(self, key: jax.Array) -> Params:
        """The inner policy's initial parameters."""
        return self.inner.init(key)

    def noise(self, key: jax.Array, steps: int) -> jax.Array:
        """The inner policy's noise."""
        return self.inner.noise(key, steps)

    def act(self, params: Params, idx: jax.Array, val: jax.Array, noise: jax.Array):
        """The Gaussian sample u (what a trajectory stores) and the Gaussian's mean."""
        return self.inner.act(params, idx, val, noise)

    def env_action(self, action: jax.Array) -> jax.Array:
        """a = low + (high - low) (tanh(u) + 1) / 2."""
        return jnp.asarray(self.low) + self._half_width() * (jnp.tanh(action) + 1.0)

    def log_prob(self, params: Params, idx: jax.Array, val: jax.Array, action: jax.Array):
        """log density of a = env_action(u): the Gaussian's log pi(u|s) - sum log |da/du|."""
        jacobian = jnp.sum(jnp.log(self._half_width()) + log_tanh_jacobian(action))
        return self.inner.log_prob(params, idx, val, action) - jacobian

    def score(self, params: Params, traj: Any, coef: jax.Array) -> Params:
        """The inner policy's score at the stored u (the Jacobian has no theta)."""
        return self.inner.score(params, traj, coef)

    def fisher(self, params: Params, traj: Any, coef: jax.Array) -> Params:
        """The inner policy's Fisher curvature at the stored u."""
        return self.inner.fisher(params, traj, coef)

    def score_and_fisher(
        self, params: Params, traj: Any, coef_g: jax.Array, coef_h: jax.Array
    ) -> tuple[Params, Params]:
        """The inner policy's score and Fisher curvature at the stored u."""
        return self.inner.score_and_fisher(params, traj, coef_g, coef_h)

    def hessian(self, params: Params, traj: Any, coef: jax.Array) -> Params:
        """The inner policy's Hessian diagonal at the stored u."""
        return self.inner.hessian(params, traj, coef)

    def explored(self, params: Params) -> Params:
        """The inner policy's learned leaves."""
        return self.inner.explored(params)

    def update(self, params: Params, trajs: Any) -> Params:
        """The inner policy's statistics."""
        return self.inner.update(params, trajs)

    def describe(self) -> dict[str, Any]:
        """The bounds and the inner policy, for config.json."""
        return {
            "kind": "squashed",
            "low": list(self.low),
            "high": list(self.high),
            "policy": self.inner.describe(),
        }
