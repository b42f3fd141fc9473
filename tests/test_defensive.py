"""Robust OFFER's levers: the defensive mixture f_lam = lam p + (1 - lam) f_psi
(core/defensive.py: a proper density, unbiased weighted estimates by exact enumeration and by
Monte Carlo against closed forms, every weight at most 1/lam, its score autodiff's, lam = 0 the
plain proposal) and the trust region on the primary step (core/primary.bound_step)."""

import itertools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from offer.core.defensive import grad_log_f_defensive, log_f_defensive, sample_defensive
from offer.envvars import Bernoulli, Beta, Categorical, Normal, Product, importance_weight

LAM = 0.3
DISCRETE = Product(kind=Categorical((0.7, 0.2, 0.1)), rare=Bernoulli(0.02))


def discrete_psi():
    """A proposal far from p (the rare flag likely, the rarest kind likely)."""
    psi = jnp.asarray(DISCRETE.psi_init(0.5, 1e-3))
    return psi + jnp.linspace(-1.0, 1.5, psi.shape[0])


def support():
    return jnp.asarray(list(itertools.product((0.0, 1.0, 2.0), (0.0, 1.0))), jnp.float32)


def test_exact_enumeration_categorical_x_bernoulli_is_unbiased():
    z, psi = support(), discrete_psi()
    g = jnp.stack([z[:, 0] ** 2 + 3.0 * z[:, 1], jnp.sin(z[:, 0]) - z[:, 1]], axis=1)
    log_p = jax.vmap(DISCRETE.log_p)(z)
    log_mix = jax.vmap(log_f_defensive, (None, None, 0, None))(DISCRETE, psi, z, LAM)
    f_mix, p = jnp.exp(log_mix), jnp.exp(log_p)
    np.testing.assert_allclose(f_mix.sum(), 1.0, rtol=1e-6)  # a density
    np.testing.assert_allclose(
        f_mix, LAM * p + (1 - LAM) * jnp.exp(jax.vmap(DISCRETE.log_f, (None, 0))(psi, z)), rtol=1e-5
    )
    w = importance_weight(log_p, log_mix)
    np.testing.assert_allclose((f_mix * w) @ g, p @ g, rtol=1e-5)  # E_{f_lam}[w g] = E_p[g]
    assert np.all(w <= 1 / LAM + 1e-5)
    # power: the same sum without the weights is E_{f_lam}[g], which is not E_p[g]
    assert np.all(np.abs(f_mix @ g - p @ g) > 0.1)


def test_monte_carlo_with_normal_and_beta_members_against_closed_forms():
    ev = Product(wind=Normal(1.0, 0.5), gap=Beta(2.0, 5.0, low=1.0, high=3.0))
    psi = jnp.asarray([2.5, np.log(0.6), np.log(1.0), np.log(0.8)], jnp.float32)  # far from p
    n = 200_000
    z = jax.vmap(sample_defensive, (None, 0, None, None))(
        ev, jax.random.split(jax.random.PRNGKey(1), n), psi, LAM
    )
    w = importance_weight(
        jax.vmap(ev.log_p)(z), jax.vmap(log_f_defensive, (None, None, 0, None))(ev, psi, z, LAM)
    )
    g = np.asarray(jnp.stack([z[:, 0], z[:, 1] ** 2], axis=1), np.float64)
    w = np.asarray(w, np.float64)
    a, b = 2.0, 5.0  # closed forms under p: E[wind] = 1, E[gap^2] = Var + mean^2 on [1, 3]
    mean01, var01 = a / (a + b), a * b / ((a + b) ** 2 * (a + b + 1))
    gap_mean, gap_var = 1.0 + 2.0 * mean01, 4.0 * var01
    exact = np.array([1.0, gap_var + gap_mean**2])
    est, se = (w[:, None] * g).mean(0), (w[:, None] * g).std(0, ddof=1) / np.sqrt(n)
    assert np.all(np.abs(est - exact) < 4 * se), (est, exact, se)
    plain, plain_se = g.mean(0), g.std(0, ddof=1) / np.sqrt(n)
    assert np.all(np.abs(plain - exact) > 10 * plain_se)  # power: unweighted is biased
    assert w.max() <= 1 / LAM * (1 + 1e-5)


