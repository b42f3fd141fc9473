"""Distributions over environment variables: the true p and the proposal f_psi (DESIGN.md s.1).

An episode's environment variables ``z`` are drawn once at reset. The true distribution ``p``
is what deployment sees; the proposal ``f_psi`` is what the simulator samples from during
training. ``BernoulliProduct`` is a product of independent Bernoulli variables; the proposal is
parameterised by one logit per variable, ``psi``.

Keeping f non-zero (the paper's assumption 1): the proposal's probabilities are confined to
``[q_min, 1 - q_min]`` by *projecting the logits* after every secondary step (``project``).
Clipping the probability inside ``log f`` instead would give a zero gradient once a probability
touched the bound, and the proposal could never come back; with the projection the gradient of
``log f_psi`` is always ``z - sigmoid(psi)`` and ``w = p/f`` stays bounded by ``1/q_min``.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np


def importance_weight(log_p: jax.Array, log_f: jax.Array) -> jax.Array:
    """Importance weight w = p(z)/f(z) (Alg. 4 line 6), computed in log space."""
    return jnp.exp(log_p - log_f)


def logit(q: float | np.ndarray) -> np.ndarray:
    """Inverse of the sigmoid, for probabilities strictly inside (0, 1)."""
    q = np.asarray(q, dtype=np.float64)
    return np.log(q) - np.log1p(-q)


@dataclass(frozen=True)
class BernoulliProduct:
    """A product of independent Bernoulli environment variables with true probabilities p."""

    names: tuple[str, ...]
    p: tuple[float, ...]
    stratum_labels: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        if len(self.names) != len(self.p) or not self.names:
            raise ValueError("BernoulliProduct needs one true probability per named variable")
        for name, prob in zip(self.names, self.p, strict=True):
            if not 0.0 <= prob <= 1.0:
                raise ValueError(f"true probability of {name!r} is {prob}, outside [0, 1]")
        if self.stratum_labels is not None and len(self.stratum_labels) != self.n_strata:
            raise ValueError(f"need {self.n_strata} stratum labels, got {len(self.stratum_labels)}")

    @property
    def size(self) -> int:
        """Number of environment variables."""
        return len(self.names)

    @property
    def n_strata(self) -> int:
        """Number of distinct values of z (2 ** size)."""
        return 2**self.size

    def with_p(self, **p: float) -> BernoulliProduct:
        """The same variables with some true probabilities replaced."""
        unknown = set(p) - set(self.names)
        if unknown:
            raise ValueError(
                f"unknown environment variable(s) {sorted(unknown)}; known: {list(self.names)}"
            )
        new = tuple(float(p.get(n, q)) for n, q in zip(self.names, self.p, strict=True))
        return BernoulliProduct(self.names, new, self.stratum_labels)

    def log_p(self, z: jax.Array) -> jax.Array:
        """log p(z) under the true distribution."""
        return _bernoulli_log_prob(jnp.asarray(self.p, jnp.float32), z)

    def log_f(self, psi: jax.Array, z: jax.Array) -> jax.Array:
        """log f_psi(z) under the proposal with logits psi."""
        return _bernoulli_log_prob(jax.nn.sigmoid(psi), z)

    def grad_log_f(self, psi: jax.Array, z: jax.Array) -> jax.Array:
        """Gradient of log f_psi(z) with respect to the logits psi."""
        return z - jax.nn.sigmoid(psi)

    def sample_f(self, key: jax.Array, psi: jax.Array) -> jax.Array:
        """Draw z ~ f_psi as a float vector of 0/1."""
        return jax.random.bernoulli(key, jax.nn.sigmoid(psi)).astype(jnp.float32)

    def probs(self, psi: jax.Array) -> jax.Array:
        """The proposal's probabilities q = sigmoid(psi), one per variable."""
        return jax.nn.sigmoid(psi)

    def psi_from_probs(self, q: float | tuple[float, ...]) -> jax.Array:
        """Logits of a proposal with probabilities q (a scalar applies to every variable)."""
        q = np.broadcast_to(np.asarray(q, np.float64), (self.size,))
        return jnp.asarray(logit(q), jnp.float32)

    def psi_true(self) -> jax.Array:
        """Logits of the proposal equal to p (the PG baseline's f = p)."""
        return self.psi_from_probs(self.p)

    def project(self, psi: jax.Array, q_min: float) -> jax.Array:
        """Confine the proposal's probabilities to [q_min, 1 - q_min] by clipping the logits."""
        bound = float(logit(1.0 - q_min))
        return jnp.clip(psi, -bound, bound)

    def strata(self) -> np.ndarray:
        """Every value of z, shape (n_strata, size); row s has bit i of s as variable i."""
        rows = itertools.product((0.0, 1.0), repeat=self.size)
        return np.array([row[::-1] for row in rows], dtype=np.float32)

    def stratum_p(self) -> np.ndarray:
        """p(z) for every stratum, in the order of ``strata``; sums to 1."""
        z = self.strata().astype(np.float64)
        p = np.asarray(self.p, np.float64)
        return np.prod(np.where(z == 1.0, p, 1.0 - p), axis=1)

    def stratum_index(self, z: jax.Array) -> jax.Array:
        """Index of z in ``strata``."""
        return jnp.sum(z.astype(jnp.int32) * (2 ** jnp.arange(self.size)))

    def stratum_names(self) -> tuple[str, ...]:
        """Labels of the strata, used as column suffixes (``penalty_<label>``)."""
        if self.stratum_labels is not None:
            return self.stratum_labels
        return tuple(
            "+".join(n for n, bit in zip(self.names, row, strict=True) if bit) or "none"
            for row in self.strata()
        )


def _bernoulli_log_prob(q: jax.Array, z: jax.Array) -> jax.Array:
    """Sum over variables of log q^z (1-q)^(1-z)."""
    return jnp.sum(jnp.where(z > 0.5, jnp.log(q), jnp.log1p(-q)))
