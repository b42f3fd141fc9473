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

from offer.core.secondary import (
    grad_norms_close,
    grad_norms_init,
    grad_norms_update,
    implied_proposal,
    secondary_optimisation,
    trace_cov_grad,
)
from offer.envvars import Bernoulli, Categorical, Normal, Product, importance_weight
from testkit.rare_flag import EV, SEEDS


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


# one case in the default suite, the rest in the slow suite
# (issue 41: the default suite's four minutes)
@pytest.mark.parametrize("ratio", [pytest.param(1000.0, marks=pytest.mark.slow), 100.0])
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
    """docs/design.md s.8.5: started at p the steady small gradients drive f(rare) below p."""
    keys = jax.random.split(jax.random.PRNGKey(1), SEEDS)
    q_at_p = np.asarray(jax.jit(jax.vmap(lambda k: _run(k, 0.01, 1000.0, 0.05, 500)))(keys))
    q_half = np.asarray(jax.jit(jax.vmap(lambda k: _run(k, 0.5, 1000.0, 0.05, 500)))(keys))
    assert np.median(q_at_p[:, 50]) < 0.005  # halved within 50 updates
    assert (q_at_p[:, 100:] < 0.01).mean() > 0.8  # and mostly stays below p
    assert (q_half[:, 100:] > 0.5).mean() > 0.95  # started at 0.5 it heads for f* ~ 0.91


# --- the online estimate of the implied optimal proposal f* (secondary.GradNorms) -------------

WIND = Normal(0.0, 1.0)
PSI_WIND = jnp.asarray([0.5, np.log(1.3)], jnp.float32)  # a proposal N(0.5, 1.3^2) for it


def _wind_moments():
    """E_f[w_c^2] and E_f[w_c^2 (1 + c^2)] for the wind c ~ f = N(0.5, 1.3^2), p = N(0, 1), by
    quadrature: integral p(c)^2 / f(c) h(c) dc."""
    c = np.linspace(-20.0, 20.0, 400_001)
    p = np.exp(-0.5 * c**2) / np.sqrt(2 * np.pi)
    f = np.exp(-0.5 * ((c - 0.5) / 1.3) ** 2) / (1.3 * np.sqrt(2 * np.pi))
    return np.trapezoid(p**2 / f, c), np.trapezoid(p**2 / f * (1 + c**2), c)


def _online_fstar(ev, psi, scale, key, episodes):
    """f* from the online estimate over ``episodes`` draws z ~ f_psi with g ~ N(0, s^2 I_4),
    s = scale[d] for the discrete value d, times sqrt(1 + c^2) (c the wind) for the last value:
    what ``train.learn`` accumulates per chunk."""
    k_z, k_g = jax.random.split(key)
    z = jax.vmap(lambda k: ev.sample_f(k, psi))(jax.random.split(k_z, episodes))
    d = jax.vmap(ev.discrete_index)(z)
    wind = z[:, -1]
    s = scale[d] * jnp.where(d == scale.shape[0] - 1, jnp.sqrt(1 + wind**2), 1.0)
    g = s[:, None] * jax.random.normal(k_g, (episodes, 4))
    stats = grad_norms_update(grad_norms_init(ev.n_discrete), ev, psi, z, jnp.sum(g**2, axis=1))
    return implied_proposal(ev, grad_norms_close(stats).log_mean)


# one case in the default suite, the rest in the slow suite
# (issue 41: the default suite's four minutes)
@pytest.mark.parametrize(
    "ev, psi_flag, scale, reported",
    [
        # a flag, p = 0.01, reported as f*(rare); a categorical (0.9, 0.09, 0.01), every value
        (Product(rare=Bernoulli(0.01), wind=WIND), [0.0], [1.0, 100.0], slice(1, None)),
        pytest.param(
            Product(kind=Categorical((0.9, 0.09, 0.01)), wind=WIND),
            [0.0, 0.0, 0.0],
            [1.0, 10.0, 100.0],
            slice(None),
            marks=pytest.mark.slow,
        ),
    ],
)
def test_online_fstar_estimate_converges_to_the_closed_form(ev, psi_flag, scale, reported):
    """f*(d) = p(d) sqrt(A_d) / normaliser with A_d = E_f[w_c^2 ||g||^2 | d] = 4 s_d^2 E_f[w_c^2
    h_d(c)], h = 1 + c^2 for the last value and 1 otherwise. The discrete weight is divided out
    and the wind's kept: with the whole weight, or none, the estimate moves by far more than its
    s.e. (``se < 0.02`` below shows the power)."""
    psi = jnp.concatenate([jnp.asarray(psi_flag, jnp.float32), PSI_WIND])
    plain, grown = _wind_moments()
    p = np.asarray(ev.discrete_p())
    moment = np.where(np.arange(p.size) == p.size - 1, grown, plain)
    closed = p * np.sqrt(4 * np.asarray(scale) ** 2 * moment)
    closed = (closed / closed.sum())[reported]
    keys = jax.random.split(jax.random.PRNGKey(3), SEEDS)
    run = jax.jit(jax.vmap(lambda k: _online_fstar(ev, psi, jnp.asarray(scale), k, 20_000)))
    fstar = np.asarray(run(keys))
    mean, se = fstar.mean(axis=0), fstar.std(axis=0, ddof=1) / np.sqrt(SEEDS)
    assert np.all(np.abs(mean - closed) < 4 * se + 1e-6), (mean, closed, se)
    assert np.all(se < 0.02), se


def test_fstar_report_is_each_members_marginal_in_its_report_layout():
    """A flag (first, varying fastest) and a categorical: the joint over the 2 x 3 combinations
    reported as P(flag = 1) then the categorical's three marginals; a value with p = 0 gets
    f* = 0 rather than NaN."""
    ev = Product(flag=Bernoulli(0.3), kind=Categorical((0.5, 0.5, 0.0)))
    assert ev.n_discrete == 6 and ev.fstar_names() == ("flag", "kind_0", "kind_1", "kind_2")
    joint = jnp.asarray([0.1, 0.2, 0.05, 0.15, 0.3, 0.2])  # index = flag + 2 * kind
    np.testing.assert_allclose(ev.fstar_report(joint), [0.55, 0.3, 0.2, 0.5], rtol=1e-6)
    fstar = implied_proposal(ev, jnp.zeros(6).at[4:].set(jnp.nan))  # kind = 2 never seen
    np.testing.assert_allclose(fstar, [0.3, 0.5, 0.5, 0.0], rtol=1e-6)


@pytest.mark.slow
def test_training_reports_the_implied_proposal_where_there_are_discrete_variables():
    """curves' fstar has a column per discrete report name (none for a Normal wall), NaN at the
    initial evaluation (nothing seen) and a distribution after a chunk."""
    import offer

    config = offer.Config(episodes=40, eval_every=20, eval_episodes=2)
    four = offer.make("mountain-car-4feature")
    assert four.envvars.fstar_names() == ("trigger_a", "trigger_b", "slippery", "jittery")
    arm = offer.train(offer.make("robot-arm"), config, runs=2)
    assert arm.fstar.shape == (2, 3, 1)
    assert np.all(np.isnan(arm.fstar[:, 0])) and np.all(
        (arm.fstar[:, 1:] > 0) & (arm.fstar[:, 1:] < 1)
    )
    assert offer.train(offer.make("robot-arm-continuous"), config, runs=2).fstar.shape == (2, 3, 0)
