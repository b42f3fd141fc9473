"""The optimised rollout (early stop, blocks, shared theta) equals a plain fixed-length scan."""

import dataclasses
import importlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import offer
import offer.core.rollout as rollout_module
from offer.core.rollout import (
    BLOCK,
    Trajectory,
    block_steps,
    blockwise,
    episode_noise,
    padded_steps,
    rollout_batch,
)
from offer.policies import categorical_from_uniform


def plain_rollout(key, task, theta, z):
    """The obvious version: one episode, a scan over every step up to the cap."""
    env, features, policy = task.env, task.features, task.policy
    key_reset, key_env, noise = episode_noise(key, task, env.max_steps)

    def body(state, t):
        idx, val = features(env.observation(state))
        action, dist = policy.act(theta, idx, val, noise[t])
        alive = ~state.done
        state, penalty, _ = env.step(jax.random.fold_in(key_env, t), state, action)
        return state, (idx, val, action, dist, penalty, alive.astype(jnp.float32))

    state = env.reset(key_reset, z)
    _, out = jax.lax.scan(body, state, jnp.arange(env.max_steps))
    return Trajectory(*out, z)


def plain_rollout_batch(keys, task, theta, z, owner=None):
    owner = jnp.arange(keys.shape[0]) if owner is None else owner
    return jax.vmap(plain_rollout, (0, None, 0, 0))(keys, task, theta[owner], z)


# one case in the default suite, the rest in the slow suite
# (issue 41: the default suite's four minutes)
@pytest.mark.parametrize(
    "task_name,goal",
    [
        ("mountain-car-unaliased", 0.5),
        pytest.param("mountain-car-aliased", 0.5, marks=pytest.mark.slow),
        pytest.param("mountain-car-aliased", -0.35, marks=pytest.mark.slow),
    ],
)
def test_rollout_batch_equals_plain_scan(task_name, goal):
    task = offer.make(task_name)
    # a near goal makes every episode end early, at different times, so the loop stops early
    params = dataclasses.replace(task.env.params, goal_position=goal)
    task = dataclasses.replace(task, env=dataclasses.replace(task.env, params=params))
    rng = np.random.default_rng(0)
    theta = jnp.asarray(rng.normal(scale=0.3, size=(3, task.policy.dim, 3)), jnp.float32)
    keys = jax.random.split(jax.random.PRNGKey(0), 12)
    z = jnp.asarray(rng.integers(2, size=(12, 1)), jnp.float32)
    owner = jnp.asarray(rng.integers(3, size=12))
    fast = jax.jit(rollout_batch, static_argnums=1)(keys, task, theta, z, owner)
    slow = jax.jit(plain_rollout_batch, static_argnums=1)(keys, task, theta, z, owner)
    lengths = np.asarray(slow.mask).sum(axis=1)
    if goal < 0:
        assert lengths.max() < task.env.max_steps - 25 and len(set(lengths)) > 3
    taken = np.asarray(slow.mask) > 0
    for name, a, b in zip(Trajectory._fields, fast, slow, strict=True):
        a, b = np.asarray(a), np.asarray(b)
        if name in ("idx", "val", "action", "dist"):  # after the end: padding of no meaning
            a, b = a[taken], b[taken]
        np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-6, err_msg=name)


@dataclasses.dataclass(frozen=True)
class UpFront(offer.policies.LinearSoftmax):
    """The same policy, its noise drawn for the whole episode up front."""

    def noise_block(self, key, start, steps):
        return None


def test_the_noise_drawn_block_by_block_gives_the_up_front_trajectories_bit_for_bit():
    task = offer.make("mountain-car-aliased")
    params = dataclasses.replace(task.env.params, goal_position=-0.35)  # ragged, short episodes
    task = dataclasses.replace(task, env=dataclasses.replace(task.env, params=params))
    up_front = dataclasses.replace(task, policy=UpFront(task.policy.dim, task.policy.n_actions))
    rng = np.random.default_rng(1)
    theta = jnp.asarray(rng.normal(scale=0.3, size=(16, task.policy.dim, 3)), jnp.float32)
    keys = jax.random.split(jax.random.PRNGKey(2), 16)
    z = jnp.asarray(rng.integers(2, size=(16, 1)), jnp.float32)
    assert blockwise(task, keys[0]) and not blockwise(up_front, keys[0])
    roll = jax.jit(rollout_batch, static_argnums=1)
    blocks, whole = roll(keys, task, theta, z), roll(keys, up_front, theta, z)
    lengths = np.asarray(whole.mask).sum(axis=1)
    block = block_steps(task.env.max_steps)
    assert len(set(lengths)) > 3 and lengths.max() > 3 * block  # ragged, over several blocks
    for name, a, b in zip(Trajectory._fields, blocks, whole, strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b), err_msg=name)


