"""Secondary optimisation: Adam descent on trace(C) over the proposal's logits psi (Alg. 5).

The paper's estimator (7), with h = p(tau) g_raw, simplifies exactly to
``-w^2 ||g_raw||^2 grad_psi log f_psi(z)`` with w = p/f and g_raw = sum_t gamma^t grad log pi u_t.
Alg. 3 writes psi <- psi + d_psi; since Alg. 5 returns the Adam step on the gradient of the
objective to be *minimised*, the update is descent (optax's Adam update added to psi).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import optax

from offer.envvars import Product


def trace_cov_grad(w: jax.Array, g_sqnorm: jax.Array, grad_log_f: jax.Array) -> jax.Array:
    """Eq. (7) / Alg. 5 line 3: mean over the batch of -w^2 ||g_raw||^2 grad_psi log f_psi(z)."""
    return jnp.mean(-(w**2 * g_sqnorm)[:, None] * grad_log_f, axis=0)


def secondary_optimisation(
    optimizer: optax.GradientTransformation,
    opt_state: optax.OptState,
    psi: jax.Array,
    grad: jax.Array,
    envvars: Product,
    q_min: float,
) -> tuple[jax.Array, optax.OptState]:
    """Alg. 5 lines 4-11 then Alg. 3 line 7: one Adam descent step, projected onto f >= q_min."""
    updates, opt_state = optimizer.update(grad, opt_state, psi)
    return envvars.project(optax.apply_updates(psi, updates), q_min), opt_state
