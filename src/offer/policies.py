"""Linear policies over sparse features: log pi, its gradient and Hessian diagonal in theta.

theta has shape (dim, n_actions); ``val @ theta[idx]`` is the softmax's action preferences or
the Gaussian's mean. Gradients and Hessian diagonals are returned as the rows they touch, shape
(k, n_actions), to be scattered into ``theta``'s shape at ``idx`` (see ``scatter``); indices
must be distinct within one state's features.

A policy draws all its noise for an episode at once (``noise``) and then acts deterministically
given the noise of a step (``act``), which returns the action and the distribution's
parameters at that state (``dist``: probabilities, or the mean), as a trajectory stores them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import jax
import jax.numpy as jnp


def scatter(dim: int, idx: jax.Array, rows: jax.Array) -> jax.Array:
    """Add rows (..., k, A) into a dense (dim, A) array at indices idx (..., k)."""
    n_actions = rows.shape[-1]
    return (
        jnp.zeros((dim, n_actions), rows.dtype).at[idx.reshape(-1)].add(rows.reshape(-1, n_actions))
    )


class Policy(Protocol):
    """What the rollout and Alg. 4 need of a policy."""

    dim: int
    n_actions: int

    def init(self) -> jax.Array: ...
    def noise(self, key: jax.Array, steps: int) -> jax.Array: ...
    def act(self, theta, idx, val, noise) -> tuple[jax.Array, jax.Array]: ...
    def log_prob(self, theta, idx, val, action) -> jax.Array: ...
    def grad_log_prob_rows(self, dist, val, action) -> jax.Array: ...
    def hess_diag_rows(self, dist, val) -> jax.Array: ...


def categorical_from_uniform(pi: jax.Array, u: jax.Array) -> jax.Array:
    """The action whose interval of pi's CDF contains the uniform u (exact categorical sampling)."""
    return jnp.sum(u > jnp.cumsum(pi)[:-1]).astype(jnp.int32)


@dataclass(frozen=True)
class LinearSoftmax:
    """pi(a|s) = softmax_a(phi(s)^T theta) over ``n_actions`` discrete actions."""

    dim: int
    n_actions: int

    def init(self) -> jax.Array:
        """theta = 0: the uniform policy."""
        return jnp.zeros((self.dim, self.n_actions), jnp.float32)

    def probs(self, theta: jax.Array, idx: jax.Array, val: jax.Array) -> jax.Array:
        """Action probabilities pi(.|s)."""
        return jax.nn.softmax(val @ theta[idx])

    def noise(self, key: jax.Array, steps: int) -> jax.Array:
        """One uniform per step."""
        return jax.random.uniform(key, (steps,))

    def act(self, theta: jax.Array, idx: jax.Array, val: jax.Array, u: jax.Array):
        """a ~ pi(.|s) given the step's uniform; returns the action and pi(.|s)."""
        pi = self.probs(theta, idx, val)
        return categorical_from_uniform(pi, u), pi

    def log_prob(self, theta: jax.Array, idx: jax.Array, val: jax.Array, a: jax.Array):
        """log pi(a|s)."""
        return jax.nn.log_softmax(val @ theta[idx])[a]

    def grad_log_prob_rows(self, pi: jax.Array, val: jax.Array, a: jax.Array) -> jax.Array:
        """Rows of grad_theta log pi(a|s): val_k (1[a=b] - pi_b)."""
        return val[:, None] * (jax.nn.one_hot(a, self.n_actions) - pi)

    def hess_diag_rows(self, pi: jax.Array, val: jax.Array) -> jax.Array:
        """Rows of diag(hess_theta log pi(a|s)): -val_k^2 pi_b (1 - pi_b), the same for all a."""
        return -(val**2)[:, None] * (pi * (1.0 - pi))


@dataclass(frozen=True)
class LinearGaussian:
    """pi(a|s) = N(a; theta^T phi(s), sigma^2 I) over ``n_actions`` continuous action dimensions."""

    dim: int
    n_actions: int
    sigma: float

    def init(self) -> jax.Array:
        """theta = 0: mean action 0 everywhere."""
        return jnp.zeros((self.dim, self.n_actions), jnp.float32)

    def mean(self, theta: jax.Array, idx: jax.Array, val: jax.Array) -> jax.Array:
        """The mean action theta^T phi(s)."""
        return val @ theta[idx]

    def noise(self, key: jax.Array, steps: int) -> jax.Array:
        """A standard normal vector per step."""
        return jax.random.normal(key, (steps, self.n_actions))

    def act(self, theta: jax.Array, idx: jax.Array, val: jax.Array, eps: jax.Array):
        """a = mean + sigma eps; returns the action and the mean."""
        mu = self.mean(theta, idx, val)
        return mu + self.sigma * eps, mu

    def log_prob(self, theta: jax.Array, idx: jax.Array, val: jax.Array, a: jax.Array):
        """log pi(a|s)."""
        z = (a - self.mean(theta, idx, val)) / self.sigma
        return jnp.sum(-0.5 * z**2 - jnp.log(self.sigma) - 0.5 * jnp.log(2 * jnp.pi))

    def grad_log_prob_rows(self, mu: jax.Array, val: jax.Array, a: jax.Array) -> jax.Array:
        """Rows of grad_theta log pi(a|s): val_k (a_b - mu_b) / sigma^2."""
        return val[:, None] * ((a - mu) / self.sigma**2)[None, :]

    def hess_diag_rows(self, mu: jax.Array, val: jax.Array) -> jax.Array:
        """Rows of diag(hess_theta log pi(a|s)): -val_k^2 / sigma^2, for every action dim."""
        return jnp.broadcast_to(-(val**2)[:, None] / self.sigma**2, (val.shape[0], mu.shape[0]))
