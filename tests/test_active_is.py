"""Active importance sampling on z (algos/active_is.py): unbiased weighted gradients under its
defensive mixture, the cross-entropy fit reaching f* on test_secondary's synthetic problem, its
weights bounded by 1/lam in training, and each family's weighted moment match in closed form."""

import itertools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

import offer
from offer.algos.active_is import ACTIVE_IS
from offer.algos.offer import OFFER
from offer.core.algorithm import with_algorithm
from offer.core.defensive import log_f_defensive
from offer.envvars import Bernoulli, Beta, Categorical, Normal, Product, Uncontrolled
from testkit.gradients import episode_gradient, returns_to_go
from testkit.rare_flag import EV, SEEDS

LAM = 0.1
CONFIG = offer.Config().replace(algo="active-is", defensive=LAM)
ADAM = optax.adam(0.05)  # what train.py hands the proposal step; active-is never steps it


def start(psi):
    """active-is's own proposal state at the start (S = 0)."""
    return ACTIVE_IS.proposal_state(ADAM, psi)


DISCRETE = Product(kind=Categorical((0.7, 0.2, 0.1)), rare=Bernoulli(0.02))


class Batch(NamedTuple):
    """The part of a Trajectory batch that ``weights`` reads."""

    z: jax.Array


def test_registered_with_a_defensive_default_and_offer_s_sampling_and_weights():
    """with_algorithm applies lam = 0.1; sample and weights are OFFER's under the same lam."""
    config = with_algorithm(offer.Config(), "active-is")
    assert (config.algo, config.defensive) == ("active-is", 0.1)
    with pytest.raises(offer.ConfigError, match="defensive"):
        offer.Config().replace(algo="active-is")
    psi = DISCRETE.psi_init(0.5, 1e-3) + jnp.linspace(-1.0, 1.5, DISCRETE.psi_size)
    keys = jax.random.split(jax.random.PRNGKey(0), 64)
    z = jax.vmap(lambda k: ACTIVE_IS.sample(DISCRETE, config, k, psi))(keys)
    np.testing.assert_array_equal(
        z, jax.vmap(lambda k: OFFER.sample(DISCRETE, config, k, psi))(keys)
    )
    np.testing.assert_array_equal(
        ACTIVE_IS.weights(DISCRETE, config, psi, Batch(z)),
        OFFER.weights(DISCRETE, config, psi, Batch(z)),
    )
    np.testing.assert_array_equal(
        ACTIVE_IS.psi_init(DISCRETE, config), OFFER.psi_init(DISCRETE, config)
    )


# --- (a) unbiased weighted gradients under the mixture ----------------------------------------


def fitted_discrete_psi():
    """A proposal active-is fitted itself: 50 steps on batches where the rare values' ||g||
    is 30 times the others', so f_psi moves far from p."""
    config = CONFIG.replace(active_rate=0.3)

    def body(carry, key):
        psi, state = carry
        z = jax.vmap(lambda k: ACTIVE_IS.sample(DISCRETE, config, k, psi))(
            jax.random.split(key, 16)
        )
        g2 = jnp.where((z[:, 0] == 2) | (z[:, 1] == 1), 900.0, 1.0)
        w = ACTIVE_IS.weights(DISCRETE, config, psi, Batch(z))
        return ACTIVE_IS.proposal_step(DISCRETE, config, ADAM, state, psi, z, w, g2), None

    psi = ACTIVE_IS.psi_init(DISCRETE, config)
    keys = jax.random.split(jax.random.PRNGKey(5), 50)
    (psi, _), _ = jax.jit(lambda k: jax.lax.scan(body, (psi, start(psi)), k))(keys)
    return psi


