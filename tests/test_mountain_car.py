"""Mountain car: Gymnasium's dynamics for normal events, the shifted landscape for rare ones."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from gymnasium.envs.classic_control.mountain_car import MountainCarEnv

from offer.envs import MountainCar, MountainCarParams, MountainCarState
from offer.studies import reference

NO_CAP = MountainCarParams(max_steps=10**9)


def _state(position, velocity, rare=0.0, time=0, max_reached=None):
    return MountainCarState(
        jnp.float32(position),
        jnp.float32(velocity),
        jnp.float32(position if max_reached is None else max_reached),
        jnp.int32(time),
        jnp.array([rare], jnp.float32),
        jnp.array(False),
    )


def test_normal_dynamics_equal_gymnasium_step_by_step():
    """From matching states, every transition and termination equals Gymnasium's."""
    ours = MountainCar(NO_CAP)
    step = jax.jit(ours.step)
    gym = MountainCarEnv()
    rng = np.random.default_rng(0)
    key = jax.random.PRNGKey(0)
    for episode in range(20):
        gym.reset(seed=episode)
        # start anywhere, including at the left wall moving left and near the goal
        start = (rng.uniform(-1.2, 0.55), rng.uniform(-0.07, 0.07))
        state = _state(*start)
        gym.unwrapped.state = np.array([float(state.position), float(state.velocity)])
        for _ in range(200):
            action = int(rng.integers(3))
            obs, reward, terminated, _, _ = gym.step(action)
            state, penalty, done = step(key, state, jnp.int32(action))
            np.testing.assert_allclose([state.position, state.velocity], obs, rtol=0, atol=2e-6)
            assert bool(done) == terminated
            assert float(penalty) == -reward
            if terminated:
                break
            gym.unwrapped.state = np.array(
                [float(state.position), float(state.velocity)], np.float64
            )


def test_full_episode_from_gymnasium_start_tracks_gymnasium():
    """Whole random-action episodes from Gymnasium's own reset stay on its trajectory."""
    ours = MountainCar(MountainCarParams(max_steps=200))
    step = jax.jit(ours.step)
    gym = MountainCarEnv()
    rng = np.random.default_rng(1)
    for seed in range(5):
        obs, _ = gym.reset(seed=seed)
        state = _state(obs[0], obs[1])
        gym.unwrapped.state = np.array([float(state.position), 0.0])
        for _ in range(200):
            action = int(rng.integers(3))
            obs, _, terminated, _, _ = gym.step(action)
            state, _, done = step(jax.random.PRNGKey(0), state, jnp.int32(action))
            np.testing.assert_allclose([state.position, state.velocity], obs, atol=1e-4)
            if terminated:
                break


def test_reset_matches_gymnasium_start_distribution():
    env = MountainCar()
    keys = jax.random.split(jax.random.PRNGKey(0), 2000)
    states = jax.vmap(env.reset, (0, None))(keys, jnp.zeros(1))
    x = np.asarray(states.position)
    assert x.min() >= -0.6 and x.max() <= -0.4
    assert np.all(np.asarray(states.velocity) == 0)
    # U[-0.6, -0.4] has mean -0.5 and sd 0.2/sqrt(12)
    assert abs(x.mean() + 0.5) < 4 * 0.2 / np.sqrt(12) / np.sqrt(x.size)


@pytest.mark.parametrize("observe_event", [False, True])
def test_both_events_equal_the_numpy_reference(unaliased, observe_event):
    """Rare and normal transitions, penalties and timeouts equal the slow reference."""
    params = dataclasses.replace(MountainCarParams(), max_steps=50)
    env = MountainCar(params, observe_event)
    task = dataclasses.replace(unaliased, env=env)
    step = jax.jit(env.step)
    rng = np.random.default_rng(2)
    for _ in range(40):
        rare = float(rng.integers(2))
        pos, vel = rng.uniform(-1.2, 0.45), rng.uniform(-0.07, 0.07)
        time = int(rng.integers(0, 50))
        high = max(pos, rng.uniform(-1.2, 0.45))
        state = _state(pos, vel, rare, time, high)
        action = int(rng.integers(3))
        new, penalty, done = step(jax.random.PRNGKey(0), state, jnp.int32(action))
        r_pos, r_vel, r_pen, r_done = reference.mountain_car_step(
            task,
            float(state.position),
            float(state.velocity),
            float(state.max_reached),
            time,
            bool(rare),
            action,
        )
        np.testing.assert_allclose([new.position, new.velocity], [r_pos, r_vel], atol=2e-6)
        np.testing.assert_allclose(float(penalty), r_pen, rtol=1e-5)
        assert bool(done) == r_done