def test_a_cap_is_split_into_as_few_equal_blocks_as_cover_it():
    for horizon in range(1, 2001):
        block, padded = block_steps(horizon), padded_steps(horizon)
        blocks = padded // block
        assert padded % block == 0 and 1 <= block <= BLOCK
        assert blocks == -(-horizon // BLOCK)  # no more blocks than BLOCK-long ones would take
        assert 0 <= padded - horizon < blocks  # padding: less than a step per block
        if horizon % BLOCK == 0:
            assert block == BLOCK


def _capped_tasks():
    """Caps that are not a multiple of BLOCK: the arms' 30 steps (Gaussian noise, drawn up
    front), with a wall flag and a wall position, and mountain car cut to 130 steps with a near
    goal (softmax noise, drawn block by block); z ends some episodes early in each."""
    arm, arm_continuous = offer.make("robot-arm"), offer.make("robot-arm-continuous")
    car = offer.make("mountain-car-aliased")
    params = dataclasses.replace(car.env.params, goal_position=-0.35, max_steps=130)
    car = dataclasses.replace(car, env=dataclasses.replace(car.env, params=params))
    return [
        pytest.param(arm, lambda rng, n: rng.integers(2, size=n), False, id="robot-arm"),
        pytest.param(
            arm_continuous, lambda rng, n: rng.uniform(0.5, 1.5, n), False, id="arm-continuous"
        ),
        pytest.param(car, lambda rng, n: rng.integers(2, size=n), True, id="mountain-car-130"),
    ]


@pytest.mark.slow
@pytest.mark.parametrize("task,walls,by_block", _capped_tasks())
def test_how_the_cap_is_split_into_blocks_changes_no_number(task, walls, by_block, monkeypatch):
    """The cap in the default blocks (the arms: 2 of 15), in blocks of at most 6 and of at most
    30, and as before equal blocks (blocks of 25, the arms' noise drawn for 50 steps): the same
    trajectories bit for bit."""
    rng = np.random.default_rng(3)
    runs, cap = 16, task.env.max_steps
    theta = jax.vmap(task.policy.init)(jax.random.split(jax.random.PRNGKey(4), runs))
    theta = jax.tree.map(lambda t: t + 0.3 * rng.normal(size=t.shape).astype(t.dtype), theta)
    keys = jax.random.split(jax.random.PRNGKey(5), runs)
    z = jnp.asarray(walls(rng, runs)[:, None], jnp.float32)
    variants = {
        "default": {},
        "at most 6": {"BLOCK": 6},
        "at most 30": {"BLOCK": 30},
        "blocks of 25": {"block_steps": lambda horizon: min(horizon, BLOCK)},
    }
    out, sizes = {}, {}
    for label, patches in variants.items():
        for name, value in patches.items():
            monkeypatch.setattr(rollout_module, name, value)
        sizes[label] = rollout_module.block_steps(cap)

        def roll(k, th, z):  # a fresh function each time: jit's cache would keep the first trace
            return rollout_batch(k, task, th, z)

        assert f"length={sizes[label]}" in str(jax.make_jaxpr(roll)(keys, theta, z)), label
        out[label] = jax.jit(roll)(keys, theta, z)
        monkeypatch.undo()
    assert len(set(sizes.values())) == 4  # four ways to split the cap
    assert rollout_module.padded_steps(cap) < -(-cap // BLOCK) * BLOCK  # less padding than before
    assert blockwise(task, keys[0]) == by_block
    taken = np.asarray(out["default"].mask) > 0
    lengths = taken.sum(axis=1)
    assert lengths.min() < sizes["default"] < lengths.max()  # ragged: the loop stops early
    for label in list(variants)[1:]:
        for name, a, b in zip(Trajectory._fields, out["default"], out[label], strict=True):
            a, b = np.asarray(a), np.asarray(b)
            if name in ("idx", "val", "action", "dist"):  # after the end: padding of no meaning
                a, b = a[taken], b[taken]
            np.testing.assert_array_equal(a, b, err_msg=f"{name}, {label}")


def test_sample_action_is_categorical(key):
    pi = jnp.array([0.2, 0.5, 0.3])
    u = jax.random.uniform(key, (30000,))
    actions = np.asarray(jax.vmap(categorical_from_uniform, (None, 0))(pi, u))
    freq = np.bincount(actions, minlength=3) / actions.size
    se = np.sqrt(np.asarray(pi) * (1 - np.asarray(pi)) / actions.size)
    assert np.all(np.abs(freq - np.asarray(pi)) < 4 * se)


@pytest.mark.slow
def test_training_curves_equal_those_of_the_plain_rollout(monkeypatch):
    """No optimisation changes the algorithm: same seed, same curves."""
    task = offer.make("mountain-car-unaliased")
    config = offer.Config(episodes=30, eval_every=10, eval_episodes=3, batch_size=2)
    fast = offer.train(task, config, runs=4, seed=3)
    for module in ("offer.core.train", "offer.core.evaluate"):
        monkeypatch.setattr(importlib.import_module(module), "rollout_batch", plain_rollout_batch)
    slow = offer.train(task, config, runs=4, seed=3)
    for field in ("env_steps", "penalty", "penalty_strata", "q"):
        np.testing.assert_allclose(getattr(fast, field), getattr(slow, field), rtol=1e-5)


@pytest.mark.slow
def test_splitting_runs_over_devices_changes_nothing():
    if len(jax.local_devices()) < 2:
        pytest.skip("needs two devices (conftest sets XLA_FLAGS for the CPU)")
    task = offer.make("mountain-car-aliased")
    config = offer.Config(episodes=20, eval_every=10, eval_episodes=2)
    one = offer.train(task, config, runs=4, seed=1, devices=1)
    two = offer.train(task, config, runs=4, seed=1, devices=2)
    for field in ("env_steps", "penalty", "penalty_strata", "q"):
        np.testing.assert_allclose(getattr(one, field), getattr(two, field), rtol=1e-6)
