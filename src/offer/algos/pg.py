"""Policy gradient, the paper's baseline: the same primary step with f = p fixed, so w = 1."""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import optax

from offer.core.algorithm import register


class PolicyGradient:
    """Alg. 3 without the secondary optimisation: z ~ p, every weight 1."""

    name = "pg"
    defaults: dict[str, Any] = {}  # noqa: RUF012 - read only

    def psi_init(self, envvars: Any, config: Any) -> jax.Array:
        """The proposal is p itself."""
        return envvars.psi_true()

    def proposal_state(self, optimizer: optax.GradientTransformation, psi: jax.Array) -> Any:
        """Adam's state, never stepped (f stays p)."""
        return optimizer.init(psi)

    def sample(self, envvars: Any, config: Any, key: jax.Array, psi: jax.Array) -> jax.Array:
        """z ~ p (psi is p's own parameters; a defensive mixture of p with p is p)."""
        return envvars.sample_f(key, psi)

    def log_q(self, envvars: Any, config: Any, psi: jax.Array, z: jax.Array) -> jax.Array:
        """log f_psi(z), the distribution ``sample`` draws from."""
        return envvars.log_f(psi, z)

    def weights(self, envvars: Any, config: Any, psi: jax.Array, trajs: Any) -> jax.Array:
        """w = 1: the episodes come from p."""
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
        """f stays p."""
        return psi, opt_state


PG = register(PolicyGradient())