def test_rare_event_shifts_the_landscape_and_scales_penalties():
    env = MountainCar(NO_CAP)
    normal, rare = _state(-0.3, 0.0, 0.0), _state(-0.3, 0.0, 1.0)
    key = jax.random.PRNGKey(0)
    n_state, n_pen, _ = env.step(key, normal, jnp.int32(1))
    r_state, r_pen, _ = env.step(key, rare, jnp.int32(1))
    # at rest: dv = -gravity * cos(3 (x - shift))
    np.testing.assert_allclose(float(n_state.velocity), -0.0025 * np.cos(-0.9), rtol=1e-5)
    np.testing.assert_allclose(float(r_state.velocity), -0.0025 * np.cos(3 * -0.55), rtol=1e-5)
    assert float(n_pen) == 1.0 and float(r_pen) == 1000.0


def test_timeout_penalty_and_frozen_state_after_done():
    env = MountainCar(MountainCarParams(max_steps=3))
    state = _state(-0.5, 0.0, 1.0)
    key = jax.random.PRNGKey(0)
    pens = []
    for _ in range(5):
        state, pen, done = env.step(key, state, jnp.int32(1))
        pens.append(float(pen))
    expected = 1000 * (1 + 500 * (0.5 - float(state.max_reached)) / 1.7)
    np.testing.assert_allclose(pens, [1000, 1000, expected, 0, 0], rtol=1e-5)
    assert bool(done) and int(state.time) == 3


def test_four_feature_task_probabilities_and_conditions():
    import offer

    task = offer.make("mountain-car-4feature")
    ev, env = task.envvars, task.env
    strata, p_z = ev.strata(), ev.stratum_p()
    assert strata.shape == (16, 4)
    np.testing.assert_allclose(p_z.sum(), 1.0, rtol=1e-12)
    rare = np.array([float(env.rare(jnp.asarray(z))) for z in strata])
    assert np.all(rare == strata[:, 0] * strata[:, 1])  # rare iff both triggers fire
    np.testing.assert_allclose(p_z[rare == 1].sum(), 0.01, rtol=1e-12)

    key = jax.random.PRNGKey(0)
    step = jax.jit(env.step)

    def velocity_change(z, action, k=key):
        state = env.reset(key, jnp.asarray(z, jnp.float32))._replace(position=jnp.float32(-0.5))
        return float(step(k, state, jnp.int32(action))[0].velocity)

    # slippery: the engine's contribution is scaled by 0.7
    push = velocity_change([0, 0, 0, 0], 2) - velocity_change([0, 0, 0, 0], 1)
    slip = velocity_change([0, 0, 1, 0], 2) - velocity_change([0, 0, 1, 0], 1)
    np.testing.assert_allclose(push, 0.001, rtol=1e-3)
    np.testing.assert_allclose(slip, 0.0007, rtol=1e-3)
    # jittery: Gaussian noise of std 0.0005 on the velocity, absent otherwise
    keys = jax.random.split(key, 4000)
    calm = [velocity_change([0, 0, 0, 0], 1, k) for k in keys[:3]]
    assert len(set(calm)) == 1
    jit = (
        np.array(
            jax.vmap(
                lambda k: (
                    step(
                        k,
                        env.reset(key, jnp.array([0.0, 0, 0, 1]))._replace(
                            position=jnp.float32(-0.5)
                        ),
                        jnp.int32(1),
                    )[0].velocity
                )
            )(keys)
        )
        - calm[0]
    )
    assert abs(jit.mean()) < 4 * 0.0005 / np.sqrt(jit.size)
    assert abs(jit.std() / 0.0005 - 1) < 4 / np.sqrt(2 * jit.size)