def test_weighted_gradient_is_unbiased_by_exact_enumeration():
    """Over the 6 values of a categorical x flag, at a proposal active-is fitted: its draws have
    f_lam's frequencies, sum_z f_lam w g = sum_z p g exactly, every w <= 1/lam, and the Monte
    Carlo mean of w g over 10^5 of its draws is within 4 s.e. of E_p[g] (unweighted: not)."""
    psi = fitted_discrete_psi()
    support = jnp.asarray(list(itertools.product((0.0, 1.0, 2.0), (0.0, 1.0))), jnp.float32)
    g = jnp.stack([support[:, 0] ** 2 + 3.0 * support[:, 1], jnp.sin(support[:, 0])], axis=1)
    p = jnp.exp(jax.vmap(DISCRETE.log_p)(support))
    f_lam = jnp.exp(jax.vmap(log_f_defensive, (None, None, 0, None))(DISCRETE, psi, support, LAM))
    w = ACTIVE_IS.weights(DISCRETE, CONFIG, psi, Batch(support))
    assert f_lam[5] > 5 * p[5]  # the proposal is far from p where ||g|| is large
    np.testing.assert_allclose((f_lam * w) @ g, p @ g, rtol=1e-5)
    assert np.all(w <= 1 / LAM * (1 + 1e-6))

    n = 100_000
    keys = jax.random.split(jax.random.PRNGKey(7), n)
    z = jax.jit(jax.vmap(lambda k: ACTIVE_IS.sample(DISCRETE, CONFIG, k, psi)))(keys)
    cell = np.asarray(2 * z[:, 0] + z[:, 1], np.int64)
    freq = np.bincount(cell, minlength=6) / n
    f_np = np.asarray(f_lam, np.float64)
    assert np.all(np.abs(freq - f_np) < 4 * np.sqrt(f_np * (1 - f_np) / n)), (freq, f_np)
    weights = jax.jit(lambda z: ACTIVE_IS.weights(DISCRETE, CONFIG, psi, Batch(z)))
    w_z = np.asarray(weights(z), np.float64)
    g_z = np.asarray(g, np.float64)[cell]
    exact = np.asarray(p @ g, np.float64)
    for estimate, must_agree in ((w_z[:, None] * g_z, True), (g_z, False)):
        z_scores = np.abs(estimate.mean(0) - exact) / (estimate.std(0, ddof=1) / np.sqrt(n))
        assert np.all(z_scores < 4) if must_agree else np.max(z_scores) > 5, z_scores


