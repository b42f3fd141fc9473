"""Distributions over environment variables: the true p and the proposal f_psi (DESIGN.md s.1).

An episode's environment variables ``z`` are drawn once at reset. The true distribution ``p``
is what deployment sees; the proposal ``f_psi`` is what the simulator samples from during
training. Two families share one interface (``log_p``, ``log_f``, ``grad_log_f``, ``sample_f``,
``psi_init``, ``psi_true``, ``project``, ``report``, and strata for evaluation):

- ``BernoulliProduct``: independent Bernoulli variables; the proposal has one logit per
  variable, ``psi``. Its strata are every value of z, evaluated exactly.
- ``Normal``: one continuous variable; the proposal is a Normal with ``psi = (mean, log std)``.
  Its strata are equal-width cells over mean +- 6 std (the tails beyond folded into the end
  cells) with their exact probabilities; evaluation draws z from p conditioned on each cell
  (``stratum_sample``), i.e. stratified Monte Carlo, unbiased for the expected penalty.

Keeping f non-zero (the paper's assumption 1): the proposal's probabilities are confined to
``[q_min, 1 - q_min]`` by *projecting the logits* after every secondary step (``project``).
Clipping the probability inside ``log f`` instead would give a zero gradient once a probability
touched the bound, and the proposal could never come back; with the projection the gradient of
``log f_psi`` is always ``z - sigmoid(psi)`` and ``w = p/f`` stays bounded by ``1/q_min``.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np
from jax.scipy.special import ndtr, ndtri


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

    def report_names(self) -> tuple[str, ...]:
        """Names of the proposal's reported parameters (its probabilities)."""
        return self.names

    def report(self, psi: jax.Array) -> jax.Array:
        """The proposal's reported parameters: its probabilities."""
        return self.probs(psi)

    def describe(self) -> dict:
        """The true distribution, for config.json."""
        return {"family": "bernoulli", "names": list(self.names), "p": list(self.p)}

    def psi_init(self, proposal_init: float, q_min: float) -> jax.Array:
        """OFFER's initial proposal: every probability ``proposal_init`` (DESIGN.md s.2)."""
        return self.project(self.psi_from_probs(proposal_init), q_min)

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

    def stratum_sample(self, key: jax.Array, s: jax.Array) -> jax.Array:
        """z drawn from p given stratum s: for Bernoulli variables, the stratum's one value."""
        del key
        return jnp.asarray(self.strata())[s]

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


def _normal_log_pdf(x: jax.Array, mean: jax.Array, std: jax.Array) -> jax.Array:
    """log N(x; mean, std^2)."""
    return -0.5 * ((x - mean) / std) ** 2 - jnp.log(std) - 0.5 * math.log(2 * math.pi)


def _normal_cdf(x: float, mean: float, std: float) -> float:
    """The Normal CDF."""
    return 0.5 * (1.0 + math.erf((x - mean) / (std * math.sqrt(2.0))))


