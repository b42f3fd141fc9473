"""EPOpt-eps: the worst eps of each batch by episode penalty, weighted N/k; eps = 1 is pg."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import offer
import offer.algos.epopt  # noqa: F401 - registers "epopt"
from offer.algos.epopt import EPOPT, cvar_weights, episode_penalties, kept_count
from offer.core.algorithm import with_algorithm
from offer.core.critics import make_critic
from offer.core.learner import weighted_mean
from offer.core.primary import gradient_and_hessian
from offer.core.rollout import Trajectory, rollout_batch
from offer.core.train import make_train
from offer.envs import MountainCar, MountainCarParams

SMALL = offer.Config(episodes=6, eval_every=3, eval_episodes=4)


@pytest.fixture(scope="module")
def short_task() -> offer.Task:
    task = offer.make("mountain-car-unaliased")
    return dataclasses.replace(task, env=MountainCar(MountainCarParams(max_steps=60)))


def batch(step_penalties: np.ndarray, mask: np.ndarray) -> Trajectory:
    """A batch of N trajectories of T steps with these per-step penalties and masks."""
    n, t = step_penalties.shape
    return Trajectory(
        idx=jnp.zeros((n, t, 1), jnp.int32),
        val=jnp.zeros((n, t, 1), jnp.float32),
        action=jnp.zeros((n, t), jnp.int32),
        dist=jnp.full((n, t, 3), 1 / 3, jnp.float32),
        penalty=jnp.asarray(step_penalties, jnp.float32),
        mask=jnp.asarray(mask, jnp.float32),
        z=jnp.zeros((n, 1), jnp.float32),
    )


def test_kept_count_is_floor_of_eps_n() -> None:
    assert kept_count(20, 0.1) == 2
    assert kept_count(4, 1.0) == 4
    assert kept_count(10, 0.25) == 2
    assert kept_count(100, 0.29) == 29  # 28.999999999999996 in floating point
    assert kept_count(3, 1 / 3) == 1
    assert with_algorithm(offer.Config(), "epopt").batch_size == 20
    with pytest.raises(offer.ConfigError, match="batch_size must be at least 10"):
        offer.Config().replace(algo="epopt", batch_size=9)


def test_weights_keep_exactly_the_top_k_ties_to_the_lower_index() -> None:
    totals = np.array([5.0, 7.0, 7.0, 1.0, 7.0, 3.0, 9.0, 0.0, 7.0, 2.0])
    steps = np.zeros((10, 4))
    steps[:, 0], steps[:, 1] = totals - 1.0, 1.0
    mask = np.ones((10, 4))
    mask[:, 3] = 0.0
    steps[:, 3] = 100.0  # a step not taken counts for nothing
    trajs = batch(steps, mask)
    np.testing.assert_array_equal(episode_penalties(trajs), totals)
    config = offer.Config(batch_size=10, epopt_epsilon=0.3)
    w = np.asarray(jax.jit(lambda t: EPOPT.weights(None, config, None, t))(trajs))
    expected = np.zeros(10, np.float32)
    expected[[6, 1, 2]] = np.float32(10 / 3)  # 9, then the first two of the four 7s
    np.testing.assert_array_equal(w, expected)
    # every penalty tied: the first k episodes
    tied = batch(np.ones((10, 4)), np.ones((10, 4)))
    w = np.asarray(EPOPT.weights(None, config, None, tied))
    np.testing.assert_array_equal(np.flatnonzero(w), [0, 1, 2])
    # k = N: every episode at weight 1, by the shortcut and by the selection alike
    everything = offer.Config(batch_size=10, epopt_epsilon=1.0)
    np.testing.assert_array_equal(EPOPT.weights(None, everything, None, trajs), np.ones(10))
    np.testing.assert_array_equal(cvar_weights(jnp.asarray(totals), 10), np.ones(10))


def test_two_worst_of_twenty_carry_the_whole_gradient(short_task: offer.Task) -> None:
    config = with_algorithm(offer.Config(), "epopt")
    assert (config.batch_size, config.epopt_epsilon) == (20, 0.1)
    trainer = make_train(short_task, config)
    ev, policy = short_task.envvars, short_task.policy
    critic = make_critic(config, ev.n_strata, short_task.env.max_steps, policy.dim)
    runs, m = 3, config.batch_size

    def one_run(state, trajs):
        """One run's weights, per-episode gradients g_raw and weighted gradient, as ``learn``."""
        strata = jax.vmap(ev.stratum_index)(trajs.z)
        u, q, _ = critic.advantages(state.critic, trajs, strata)
        w = EPOPT.weights(ev, config, state.psi, trajs)
        g_raw, _ = jax.vmap(gradient_and_hessian, (None, None, 0, 0, 0, None, None))(
            policy, state.theta, trajs, u, q, config.gamma, None
        )
        return w, g_raw, weighted_mean(w, g_raw), episode_penalties(trajs)

    @jax.jit
    def iteration(key):
        states = jax.vmap(trainer.init)(jax.random.split(key, runs))
        states, keys, z, owner = trainer.draw(states)
        trajs = rollout_batch(keys, short_task, states.theta, z, owner)
        trajs = jax.tree.map(lambda x: x.reshape(runs, m, *x.shape[1:]), trajs)
        return jax.vmap(one_run)(states, trajs)

    w, g_raw, g, penalties = jax.device_get(iteration(jax.random.PRNGKey(5)))
    assert np.all((w != 0).sum(axis=1) == 2) and np.all(w[w != 0] == 10.0)
    for r in range(runs):
        worst = np.argsort(-penalties[r], kind="stable")[:2]
        assert penalties[r][worst].min() >= np.delete(penalties[r], worst).max()
        np.testing.assert_array_equal(np.flatnonzero(w[r]), np.sort(worst))
        np.testing.assert_allclose(g[r], g_raw[r][worst].mean(axis=0), rtol=1e-5, atol=1e-7)


@pytest.mark.slow  # a training or an enumeration: CI runs it with -m slow
def test_eps_one_is_pg_number_for_number(short_task: offer.Task) -> None:
    config = SMALL.replace(batch_size=4, epopt_epsilon=1.0)
    pg = offer.train(short_task, config.replace(algo="pg"), runs=2)
    ep = offer.train(short_task, config.replace(algo="epopt"), runs=2)
    for field in ("env_steps", "penalty", "penalty_strata", "eval_se", "q"):
        np.testing.assert_array_equal(getattr(pg, field), getattr(ep, field))
    for a, b in zip(
        jax.tree.leaves(pg.final_state.theta), jax.tree.leaves(ep.final_state.theta), strict=True
    ):
        np.testing.assert_array_equal(a, b)


@pytest.mark.slow
def test_defaults_train_to_a_finite_penalty() -> None:
    task = offer.make("mountain-car-unaliased")
    config = with_algorithm(SMALL, "epopt")
    curves = offer.train(task, config, runs=2)
    assert curves.algo == "epopt" and curves.penalty.shape == (2, 3)
    assert np.all(np.isfinite(curves.penalty))
    np.testing.assert_allclose(curves.q, 0.01, rtol=1e-5)  # f stays p
    np.testing.assert_allclose(curves.ess_fraction[:, 1:], 0.1, rtol=1e-5)  # k / N