@pytest.mark.slow
def test_weighted_policy_gradient_is_unbiased_on_mountain_car(aliased):
    """test_unbiased's check with active-is's draws and weights: episodes of mountain car (p(rare)
    = 0.05) with z from the mixture at a fitted proposal; the mean of w g agrees with the exact
    combination sum_z p(z) E[g | z] (each E[g | z] from N episodes at z) within 4 s.e. along the
    strata's pilot directions and random ones, and the unweighted mean does not."""
    import dataclasses

    from offer.envs import MountainCar, MountainCarParams

    n = 2000
    task = dataclasses.replace(aliased, env=MountainCar(MountainCarParams(max_steps=60)))
    task = task.with_p(rare=0.05)
    ev = task.envvars
    rng = np.random.default_rng(0)
    theta = jnp.asarray(rng.normal(scale=0.5, size=(task.policy.dim, 3)), jnp.float32)
    strata = ev.strata()
    baseline = jnp.stack(
        [
            jax.vmap(lambda k, z=z: returns_to_go(task, theta, k, jnp.asarray(z)))(
                jax.random.split(jax.random.PRNGKey(30 + s), 200)
            ).mean(0)
            for s, z in enumerate(strata)
        ]
    )
    grad = jax.jit(jax.vmap(lambda k, z: episode_gradient(task, theta, baseline, k, z)))

    def at(z, count, seed):
        keys = jax.random.split(jax.random.PRNGKey(seed), count)
        return np.asarray(grad(keys, jnp.tile(jnp.asarray(z), (count, 1))), np.float64)

    per_stratum = [at(z, n, 10 + s) for s, z in enumerate(strata)]
    p_z = ev.stratum_p()
    exact = sum(p * g.mean(0) for p, g in zip(p_z, per_stratum, strict=True))
    exact_var = sum(p**2 * g.var(0) / n for p, g in zip(p_z, per_stratum, strict=True))

    config = CONFIG
    psi = jnp.asarray([2.0], jnp.float32)  # f_psi(rare) = 0.88, far from p = 0.05
    keys = jax.random.split(jax.random.PRNGKey(2), 2 * n)
    z = jax.jit(jax.vmap(lambda k: ACTIVE_IS.sample(ev, config, k, psi)))(keys)
    g = np.asarray(grad(jax.random.split(jax.random.PRNGKey(1), 2 * n), z), np.float64)
    w = np.asarray(ACTIVE_IS.weights(ev, config, psi, Batch(z)), np.float64)
    assert w.max() <= 1 / LAM * (1 + 1e-6) and np.mean(z[:, 0]) > 0.7

    pilot = [at(z, n // 4, 20 + s).mean(0) for s, z in enumerate(strata)]
    directions = np.concatenate([np.stack(pilot), rng.normal(size=(6, g.shape[1]))])
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    for estimate, must_agree in ((w[:, None] * g, True), (g, False)):
        proj = estimate @ directions.T
        se = np.sqrt(proj.var(0) / proj.shape[0] + directions**2 @ exact_var)
        z_scores = np.abs(proj.mean(0) - directions @ exact) / se
        assert np.all(z_scores < 4) if must_agree else np.max(z_scores) > 5, z_scores


# --- (b) the fit reaches f* on the synthetic problem of tests/test_secondary.py ---------------


def _iterate(key, config, ratio, m, steps, gaussian):
    """proposal_step on batches of m draws from the current mixture: ||g||^2 = 4 sigma_z^2 with
    sigma = ratio for the rare event and 1 otherwise (or g ~ N(0, sigma_z^2 I_4)); f(rare)."""
    psi = ACTIVE_IS.psi_init(EV, config)

    def body(carry, k):
        psi, state = carry
        k_z, k_g = jax.random.split(k)
        z = jax.vmap(lambda kk: ACTIVE_IS.sample(EV, config, kk, psi))(jax.random.split(k_z, m))
        sigma = jnp.where(z[:, 0] > 0.5, ratio, 1.0)
        noise = jnp.sum(jax.random.normal(k_g, (m, 4)) ** 2, axis=1) if gaussian else 4.0
        w = ACTIVE_IS.weights(EV, config, psi, Batch(z))
        psi, state = ACTIVE_IS.proposal_step(EV, config, ADAM, state, psi, z, w, sigma**2 * noise)
        return (psi, state), None

    (psi, _), _ = jax.lax.scan(body, (psi, start(psi)), jax.random.split(key, steps))
    return EV.report(psi)[0]


@pytest.mark.slow  # 32 seeds of the fit: CI runs it with -m slow
@pytest.mark.parametrize(
    "ratio, m, rate, steps, gaussian",
    [
        (1000.0, 1, 0.1, 400, False),  # f* = 0.91, one episode per batch
        (1000.0, 8, 0.1, 400, True),  # g Gaussian: E||g|| | z is sigma_z times a constant
        (10.0, 8, 0.1, 400, False),  # f* = 0.092, below the start
        (10.0, 1, 0.01, 3000, False),  # one episode per batch needs a longer memory here
    ],
)
def test_iterated_fit_converges_to_the_trace_minimising_proposal(ratio, m, rate, steps, gaussian):
    """f* = p ratio / (p ratio + 1 - p) (test_secondary) is the cross-entropy target p E||g||,
    since ||g|| given z is sigma_z times one law: the 32 seeds' final f(rare) average within 4
    s.e. of it, and far from the start 0.5."""
    config = CONFIG.replace(active_rate=rate)
    f_star = 0.01 * ratio / (0.01 * ratio + 0.99)
    keys = jax.random.split(jax.random.PRNGKey(0), SEEDS)
    run = jax.jit(jax.vmap(lambda k: _iterate(k, config, ratio, m, steps, gaussian)))
    final = np.asarray(run(keys), np.float64)
    se = final.std(ddof=1) / np.sqrt(SEEDS)
    assert abs(final.mean() - f_star) < 4 * se, (final.mean(), f_star, se)
    assert abs(final.mean() - 0.5) > 20 * se  # power: it moved


# --- (c) bounded weights in training -----------------------------------------------------------


@pytest.mark.slow
def test_training_keeps_every_weight_below_one_over_lam(unaliased):
    """offer.train with active-is on mountain car: every interval's largest weight is at most
    1/lam, the proposal moved from its start, and the running total weight is positive."""
    config = offer.Config(episodes=40, eval_every=20, eval_episodes=2, batch_size=2)
    curves = offer.train(unaliased, config.replace(algo="active-is", defensive=LAM), runs=2)
    assert np.all(np.isnan(curves.max_w[:, 0]))
    assert np.all(curves.max_w[:, 1:] <= 1 / LAM * (1 + 1e-6)), curves.max_w
    assert np.all(curves.max_w[:, 1:] > 1.0) and np.all(np.isfinite(curves.q))
    assert np.all(curves.q[:, -1, 0] != curves.q[:, 0, 0])
    state = curves.final_state.opt_state
    assert np.all(np.asarray(state) > 0)


# --- (d) each family's weighted moment match, in closed form -----------------------------------

WEIGHTS = np.array([0.5, 2.0, 1.0, 0.0, 3.5], np.float32)
A = WEIGHTS / WEIGHTS.sum()


def _fit(family, psi, z, rate):
    return np.asarray(
        family.weighted_fit(jnp.asarray(psi, jnp.float32), jnp.asarray(z), jnp.asarray(A), rate),
        np.float64,
    )


@pytest.mark.parametrize("rate", [1.0, 0.3])
def test_bernoulli_fit_is_the_weighted_frequency(rate):
    z = np.array([[1.0], [0.0], [1.0], [1.0], [0.0]], np.float32)
    q0 = 0.2
    fit = _fit(Bernoulli(0.01), [np.log(q0 / (1 - q0))], z, rate)
    freq = (0.5 + 1.0) / 7.0  # the weighted share of z = 1; the 0-weight z = 1 does not count
    np.testing.assert_allclose(1 / (1 + np.exp(-fit)), [(1 - rate) * q0 + rate * freq], rtol=1e-5)


@pytest.mark.parametrize("rate", [1.0, 0.3])
def test_categorical_fit_is_the_weighted_frequencies(rate):
    z = np.array([[0.0], [2.0], [0.0], [1.0], [2.0]], np.float32)
    q0 = np.array([0.5, 0.3, 0.2])
    fit = _fit(Categorical((0.8, 0.1, 0.1)), np.log(q0), z, rate)
    freq = np.array([1.5, 0.0, 5.5]) / 7.0
    np.testing.assert_allclose(np.exp(fit), (1 - rate) * q0 + rate * freq, rtol=1e-5, atol=1e-7)


@pytest.mark.parametrize("rate", [1.0, 0.3])
def test_normal_fit_is_the_weighted_mean_and_std(rate):
    """Per entry: at rate 1 the weighted mean and (biased) std; else the moments of the mixture
    (1 - rate) N(mu, s^2) + rate (the weighted batch), from E[z] and E[z^2]."""
    z = np.array([[1.0, -2.0], [2.5, 0.0], [-1.0, 1.0], [40.0, 40.0], [0.5, 3.0]], np.float32)
    mu, s = np.array([0.2, -0.1]), np.array([1.5, 0.7])
    fit = _fit(Normal(0.0, 1.0, shape=(2,)), np.concatenate([mu, np.log(s)]), z, rate)
    z64 = z.astype(np.float64)
    mean = A @ z64
    second = (1 - rate) * (s**2 + mu**2) + rate * (A @ z64**2)
    first = (1 - rate) * mu + rate * mean
    np.testing.assert_allclose(fit[:2], first, rtol=1e-5)
    np.testing.assert_allclose(np.exp(fit[2:]), np.sqrt(second - first**2), rtol=1e-5)
    if rate == 1.0:
        std = np.sqrt(A @ (z64 - mean) ** 2)
        np.testing.assert_allclose(np.exp(fit[2:]), std, rtol=1e-5)


@pytest.mark.parametrize("rate", [1.0, 0.3])
def test_beta_fit_matches_the_mixture_s_mean_and_std(rate):
    """The fitted Beta's mean and std on [low, high] (``report``) are those of the mixture."""
    beta = Beta(2.0, 5.0, low=1.0, high=3.0)
    z = np.array([[1.2], [1.9], [2.6], [2.9], [1.5]], np.float32)
    psi = np.log([1.5, 3.0])
    fit = _fit(beta, psi, z, rate)
    mean0, std0 = np.asarray(beta.report(jnp.asarray(psi, jnp.float32)), np.float64)
    z64 = z[:, 0].astype(np.float64)
    first = (1 - rate) * mean0 + rate * (A @ z64)
    second = (1 - rate) * (std0**2 + mean0**2) + rate * (A @ z64**2)
    got = np.asarray(beta.report(jnp.asarray(fit, jnp.float32)), np.float64)
    np.testing.assert_allclose(got, [first, np.sqrt(second - first**2)], rtol=1e-4)


def test_product_fit_is_its_members_and_an_uncontrolled_one_has_none():
    ev = Product(rare=Bernoulli(0.01), wind=Normal(0.0, 1.0), kind=Uncontrolled(Bernoulli(0.3)))
    rows = [[1.0, 0.3, 0.0], [0.0, -1.0, 1.0], [1.0, 2.0, 1.0], [0.0, 5.0, 0.0], [1.0, 0.1, 1.0]]
    z = jnp.asarray(rows, jnp.float32)
    psi = jnp.asarray([0.0, 0.5, 0.1], jnp.float32)
    a = jnp.asarray(A)
    got = ev.weighted_fit(psi, z, a, 0.4)
    parts = [
        Bernoulli(0.01).weighted_fit(psi[:1], z[:, :1], a, 0.4),
        Normal(0.0, 1.0).weighted_fit(psi[1:], z[:, 1:2], a, 0.4),
    ]
    np.testing.assert_array_equal(got, jnp.concatenate(parts))


def test_proposal_step_weighs_batches_by_their_fit_weight_and_skips_empty_ones():
    """Step 1 (running total 0) mixes the batch in at the rate r; step 2, with 3 times the mean
    fit weight A, at rho = r 3A / ((1 - r) A + r 3A); a batch of zero fit weight keeps psi bit for
    bit and only ages the total; all under jit, in float32."""
    ev, r = Product(wind=Normal(0.0, 1.0)), 0.2
    config = CONFIG.replace(active_rate=r)
    psi = ACTIVE_IS.psi_init(ev, config)  # N(0, 2^2)
    z = jnp.asarray([[0.5], [1.5], [-0.5], [2.5]], jnp.float32)
    w = jnp.asarray([1.0, 0.5, 2.0, 1.0], jnp.float32)
    g2 = jnp.asarray([4.0, 16.0, 1.0, 9.0], jnp.float32)
    fit = w * jnp.sqrt(g2)  # 2, 2, 2, 3: mean A = 2.25
    a = fit / fit.sum()
    step = jax.jit(lambda s, p, z, w, g: ACTIVE_IS.proposal_step(ev, config, ADAM, s, p, z, w, g))

    psi1, state1 = step(start(psi), psi, z, w, g2)
    assert psi1.dtype == jnp.float32
    np.testing.assert_allclose(psi1, ev.project(ev.weighted_fit(psi, z, a, r), 1e-3), rtol=1e-6)
    np.testing.assert_allclose(state1, 2.25, rtol=1e-6)

    psi2, state2 = step(state1, psi1, z, 3.0 * w, g2)
    rho = r * 3 * 2.25 / ((1 - r) * 2.25 + r * 3 * 2.25)
    np.testing.assert_allclose(psi2, ev.project(ev.weighted_fit(psi1, z, a, rho), 1e-3), rtol=1e-6)
    np.testing.assert_allclose(state2, (1 - r) * 2.25 + r * 6.75, rtol=1e-6)

    psi3, state3 = step(state2, psi2, z, jnp.zeros(4), g2)
    np.testing.assert_array_equal(psi3, psi2)
    np.testing.assert_allclose(state3, (1 - r) * state2, rtol=1e-6)
    # the projection applies: a heavy batch far out moves the mean only to mean + 6 std
    far, _ = step(state1, psi1, jnp.full((4, 1), 50.0), w, 1e6 * g2)
    assert float(far[0]) == 6.0 and 0.0 <= float(far[1]) <= np.log(4.0)