@pytest.mark.parametrize(
    "lam",
    [0.05, pytest.param(0.2, marks=pytest.mark.slow), pytest.param(0.5, marks=pytest.mark.slow)],
)
def test_every_weight_is_at_most_one_over_lam_at_the_projections_limits(lam):
    """Normal means at mean +- 6 std with the std at its extremes, Beta at its limits, flags
    and categories at q_min: over 10^5 draws of each, max w <= 1/lam."""
    ev = Product(
        wind=Normal(0.0, 1.0, shape=(2,)),
        gap=Beta(2.0, 5.0),
        kind=Categorical((0.9, 0.09, 0.01)),
        rare=Bernoulli(0.01),
    )
    rng, q_min, n = np.random.default_rng(0), 1e-3, 100_000

    @jax.jit
    def weights(keys, psi):
        z = jax.vmap(sample_defensive, (None, 0, None, None))(ev, keys, psi, lam)
        log_p = jax.vmap(ev.log_p)(z)
        log_mix = jax.vmap(log_f_defensive, (None, None, 0, None))(ev, psi, z, lam)
        return importance_weight(log_p, log_mix), importance_weight(
            log_p, jax.vmap(ev.log_f, (None, 0))(psi, z)
        )

    for trial in range(4):
        raw = jnp.asarray(rng.normal(scale=50.0, size=ev.psi_size), jnp.float32)
        psi = ev.project(raw, q_min)  # pushed to the projection's limits
        w, plain = weights(jax.random.split(jax.random.PRNGKey(trial), n), psi)
        assert float(w.max()) <= (1 / lam) * (1 + 1e-5), (trial, float(w.max()))
        if trial == 0:
            assert float(plain.max()) > 1 / lam  # power: the plain proposal's weights are not


def test_the_score_is_autodiffs_and_lam_zero_is_the_plain_proposal():
    ev = Product(wind=Normal(0.0, 1.0), rare=Bernoulli(0.05))
    psi = jnp.asarray([1.0, 0.3, 0.2], jnp.float32)
    for z in (jnp.asarray([2.0, 1.0]), jnp.asarray([-0.5, 0.0])):
        auto = jax.grad(log_f_defensive, argnums=1)(ev, psi, z, LAM)
        np.testing.assert_allclose(
            grad_log_f_defensive(ev, psi, z, LAM), auto, rtol=1e-5, atol=1e-7
        )
        np.testing.assert_array_equal(log_f_defensive(ev, psi, z, 0.0), ev.log_f(psi, z))
        np.testing.assert_array_equal(grad_log_f_defensive(ev, psi, z, 0.0), ev.grad_log_f(psi, z))
    key = jax.random.PRNGKey(3)
    np.testing.assert_array_equal(sample_defensive(ev, key, psi, 0.0), ev.sample_f(key, psi))


def norm_of(tree):
    return np.sqrt(sum(np.sum(np.square(np.asarray(x, np.float64))) for x in jax.tree.leaves(tree)))


def test_the_step_bound_keeps_the_direction_and_never_exceeds_the_bound():
    """core/primary.bound_step: |step| <= max_step, the unbounded step's direction, and short
    steps (and max_step = 0) unchanged."""
    from offer.core.primary import bound_step

    rng = np.random.default_rng(4)
    for scale in (1e-3, 1.0, 1e3, 1e6):
        step = {
            "w": jnp.asarray(rng.normal(size=(5, 3)) * scale, jnp.float32),
            "b": jnp.asarray(rng.normal(size=3) * scale, jnp.float32),
        }
        norm = float(norm_of(step))
        bounded = bound_step(step, 0.5)
        assert float(norm_of(bounded)) <= 0.5 * (1 + 1e-5)
        ratio = float(norm_of(bounded)) / norm
        for k in step:  # the same direction: a positive multiple of the unbounded step
            np.testing.assert_allclose(bounded[k], ratio * step[k], rtol=1e-5, atol=1e-12)
        if norm <= 0.5:
            assert all(np.array_equal(bounded[k], step[k]) for k in step)
        assert all(np.array_equal(bound_step(step, 0.0)[k], step[k]) for k in step)


def test_training_with_the_step_bound_moves_theta_by_at_most_the_bound(unaliased):
    from offer.core.train import make_train

    config = unaliased.defaults.replace(episodes=1, eval_every=1, eval_episodes=1, max_step=0.01)
    trainer = make_train(unaliased, config)
    states = jax.jit(jax.vmap(trainer.init))(jax.random.split(jax.random.PRNGKey(0), 3))
    moved, _ = jax.jit(trainer.chunk)(states)
    step = np.linalg.norm(np.asarray(moved.theta - states.theta).reshape(3, -1), axis=1)
    assert np.all(step <= 0.01 * (1 + 1e-4)) and np.all(step > 0)
