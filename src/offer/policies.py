"""Linear softmax policy over sparse features: log pi, its gradient and Hessian diagonal.

theta has shape (dim, n_actions); the preference of action b is ``sum_k val_k theta[idx_k, b]``.
Gradients and Hessian diagonals are returned as the rows they touch, shape (k, n_actions), to be
scattered into ``theta``'s shape at ``idx`` (see ``scatter``); indices must be distinct.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp


def scatter(dim: int, idx: jax.Array, rows: jax.Array) -> jax.Array:
    """Add rows (..., k, A) into a dense (dim, A) array at indices idx (..., k)."""
    n_actions = rows.shape[-1]
    return (
        jnp.zeros((dim, n_actions), rows.dtype).at[idx.reshape(-1)].add(rows.reshape(-1, n_actions))
    )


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

    def sample(self, key: jax.Array, theta: jax.Array, idx: jax.Array, val: jax.Array):
        """Draw a ~ pi(.|s); returns the action and pi(.|s)."""
        pi = self.probs(theta, idx, val)
        return jax.random.categorical(key, jnp.log(pi)), pi

    def log_prob(self, theta: jax.Array, idx: jax.Array, val: jax.Array, a: jax.Array):
        """log pi(a|s)."""
        return jax.nn.log_softmax(val @ theta[idx])[a]

    def grad_log_prob_rows(self, pi: jax.Array, val: jax.Array, a: jax.Array) -> jax.Array:
        """Rows of grad_theta log pi(a|s): val_k (1[a=b] - pi_b)."""
        return val[:, None] * (jax.nn.one_hot(a, self.n_actions) - pi)

    def hess_diag_rows(self, pi: jax.Array, val: jax.Array) -> jax.Array:
        """Rows of diag(hess_theta log pi(a|s)): -val_k^2 pi_b (1 - pi_b), the same for all a."""
        return -(val**2)[:, None] * (pi * (1.0 - pi))
