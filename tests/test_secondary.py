"""The secondary optimisation on a synthetic problem with known per-event gradient norms.

z ~ Bernoulli(f) with p(rare) = 0.01; the policy gradient is g ~ N(0, sigma_z^2 I_4) with
sigma_normal = 1 and sigma_rare = ratio, so E||g||^2 | z = 4 sigma_z^2 and the trace-minimising
proposal (Owen 2013, ch. 9) is f*(rare) = p ratio / (p ratio + 1 - p).
"""

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

from offer.envvars import Bernoulli, Product, importance_weight
from offer.secondary import secondary_optimisation, trace_cov_grad

EV = Product(rare=Bernoulli(0.01))
SEEDS = 32


def _run(key, init, ratio, learning_rate, steps, q_min=1e-3):
    opt = optax.adam(learning_rate)
    psi = jnp.asarray([np.log(init) - np.log1p(-init)], jnp.float32)

    def body(carry, k):
        psi, state = carry
        k_z, k_g = jax.random.split(k)
        z = EV.sample_f(k_z, psi)
        g = jnp.where(z[0] > 0.5, ratio, 1.0) * jax.random.normal(k_g, (4,))
        w = importance_weight(EV.log_p(z), EV.log_f(psi, z))
        grad = trace_cov_grad(w[None], jnp.sum(g**2)[None], EV.grad_log_f(psi, z)[None])
        psi, state = secondary_optimisation(opt, state, psi, grad, EV, q_min)
        return (psi, state), EV.report(psi)[0]

    _, q = jax.lax.scan(body, (psi, opt.init(psi)), jax.random.split(key, steps))
    return q


@pytest.mark.parametrize("ratio", [1000.0, 100.0])
def test_converges_to_trace_minimising_proposal(ratio):
    f_star = 0.01 * ratio / (0.01 * ratio + 0.99)
    # Robbins-Monro decay of Adam's step so that the iterates settle rather than hover
    schedule = lambda t: 0.05 / jnp.sqrt(1.0 + t / 100.0)  # noqa: E731
    keys = jax.random.split(jax.random.PRNGKey(0), SEEDS)
    q = jax.jit(jax.vmap(lambda k: _run(k, 0.5, ratio, schedule, 20000)))(keys)
    final = np.asarray(q[:, -2000:].mean(axis=1))
    se = final.std(ddof=1) / np.sqrt(SEEDS)
    assert abs(final.mean() - f_star) < 4 * se, (final.mean(), f_star, se)


def test_initialising_at_p_collapses_the_proposal():
    """docs/design.md s.8.4: started at p the steady small gradients drive f(rare) below p."""
    keys = jax.random.split(jax.random.PRNGKey(1), SEEDS)
    q_at_p = np.asarray(jax.jit(jax.vmap(lambda k: _run(k, 0.01, 1000.0, 0.05, 500)))(keys))
    q_half = np.asarray(jax.jit(jax.vmap(lambda k: _run(k, 0.5, 1000.0, 0.05, 500)))(keys))
    assert np.median(q_at_p[:, 50]) < 0.005  # halved within 50 updates
    assert (q_at_p[:, 100:] < 0.01).mean() > 0.8  # and mostly stays below p
    assert (q_half[:, 100:] > 0.5).mean() > 0.95  # started at 0.5 it heads for f* ~ 0.91
