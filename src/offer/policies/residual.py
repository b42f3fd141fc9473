"""A linear Gaussian controller plus a learned residual network: gentle and firm where needed.

The mean action is theta^T phi(s) + network(s), the Gaussian's noise the linear policy's sigma.
The network's output layer starts at zero, so learning starts from the linear controller
exactly (a known controller's gains, such as the helicopter's baseline), and the network can
add what no linear controller has: a response that depends on the state nonlinearly. Both
parts learn; gradients and the Fisher curvature come from autodiff (``Policy``'s defaults).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp

from offer.errors import InputError
from offer.policies.base import Params, Policy
from offer.policies.linear import LinearGaussian
from offer.policies.mlp import MLP


@dataclass(frozen=True)
class Residual(Policy):
    """N(theta^T phi(s) + network(s), sigma^2 I) with ``linear``'s theta and sigma; the network
    (Gaussian actions, reading the same features) contributes its output only."""

    linear: LinearGaussian
    network: MLP

    def __post_init__(self) -> None:
        if not isinstance(self.linear, LinearGaussian):
            raise InputError(f"linear must be a LinearGaussian, got {type(self.linear).__name__}")
        if not isinstance(self.network, MLP) or self.network.discrete:
            raise InputError("network must be an MLP with Gaussian actions")
        if (self.network.obs_dim, self.network.n_actions) != (
            self.linear.dim,
            self.linear.n_actions,
        ):
            raise InputError(
                f"the network reads {self.network.obs_dim} inputs and gives "
                f"{self.network.n_actions} actions; the linear policy has {self.linear.dim} "
                f"features and {self.linear.n_actions} actions"
            )

    @property
    def dim(self) -> int:
        """The number of features both parts read."""
        return self.linear.dim

    @property
    def n_actions(self) -> int:
        """The number of action dimensions."""
        return self.linear.n_actions

    def init(self, key: jax.Array) -> Params:
        """The linear policy's theta, and the network with its output layer at zero."""
        net = self.network.init(key)
        net["net"]["out"] = jax.tree.map(jnp.zeros_like, net["net"]["out"])
        return {"linear": self.linear.init(key), "network": net}

    def mean(self, params: Params, idx: jax.Array, val: jax.Array) -> jax.Array:
        """theta^T phi(s) + network(s)."""
        linear = self.linear.mean(params["linear"], idx, val)
        return linear + self.network.output(params["network"], idx, val)

    def noise(self, key: jax.Array, steps: int) -> jax.Array:
        """A standard normal vector per step."""
        return self.linear.noise(key, steps)

    def act(self, params: Params, idx: jax.Array, val: jax.Array, eps: jax.Array):
        """a = mean + sigma eps; returns the action and the mean."""
        mu = self.mean(params, idx, val)
        return mu + self.linear.sigma * eps, mu

    def log_prob(self, params: Params, idx: jax.Array, val: jax.Array, action: jax.Array):
        """log pi(a|s)."""
        z = (action - self.mean(params, idx, val)) / self.linear.sigma
        return jnp.sum(-0.5 * z**2 - jnp.log(self.linear.sigma) - 0.5 * jnp.log(2 * jnp.pi))

    def explored(self, params: Params) -> Params:
        """The linear policy's theta, and the network's learned leaves."""
        linear = jax.tree.map(lambda _: True, params["linear"])
        return {"linear": linear, "network": self.network.explored(params["network"])}

    def update(self, params: Params, trajs: Any) -> Params:
        """The network's running input statistics."""
        return {**params, "network": self.network.update(params["network"], trajs)}

    def describe(self) -> dict[str, Any]:
        """Both parts, for config.json."""
        return {
            "kind": "residual",
            "linear": self.linear.describe(),
            "network": self.network.describe(),
        }
