"""Robust OFFER's levers: the defensive mixture f_lam = lam p + (1 - lam) f_psi
(core/defensive.py: a proper density, unbiased weighted estimates by exact enumeration and by
Monte Carlo against closed forms, every weight at most 1/lam, its score autodiff's, lam = 0 the
plain proposal) and the trust region on the primary step (core/primary.bound_step)."""

import itertools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import offer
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


@pytest.mark.slow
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


def test_the_trust_region_keeps_the_direction_and_bounds_by_the_running_scale():
    """core/primary.bound_step against a NumPy reference over a sequence of steps of wildly
    different sizes: each bounded step's norm is min(|step|, ratio x the geometric mean of the
    bounded norms before it, averaged over TRUST_WINDOW), its direction is the step's, and the
    first step is not bounded."""
    from offer.core.primary import TRUST_WINDOW, bound_step, trust_init

    rng = np.random.default_rng(4)
    ratio, state, ref_log, ref_n = 3.0, trust_init(), 0.0, 0
    scales = np.exp(rng.normal(size=250)) * np.where(rng.random(250) < 0.05, 1e4, 1.0)
    scales[0] = 1e-3  # a zero step changes nothing (below)
    clipped = 0
    for i, scale in enumerate(scales):
        step = {
            "w": jnp.asarray(rng.normal(size=(5, 3)) * scale, jnp.float32),
            "b": jnp.asarray(rng.normal(size=3) * scale, jnp.float32),
        }
        if i == 7:
            step = jax.tree.map(jnp.zeros_like, step)
        norm = float(norm_of(step))
        state, bounded = bound_step(state, step, ratio)
        limit = np.inf if ref_n == 0 else ratio * np.exp(ref_log)
        expected = min(norm, limit)
        np.testing.assert_allclose(float(norm_of(bounded)), expected, rtol=2e-4)
        for k in step:  # the same direction: a positive multiple of the unbounded step
            factor = expected / norm if norm > 0 else 1.0
            np.testing.assert_allclose(bounded[k], factor * step[k], rtol=2e-4, atol=1e-30)
        if norm > 0:
            ref_n += 1
            ref_log += (np.log(expected) - ref_log) / min(ref_n, TRUST_WINDOW)
        clipped += norm > limit
    assert clipped >= 10  # the outliers (5% at 10^4 x) were cut
    np.testing.assert_allclose(float(state.log_norm), ref_log, rtol=1e-4, atol=1e-4)


@pytest.mark.slow
def test_training_with_the_trust_region_bounds_theta_s_moves(unaliased):
    """In training, theta's move at every update is at most ratio x the running scale of the
    moves before it (the first one free): the bound acts on the step Alg. 4 takes."""
    from offer.core.train import make_train

    ratio = 1.5
    config = unaliased.defaults.replace(
        episodes=15, eval_every=1, eval_episodes=1, trust_ratio=ratio
    )
    trainer = make_train(unaliased, config)
    states = jax.jit(jax.vmap(trainer.init))(jax.random.split(jax.random.PRNGKey(0), 3))
    chunk = jax.jit(trainer.chunk)
    moves = []
    for _ in range(15):
        moved, _ = chunk(states)
        moves.append(np.linalg.norm(np.asarray(moved.theta - states.theta).reshape(3, -1), axis=1))
        states = moved
    moves = np.asarray(moves, np.float64)  # (updates, runs)
    at_bound = 0
    for run in range(3):
        log_ref, n = 0.0, 0
        for move in moves[:, run]:
            if n:
                assert move <= ratio * np.exp(log_ref) * (1 + 1e-3)
                at_bound += move >= ratio * np.exp(log_ref) * (1 - 1e-3)
            if move > 0:
                n += 1
                log_ref += (np.log(move) - log_ref) / n
    assert np.all(moves.max(axis=0) > 0) and at_bound > 0  # the bound was reached, and held


def test_an_unbounded_config_keeps_the_paper_s_primary_state(unaliased):
    """trust_ratio = 0 adds no state: checkpoints and the faithful numbers are those of before."""
    from offer.core.primary import PrimaryState, make_primary

    primary = make_primary(unaliased.defaults, unaliased.policy)
    assert isinstance(primary.init(unaliased.policy.init(None)), PrimaryState)
    with pytest.raises(offer.ConfigError, match="trust_ratio"):
        unaliased.defaults.replace(trust_ratio=0.5)
