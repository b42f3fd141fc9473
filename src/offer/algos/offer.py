"""OFFER (Alg. 3 with Alg. 5): a learned proposal f_psi, weights p/f_psi, trace C minimised.

With ``config.defensive`` = lam > 0 the proposal is the defensive mixture lam p + (1 - lam) f_psi
(``core/defensive.py``): the weights are p / f_lam <= 1/lam and Eq. (7) descends through
log f_lam; lam = 0 is the paper's algorithm exactly.
"""

from __future__ import annotations

from typing import Any

import jax
import optax

from offer.core.algorithm import register
from offer.core.defensive import (
    grad_log_f_defensive,
    log_f_defensive,
    sample_defensive,
    weights_defensive,
)
from offer.core.secondary import secondary_optimisation, trace_cov_grad


class Offer:
    """The paper's algorithm: z ~ f_psi, weighted by p/f_psi; psi descends Eq. (7)."""

    name = "offer"
    defaults: dict[str, Any] = {}  # noqa: RUF012 - read only

    def psi_init(self, envvars: Any, config: Any) -> jax.Array:
        """The proposal starts at ``config.proposal_init`` (not p), floored at ``q_min``."""
        return envvars.psi_init(config.proposal_init, config.q_min)

    def proposal_state(self, optimizer: optax.GradientTransformation, psi: jax.Array) -> Any:
        """Alg. 5's Adam state for psi."""
        return optimizer.init(psi)

    def sample(self, envvars: Any, config: Any, key: jax.Array, psi: jax.Array) -> jax.Array:
        """Alg. 3 line 1: z ~ f_psi (from p instead with probability lam: defensive)."""
        return sample_defensive(envvars, key, psi, config.defensive)

    def log_q(self, envvars: Any, config: Any, psi: jax.Array, z: jax.Array) -> jax.Array:
        """log f_lam(z), the mixture ``sample`` draws from (f_psi at lam = 0)."""
        return log_f_defensive(envvars, psi, z, config.defensive)

    def weights(self, envvars: Any, config: Any, psi: jax.Array, trajs: Any) -> jax.Array:
        """Alg. 4 lines 7-8: w = p(z) / f_psi(z) (or / f_lam(z))."""
        return weights_defensive(envvars, psi, trajs.z, config.defensive)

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
        """Alg. 5: one projected Adam step down the gradient of trace C (Eq. 7)."""
        lam = config.defensive
        grad_log_f = jax.vmap(grad_log_f_defensive, (None, None, 0, None))(envvars, psi, z, lam)
        grad = trace_cov_grad(w, g_sqnorm, grad_log_f)
        return secondary_optimisation(optimizer, opt_state, psi, grad, envvars, config.q_min)


OFFER = register(Offer())
