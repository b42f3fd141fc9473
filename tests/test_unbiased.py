"""Importance weighting keeps the policy gradient unbiased (docs/design.md s.1 and s.9).

For a fixed policy and a proposal far from p, the mean of w g under f must equal the exact mean
under p, sum_z p(z) E[g | z], computed by enumerating the binary z.
"""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from offer.envs import MountainCar, MountainCarParams
from offer.envvars import importance_weight
from offer.tasks.mlp import with_mlp
from testkit.gradients import episode_gradient, returns_to_go

N = 6000


@pytest.mark.slow
@pytest.mark.parametrize("policy", ["linear", "mlp"])
def test_weighted_gradient_is_unbiased(aliased, policy):
    task = dataclasses.replace(aliased, env=MountainCar(MountainCarParams(max_steps=60)))
    task = task.with_p(rare=0.05)
    ev = task.envvars
    rng = np.random.default_rng(0)
    if policy == "linear":
        theta = jnp.asarray(rng.normal(scale=0.5, size=(task.policy.dim, 3)), jnp.float32)
    else:  # a network (autodiff gradients) on the raw observations, far from uniform
        task = with_mlp(task, hidden=(8,), normalize=False)
        theta = task.policy.init(jax.random.PRNGKey(3))
        theta["net"]["out"]["kernel"] = 30.0 * theta["net"]["out"]["kernel"]
    strata = ev.strata()
    # a baseline per stratum (independent pilot episodes) keeps the estimates' noise down
    baseline = jnp.stack(
        [
            jax.vmap(lambda k, z=z: returns_to_go(task, theta, k, jnp.asarray(z)))(
                jax.random.split(jax.random.PRNGKey(30 + s), 500)
            ).mean(0)
            for s, z in enumerate(strata)
        ]
    )
    grad = jax.jit(jax.vmap(lambda k, z: episode_gradient(task, theta, baseline, k, z)))

    # exact combination over the strata, each estimated with z fixed
    per_stratum = [
        grad(jax.random.split(jax.random.PRNGKey(10 + s), N), jnp.tile(jnp.asarray(z), (N, 1)))
        for s, z in enumerate(strata)
    ]
    p_z = ev.stratum_p()
    exact = sum(p * np.asarray(g).mean(0) for p, g in zip(p_z, per_stratum, strict=True))
    exact_var = sum(p**2 * np.asarray(g).var(0) / N for p, g in zip(p_z, per_stratum, strict=True))

    # sampling z from a proposal far from p, with and without the weights
    psi = ev.psi_init(0.5, 1e-3)
    keys = jax.random.split(jax.random.PRNGKey(1), 2 * N)
    z = jax.vmap(ev.sample_f, (0, None))(jax.random.split(jax.random.PRNGKey(2), 2 * N), psi)
    g = np.asarray(grad(keys, z))
    w = np.asarray(jax.vmap(lambda z: importance_weight(ev.log_p(z), ev.log_f(psi, z)))(z))

    # directions to compare along: each stratum's mean gradient from an independent pilot
    # sample (where the signal is), and random ones
    pilot = [
        np.asarray(
            grad(
                jax.random.split(jax.random.PRNGKey(20 + s), N // 4),
                jnp.tile(jnp.asarray(z), (N // 4, 1)),
            )
        ).mean(0)
        for s, z in enumerate(strata)
    ]
    directions = np.concatenate([np.stack(pilot), rng.normal(size=(6, g.shape[1]))])
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    for estimate, must_agree in ((w[:, None] * g, True), (g, False)):
        proj = estimate @ directions.T
        se = np.sqrt(proj.var(0) / proj.shape[0] + directions**2 @ exact_var)
        z_scores = np.abs(proj.mean(0) - directions @ exact) / se
        if must_agree:
            assert np.all(z_scores < 4), z_scores
        else:  # the test has power: without the weights the mean is badly off
            assert np.max(z_scores) > 5, z_scores  # p < 1e-6 by chance


@pytest.mark.slow
def test_weighted_gradient_is_unbiased_under_a_continuous_proposal():
    """Mean of w g under a shifted, wider Normal proposal equals a large-sample mean under p."""
    import offer

    task = offer.make("robot-arm-continuous")
    ev = task.envvars
    rng = np.random.default_rng(1)
    theta = jnp.asarray(rng.normal(scale=0.3, size=(task.policy.dim, 3)), jnp.float32)
    # a baseline per quadrature cell (independent pilot episodes) keeps the noise down
    baseline = jnp.stack(
        [
            jax.vmap(lambda k, z=z: returns_to_go(task, theta, k, jnp.asarray(z)))(
                jax.random.split(jax.random.PRNGKey(50 + s), 300)
            ).mean(0)
            for s, z in enumerate(ev.strata())
        ]
    )
    grad = jax.jit(jax.vmap(lambda k, z: episode_gradient(task, theta, baseline, k, z)))
    n_p, n_f = 40000, 20000

    def draw(psi, n, seed):
        z = jax.vmap(ev.sample_f, (0, None))(jax.random.split(jax.random.PRNGKey(seed), n), psi)
        return z, np.asarray(grad(jax.random.split(jax.random.PRNGKey(seed + 1), n), z))

    _, g_p = draw(ev.psi_true(), n_p, 10)
    psi = jnp.asarray([2.0, np.log(1.2)], jnp.float32)
    z_f, g_f = draw(psi, n_f, 20)
    w = np.asarray(jax.vmap(lambda z: importance_weight(ev.log_p(z), ev.log_f(psi, z)))(z_f))
    np.testing.assert_allclose(w.mean(), 1.0, atol=4 * w.std() / np.sqrt(n_f))

    # directions from independent pilot samples: under p, and with the wall fixed near the arm
    _, pilot = draw(ev.psi_true(), 4000, 30)
    near = np.asarray(
        grad(jax.random.split(jax.random.PRNGKey(40), 4000), jnp.full((4000, 1), 1.3))
    )
    directions = np.concatenate(
        [pilot.mean(0)[None], near.mean(0)[None], rng.normal(size=(4, g_p.shape[1]))]
    )
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    exact, exact_var = (g_p @ directions.T).mean(0), (g_p @ directions.T).var(0) / n_p
    for estimate, must_agree in ((w[:, None] * g_f, True), (g_f, False)):
        proj = estimate @ directions.T
        z_scores = np.abs(proj.mean(0) - exact) / np.sqrt(proj.var(0) / n_f + exact_var)
        if must_agree:
            assert np.all(z_scores < 4), z_scores
        else:
            assert np.max(z_scores) > 5, z_scores  # p < 1e-6 by chance
