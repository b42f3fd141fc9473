"""Fixed importance sampling: z from a fixed proposal q, weighted by p/q (unbiased, not learned).

OFFER without Alg. 5: the same hand-set q as ``oversample`` (``Config.fixed_q``,
``algos/fixed.py``; by default OFFER's starting proposal), with the importance weights of Alg. 4
lines 6-8, so that E_q[w g] = E_p[g] (docs/design.md s.1). What it isolates: how much of
OFFER's gain is importance sampling itself, and how much is learning the proposal. With
``config.defensive`` = lam > 0 the proposal is the defensive mixture lam p + (1 - lam) q and
w = p / q_lam <= 1/lam, as in OFFER (``core/defensive.py``).
"""

from __future__ import annotations

from typing import Any

import jax
import optax

from offer.algos.fixed import fixed_proposal
from offer.core.algorithm import register
from offer.core.defensive import log_f_defensive, sample_defensive, weights_defensive


class FixedIS:
    """Alg. 3 with z ~ q fixed, weighted by p/q; no secondary optimisation."""

    name = "fixed-is"
    defaults: dict[str, Any] = {}  # noqa: RUF012 - read only

    def psi_init(self, envvars: Any, config: Any) -> jax.Array:
        """q's psi, from ``config.fixed_q`` (``fixed_proposal``)."""
        return fixed_proposal(envvars, config)

    def proposal_state(self, optimizer: optax.GradientTransformation, psi: jax.Array) -> Any:
        """Adam's state, never stepped (q is fixed)."""
        return optimizer.init(psi)

    def sample(self, envvars: Any, config: Any, key: jax.Array, psi: jax.Array) -> jax.Array:
        """z ~ q (from p instead with probability lam: defensive)."""
        return sample_defensive(envvars, key, psi, config.defensive)

    def log_q(self, envvars: Any, config: Any, psi: jax.Array, z: jax.Array) -> jax.Array:
        """log f_lam(z), the mixture ``sample`` draws from (f_psi at lam = 0)."""
        return log_f_defensive(envvars, psi, z, config.defensive)

    def weights(self, envvars: Any, config: Any, psi: jax.Array, trajs: Any) -> jax.Array:
        """Alg. 4 lines 7-8: w = p(z) / q(z) (or / q_lam(z))."""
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
        """q stays fixed."""
        return psi, opt_state


FIXED_IS = register(FixedIS())
