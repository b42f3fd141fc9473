"""Secondary optimisation: Adam descent on trace(C) over the proposal's logits psi (Alg. 5).

The paper's estimator (7), with h = p(tau) g_raw, simplifies exactly to
``-w^2 ||g_raw||^2 grad_psi log f_psi(z)`` with w = p/f and g_raw = sum_t gamma^t grad log pi u_t.
Alg. 3 writes psi <- psi + d_psi; since Alg. 5 returns the Adam step on the gradient of the
objective to be *minimised*, the update is descent (optax's Adam update added to psi).

The proposal's fixed point is measured alongside (``GradNorms``): trace C = sum_d p(d)^2 / f(d)
A_d over the combinations d of the learned discrete variables, with A_d = E_f[w_c^2 ||g_raw||^2 |
d] and w_c the weight's part from the other (continuous) variables, is minimised by
f*(d) = p(d) sqrt(A_d) / sum_d' p(d') sqrt(A_d') (Owen 2013, ch. 9). A_d is estimated per run
as the mean over each chunk's episodes of d (a d not seen in a chunk keeps its last estimate),
kept in log space (the helicopter's ||g_raw||^2 exceeds float32's range).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import optax

from offer.envvars import Product


class GradNorms(NamedTuple):
    """Per discrete combination d: log of the summed w_c^2 ||g_raw||^2 of this chunk's episodes
    of d, their count, and log A_d from the last chunk that saw d (NaN before any)."""

    log_sum: jax.Array
    count: jax.Array
    log_mean: jax.Array


def grad_norms_init(n: int) -> GradNorms:
    """No episodes seen yet."""
    return GradNorms(jnp.full((n,), -jnp.inf), jnp.zeros((n,), jnp.int32), jnp.full((n,), jnp.nan))


def grad_norms_add(stats: GradNorms, d: jax.Array, log_x: jax.Array) -> GradNorms:
    """Add a batch of episodes with combinations d and log(w_c^2 ||g_raw||^2) = log_x."""
    n = stats.count.shape[0]
    mine = d[None, :] == jnp.arange(n)[:, None]
    log_sum = jax.nn.logsumexp(jnp.where(mine, log_x[None, :], -jnp.inf), axis=1)
    return stats._replace(
        log_sum=jnp.logaddexp(stats.log_sum, log_sum),
        count=stats.count + jnp.sum(mine, axis=1, dtype=jnp.int32),
    )


def grad_norms_close(stats: GradNorms) -> GradNorms:
    """End a chunk: log A_d from its episodes of d (kept from before where it had none)."""
    seen = stats.count > 0
    log_mean = jnp.where(seen, stats.log_sum - jnp.log(jnp.maximum(stats.count, 1)), stats.log_mean)
    return grad_norms_init(stats.count.shape[0])._replace(log_mean=log_mean)


def grad_norms_update(
    stats: GradNorms, envvars: Product, psi: jax.Array, z: jax.Array, g_sqnorm: jax.Array
) -> GradNorms:
    """Add a batch of episodes (z, ||g_raw||^2) with their continuous weights w_c under psi."""
    d = jax.vmap(envvars.discrete_index)(z)
    log_w_c = jax.vmap(envvars.continuous_log_w, (None, 0))(psi, z)
    return grad_norms_add(stats, d, 2 * log_w_c + jnp.log(g_sqnorm))


def implied_proposal(envvars: Product, log_mean: jax.Array) -> jax.Array:
    """f*(d) = p(d) sqrt(A_d) / normaliser from log A_d, reported per variable (``fstar_names``)."""
    if not envvars.n_discrete:
        return jnp.zeros((0,), jnp.float32)
    p = jnp.asarray(envvars.discrete_p(), jnp.float32)
    logits = jnp.where(p > 0, jnp.log(p) + 0.5 * log_mean, -jnp.inf)  # p(d) = 0: f*(d) = 0
    return envvars.fstar_report(jax.nn.softmax(logits))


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
