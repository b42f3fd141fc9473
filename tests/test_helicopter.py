"""The helicopter simulator against the 21 golden trajectories of the public reference.

tests/data/helicopter-golden.json (copied from the competition's Python simulator, noise off):
open-loop, saturating, near-hover and closed-loop cases of 1 to 200 steps, both wind models.
Every observation, state, quaternion, error, terminal flag and termination step must match in
float64, states to 1e-9 absolute (a vectorised float64 implementation was measured to stay
within about 1e-11 of the reference over 200 closed-loop steps).
"""

import functools
import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from offer.envs.helicopter import (
    TERMINAL_PENALTY,
    Helicopter,
    HelicopterParams,
    baseline_controller,
    substep_times,
)

GOLDEN = json.loads((Path(__file__).parent / "data" / "helicopter-golden.json").read_text())
CASES = GOLDEN["cases"]
ATOL = 1e-9


PADDED = 200  # every case's actions, padded to the longest, run as one scan per variant


@functools.cache
def _compiled(max_steps, version):
    """The environment without noise and its jitted run over PADDED recorded actions."""
    env = Helicopter(HelicopterParams(max_steps, version, noise_std=(0.0,) * 6))

    def run(z, actions):
        def body(state, action):
            state, cost, ended, traces = env.integrate(jax.random.PRNGKey(0), state, action)
            full = jnp.concatenate([state.velocity, state.position, state.rates])
            return state, (full, state.quat, env.observation(state), cost, ended, traces)

        start = env.reset(jax.random.PRNGKey(0), z)
        return env.observation(start), jax.lax.scan(body, start, actions)[1]

    return jax.jit(run)


@pytest.mark.parametrize("number", range(len(CASES)))
def test_golden_trajectory(number):
    case, steps = CASES[number], CASES[number]["steps"]
    n = len(steps)
    with jax.enable_x64(True):
        run = _compiled(case["max_steps"], case["version"])
        actions = np.zeros((PADDED, 4))
        actions[:n] = [r["action"] for r in steps]
        first, out = run(jnp.asarray(case["wind_params"], jnp.float64), jnp.asarray(actions))
        full, quat, obs, cost, ended, (traced_state, traced_quat) = jax.device_get(out)
    assert full.dtype == np.float64
    np.testing.assert_array_equal(first, case["initial"]["obs"])

    def field(name):
        return np.asarray([r[name] for r in steps])

    np.testing.assert_allclose(full[:n], field("state"), rtol=0, atol=ATOL)
    np.testing.assert_allclose(quat[:n], field("quat_xyzw"), rtol=0, atol=ATOL)
    np.testing.assert_allclose(obs[:n], field("obs"), rtol=0, atol=ATOL)
    np.testing.assert_allclose(cost[:n], field("error"), rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(ended[:n], field("terminal"))
    for k, record in enumerate(steps):
        for i, trace in enumerate(record.get("substep_trace", [])):
            want = trace["state_after_position_update"]
            np.testing.assert_allclose(traced_state[k, i], want, rtol=0, atol=ATOL)
            np.testing.assert_allclose(traced_quat[k, i], trace["quat_xyzw"], rtol=0, atol=ATOL)
        if "wind_substeps" in record:
            times = substep_times(case["max_steps"])[record["t"] - 1].tolist()
            assert times == [w["time"] for w in record["wind_substeps"]], (number, record["t"])
    termination = case["termination"]
    if termination["kind"] == "not_terminated_within_recorded_steps":
        assert not ended[:n].any()
    else:
        assert int(np.argmax(ended)) + 1 == termination["step"] == n


def test_a_finished_episode_costs_nothing_more_and_is_frozen():
    env = Helicopter(HelicopterParams(max_steps=3, noise_std=(0.0,) * 6))
    state = env.reset(jax.random.PRNGKey(0), jnp.zeros(2))
    hover = jnp.asarray([0.0, 0.0, 0.0, 0.2327])
    costs = []
    for t in range(5):
        state, cost, done = env.step(jax.random.PRNGKey(t), state, hover)
        costs.append(float(cost))
    assert costs[2] == 0.0 and costs[3:] == [0.0, 0.0]  # the last step's quirk: exactly 0
    assert bool(done) and int(state.time) == 3
    assert TERMINAL_PENALTY == pytest.approx(1748.807998550397, rel=1e-15)


def test_the_noise_is_the_stated_ar1_process():
    """With noise on, each channel's stationary std is (2/3) sigma (0.4 sigma / sqrt(1 - 0.64))."""
    env = Helicopter(HelicopterParams(max_steps=6000))
    state = env.reset(jax.random.PRNGKey(0), jnp.zeros(2))

    def body(noise, key):
        eps = jax.random.normal(key, (6,))
        new = 0.8 * noise + 0.4 * jnp.asarray(env.params.noise_std) * eps
        return new, new

    _, samples = jax.lax.scan(body, state.noise, jax.random.split(jax.random.PRNGKey(1), 20000))
    # the simulator's own update, one step, against the formula with the same key
    new, _, _, _ = env.integrate(jax.random.PRNGKey(5), state, jnp.zeros(4))
    eps = jax.random.normal(jax.random.PRNGKey(5), (6,))
    np.testing.assert_allclose(new.noise, 0.4 * np.asarray(env.params.noise_std) * eps, rtol=1e-6)
    std = np.asarray(samples[1000:]).std(0)
    np.testing.assert_allclose(std, np.asarray(env.params.noise_std) * 2 / 3, rtol=0.05)


def test_the_2009_truncation_moves_2422_of_60000_substeps_early():
    tau = substep_times(6000)
    exact = (np.arange(6000)[:, None] * 10 + np.arange(10)[None, :]) / 100.0
    early = np.argwhere(np.abs(tau - exact) > 1e-9)
    assert len(early) == 2422 and tuple(early[0]) == (5, 8)
    assert tau[5, 8] == 0.57


def _summed_error(env, z):
    def body(state, key):
        state, cost, _ = env.step(key, state, baseline_controller(env.observation(state)))
        return state, cost

    start = env.reset(jax.random.PRNGKey(0), z)
    keys = jax.random.split(jax.random.PRNGKey(1), env.max_steps)
    final, costs = jax.jit(lambda s: jax.lax.scan(body, s, keys))(start)
    return float(jnp.sum(costs)), int(final.time)


def test_a_full_closed_loop_episode_in_float64_and_float32():
    """The baseline controller, no wind, noise off, 6000 steps: summed error 27.2 (the
    reference's figure); float32 stays within 0.5% of float64 over the whole episode."""
    env = Helicopter(HelicopterParams(noise_std=(0.0,) * 6))
    with jax.enable_x64(True):
        exact, steps = _summed_error(env, jnp.zeros(2))
    single, _ = _summed_error(env, jnp.zeros(2))
    assert steps == 6000 and abs(exact - 27.2) < 0.05
    assert abs(single - exact) / exact < 5e-3, (single, exact)
