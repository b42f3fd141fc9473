"""Oversampling (domain randomisation): z from a fixed, hand-set proposal q, every weight 1.

What practitioners do when a simulator's rare conditions matter: draw them more often than the
real world does, from a distribution set by hand, and train on the episodes as they come
(domain randomisation, Tobin et al. 2017; dynamics randomisation, Peng et al. 2018). Here q is
``Config.fixed_q`` (``algos/fixed.py``; by default OFFER's starting proposal). With w = 1 the
primary step follows the gradient of E_q[J(theta; z)], the expected penalty under q, not under
p: the method is biased by design, and its policy is the best one for the world q describes.
``config.defensive`` does not apply (there are no weights to bound).
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import optax

from offer.algos.fixed import fixed_proposal
from offer.core.algorithm import register


class Oversample:
    """Alg. 3 with z ~ q fixed and no importance weights: E_q[g], not E_p[g]."""

    name = "oversample"
    defaults: dict[str, Any] = {}  # noqa: RUF012 - read only

    def psi_init(self, envvars: Any, config: Any) -> jax.Array:
        """q's psi, from ``config.fixed_q`` (``fixed_proposal``)."""
        return fixed_proposal(envvars, config)

    def proposal_state(self, optimizer: optax.GradientTransformation, psi: jax.Array) -> Any:
        """Adam's state, never stepped (q is fixed)."""
        return optimizer.init(psi)

    def sample(self, envvars: Any, config: Any, key: jax.Array, psi: jax.Array) -> jax.Array:
        """z ~ q."""
        return envvars.sample_f(key, psi)

    def log_q(self, envvars: Any, config: Any, psi: jax.Array, z: jax.Array) -> jax.Array:
        """log f_psi(z), the distribution ``sample`` draws from."""
        return envvars.log_f(psi, z)

    def weights(self, envvars: Any, config: Any, psi: jax.Array, trajs: Any) -> jax.Array:
        """w = 1: the episodes count as if they came from p."""
        return jnp.ones(trajs.z.shape[0], jnp.float32)

    def proposal_step(
        self,
        envvars: Any,
        config: Any,
        optimizer: optax.GradientTransformation,
        opt_state: optax.OptState,
        psi: jax.Array,
        z: jax.Array,
        w: jax.Array,
        g_sqnorm: jax.Array,
    ) -> tuple[jax.Array, optax.OptState]:
        """q stays fixed."""
        return psi, opt_state


OVERSAMPLE = register(Oversample())