@dataclass(frozen=True)
class Normal:
    """One continuous environment variable, true N(mean, std^2), proposal N(mu, sigma^2).

    The proposal's std is kept in [std, 4 std] and its mean within mean +- 6 std (``project``):
    a proposal at least as wide as p keeps w = p/f bounded (assumption 1 and bounded weights,
    the analogue of ``q_min``). OFFER starts from mu = mean and sigma = 2 std (``psi_init``), wide
    enough to sample the thin tail, as the Bernoulli proposal starts at 0.5 rather than at p.
    """

    name: str
    mean: float
    std: float
    cells: int = 24
    width: float = 6.0

    @property
    def names(self) -> tuple[str, ...]:
        """The variable's name, as a 1-tuple."""
        return (self.name,)

    @property
    def size(self) -> int:
        """One variable."""
        return 1

    @property
    def n_strata(self) -> int:
        """Number of quadrature cells."""
        return self.cells

    def log_p(self, z: jax.Array) -> jax.Array:
        """log p(z) under N(mean, std^2)."""
        return _normal_log_pdf(z[0], self.mean, self.std)

    def log_f(self, psi: jax.Array, z: jax.Array) -> jax.Array:
        """log f_psi(z) under N(psi[0], exp(psi[1])^2)."""
        return _normal_log_pdf(z[0], psi[0], jnp.exp(psi[1]))

    def grad_log_f(self, psi: jax.Array, z: jax.Array) -> jax.Array:
        """Gradient of log f_psi(z) in (mu, log sigma): ((z-mu)/s^2, (z-mu)^2/s^2 - 1)."""
        scaled = (z[0] - psi[0]) / jnp.exp(psi[1])
        return jnp.stack([scaled / jnp.exp(psi[1]), scaled**2 - 1.0])

    def sample_f(self, key: jax.Array, psi: jax.Array) -> jax.Array:
        """Draw z ~ f_psi, shape (1,)."""
        return psi[0] + jnp.exp(psi[1]) * jax.random.normal(key, (1,))

    def psi_true(self) -> jax.Array:
        """The proposal equal to p (the PG baseline)."""
        return jnp.asarray([self.mean, math.log(self.std)], jnp.float32)

    def psi_init(self, proposal_init: float, q_min: float) -> jax.Array:
        """OFFER's initial proposal: N(mean, (2 std)^2); the Bernoulli arguments do not apply."""
        del proposal_init, q_min
        return jnp.asarray([self.mean, math.log(2.0 * self.std)], jnp.float32)

    def project(self, psi: jax.Array, q_min: float) -> jax.Array:
        """Keep the proposal's std in [std, 4 std] and its mean within mean +- 6 std."""
        del q_min
        mu = jnp.clip(psi[0], self.mean - self.width * self.std, self.mean + self.width * self.std)
        log_sigma = jnp.clip(psi[1], math.log(self.std), math.log(4.0 * self.std))
        return jnp.stack([mu, log_sigma])

    def report_names(self) -> tuple[str, ...]:
        """The proposal's mean and std."""
        return (f"{self.name}_mean", f"{self.name}_std")

    def report(self, psi: jax.Array) -> jax.Array:
        """(mu, sigma) of the proposal."""
        return jnp.stack([psi[0], jnp.exp(psi[1])])

    def describe(self) -> dict:
        """The true distribution, for config.json."""
        return {"family": "normal", "names": [self.name], "mean": self.mean, "std": self.std}

    def _edges(self) -> np.ndarray:
        lo, hi = self.mean - self.width * self.std, self.mean + self.width * self.std
        return np.linspace(lo, hi, self.cells + 1)

    def stratum_sample(self, key: jax.Array, s: jax.Array) -> jax.Array:
        """z ~ p conditioned on cell s (inverse CDF; the upper half via the survival function)."""
        e = self._edges()
        lo_edge = jnp.asarray(e[:-1], jnp.float32)[s]
        hi_edge = jnp.asarray(e[1:], jnp.float32)[s]
        a, b = (lo_edge - self.mean) / self.std, (hi_edge - self.mean) / self.std
        a = jnp.where(s == 0, -jnp.inf, a)
        b = jnp.where(s == self.cells - 1, jnp.inf, b)
        u = jax.random.uniform(key)
        below = ndtri(ndtr(a) + u * (ndtr(b) - ndtr(a)))
        above = -ndtri(ndtr(-b) + u * (ndtr(-a) - ndtr(-b)))
        x = jnp.where(a + b < 0, below, above)
        return (self.mean + self.std * x)[None]

    def strata(self) -> np.ndarray:
        """Cell midpoints, shape (cells, 1)."""
        e = self._edges()
        return ((e[:-1] + e[1:]) / 2)[:, None].astype(np.float32)

    def stratum_p(self) -> np.ndarray:
        """Each cell's probability under p (the two tails beyond 6 std folded into the ends)."""
        cdf = np.array([_normal_cdf(x, self.mean, self.std) for x in self._edges()])
        cdf[0], cdf[-1] = 0.0, 1.0
        return np.diff(cdf)

    def stratum_index(self, z: jax.Array) -> jax.Array:
        """The cell holding z (values beyond the range go to the end cells)."""
        e = self._edges()
        cell = jnp.floor((z[0] - e[0]) / (e[1] - e[0])).astype(jnp.int32)
        return jnp.clip(cell, 0, self.cells - 1)

    def stratum_names(self) -> tuple[str, ...]:
        """Labels like ``wall@1.35`` (the cell midpoint)."""
        return tuple(f"{self.name}@{x:.2f}" for x in self.strata()[:, 0])

    def with_p(self, **p: float) -> Normal:
        """Not available: a Normal variable has no probability to set."""
        raise ValueError(f"{self.name!r} is a Normal environment variable, not a probability")
