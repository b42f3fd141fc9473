"""What every environment-variable family provides, and the importance weight."""

from __future__ import annotations

from typing import Any, Protocol

import jax
import jax.numpy as jnp
import numpy as np

from offer.errors import InputError

MAX_STRATA = 256
"""Above this many strata a product is evaluated by plain Monte Carlo (see ``Product``)."""


def importance_weight(log_p: jax.Array, log_f: jax.Array) -> jax.Array:
    """Importance weight w = p(z)/f(z) (Alg. 4 line 6), computed in log space."""
    return jnp.exp(log_p - log_f)


def logit(q: float | np.ndarray) -> np.ndarray:
    """Inverse of the sigmoid (+-inf at probabilities 0 and 1)."""
    q = np.asarray(q, dtype=np.float64)
    with np.errstate(divide="ignore"):
        return np.log(q) - np.log1p(-q)


class Family(Protocol):
    """One named environment variable's true distribution p and proposal family f_psi.

    ``z`` is the variable's slice of the flat float vector of all variables (``size`` entries),
    ``psi`` its slice of the proposal's parameters (``psi_size`` entries). Discrete families
    have one stratum per value; continuous ones have cells, and ``stratum_sample`` draws z from
    p within a cell.
    """

    size: int
    psi_size: int
    n_strata: int
    continuous: bool

    def log_p(self, z: jax.Array) -> jax.Array: ...
    def log_f(self, psi: jax.Array, z: jax.Array) -> jax.Array: ...
    def grad_log_f(self, psi: jax.Array, z: jax.Array) -> jax.Array: ...
    def sample_f(self, key: jax.Array, psi: jax.Array) -> jax.Array: ...
    def psi_true(self) -> jax.Array: ...
    def psi_init(self, proposal_init: float, q_min: float) -> jax.Array: ...
    def project(self, psi: jax.Array, q_min: float) -> jax.Array: ...
    def report_names(self, name: str) -> tuple[str, ...]: ...
    def report(self, psi: jax.Array) -> jax.Array: ...
    def value(self, z: jax.Array) -> jax.Array: ...
    def stratum_sample(self, key: jax.Array, s: jax.Array) -> jax.Array: ...
    def stratum_p(self) -> np.ndarray: ...
    def stratum_index(self, z: jax.Array) -> jax.Array: ...
    def stratum_values(self) -> np.ndarray: ...
    def stratum_labels(self, name: str) -> tuple[str, ...]: ...
    def describe(self) -> dict[str, Any]: ...


def check_probability(what: str, prob: float) -> float:
    """``prob`` as a float, or a ValueError naming ``what`` if it is outside [0, 1]."""
    prob = float(prob)
    if not 0.0 <= prob <= 1.0:
        raise InputError(f"{what} is {prob}, outside [0, 1]")
    return prob


def equal_cells(lo: float, hi: float, cells: int) -> np.ndarray:
    """Edges of ``cells`` equal-width cells over [lo, hi]."""
    return np.linspace(lo, hi, cells + 1)
