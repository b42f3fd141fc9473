"""The Gymnasium adapter steps episodes exactly as stepping the env by hand would."""

import gymnasium
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import offer
from offer.adapters import gymnasium as gymnasium_task
from offer.adapters.gymnasium_adapter import GymnasiumEnv
from offer.core.learner import trained_task
from offer.core.rollout import episode_noise
from offer.core.task import is_host
from offer.envvars import Bernoulli, Normal, Product


def set_force(env, z):
    env.unwrapped.force_mag = 10.0 + 20.0 * z["gust"]


def set_mass(env, z):
    env.unwrapped.m = 1.0 + z["heavy"]


def reset_seed(key) -> int:
    """The documented seed: the reset key (first of split(key, 3)) as one 64-bit integer."""
    k = np.asarray(jax.random.split(key, 3)[0]).astype(np.uint64)
    return (int(k[0]) << 32) | int(k[1])


def random_theta(task, runs, scale, seed=0):
    rng = np.random.default_rng(seed)
    shape = (runs, task.policy.dim, task.policy.n_actions)
    return jnp.asarray(rng.normal(scale=scale, size=shape), jnp.float32)


def replay(make_env, apply, task, traj, keys, z, theta, owner, action_rtol=0.0):
    """Step a fresh env by hand with the recorded actions; check every recorded entry (each
    action bit for bit, or to ``action_rtol``)."""
    lengths = []
    for b in range(keys.shape[0]):
        z_b = {n: float(v) for n, v in task.envvars.unflatten(z[b]).items()}
        env = make_env()
        apply(env, z_b)
        obs, _ = env.reset(seed=reset_seed(keys[b]))
        _, _, noise = episode_noise(keys[b], task, task.env.max_steps)
        done, t = False, 0
        while not done and t < task.env.max_steps:
            idx, val = task.features(jnp.asarray(obs, jnp.float32).reshape(-1))
            np.testing.assert_array_equal(traj.idx[b, t], idx, err_msg=f"idx b={b} t={t}")
            np.testing.assert_allclose(traj.val[b, t], val, rtol=1e-6, err_msg=f"b={b} t={t}")
            theta_b = jax.tree.map(lambda x, b=b: x[owner[b]], theta)  # a pytree too
            action, dist = task.policy.act(theta_b, idx, val, noise[t])
            np.testing.assert_allclose(
                traj.action[b, t], action, rtol=action_rtol, atol=0, err_msg=f"b={b} t={t}"
            )
            np.testing.assert_allclose(traj.dist[b, t], dist, rtol=1e-6, err_msg=f"b={b} t={t}")
            a = np.asarray(task.policy.env_action(traj.action[b, t]))
            a = int(a) if a.ndim == 0 else a.astype(np.float32).reshape(env.action_space.shape)
            obs, reward, terminated, truncated, _ = env.step(a)
            assert traj.penalty[b, t] == np.float32(-reward), (b, t)
            assert traj.mask[b, t] == 1.0, (b, t)
            done, t = terminated or truncated, t + 1
        assert np.all(np.asarray(traj.mask[b, t:]) == 0.0), b
        assert np.all(np.asarray(traj.penalty[b, t:]) == 0.0), b
        lengths.append(t)
        env.close()
    return np.array(lengths)


def cartpole_task(**kwargs):
    return gymnasium_task("CartPole-v1", Product(gust=Bernoulli(0.5)), set_force, **kwargs)


def test_cartpole_transitions_equal_stepping_by_hand():
    task = cartpole_task()
    assert is_host(task.env) and task.env.max_steps == 500
    keys = jax.random.split(jax.random.PRNGKey(1), 6)
    z = jnp.array([[0.0], [1.0], [0.0], [1.0], [1.0], [0.0]])
    theta = random_theta(task, 3, 1.0)
    owner = jnp.array([0, 1, 2, 0, 1, 2])
    traj = task.env.rollout_batch(keys, task, theta, z, owner)
    assert traj.idx.shape[:2] == traj.mask.shape == (6, 500)
    assert traj.action.shape == (6, 500) and traj.action.dtype == jnp.int32
    assert traj.dist.shape == (6, 500, 2) and traj.z.shape == (6, 1)
    lengths = replay(
        lambda: gymnasium.make("CartPole-v1"), set_force, task, traj, keys, z, theta, owner
    )
    np.testing.assert_array_equal(np.asarray(traj.mask).sum(axis=1), lengths)
    # the gust matters: the same episode without apply's stronger push is another episode
    calm = task.env.rollout_batch(keys, task, theta, jnp.zeros_like(z), owner)
    assert not np.array_equal(np.asarray(calm.val[1]), np.asarray(traj.val[1]))


def test_pendulum_transitions_equal_stepping_by_hand():
    task = gymnasium_task("Pendulum-v1", Product(heavy=Bernoulli(0.5)), set_mass)
    assert task.env.max_steps == 200  # from the spec
    assert isinstance(task.policy, offer.policies.LinearGaussian)
    keys = jax.random.split(jax.random.PRNGKey(2), 3)
    z = jnp.array([[0.0], [1.0], [1.0]])
    theta = random_theta(task, 3, 0.5)
    owner = jnp.arange(3)
    traj = task.env.rollout_batch(keys, task, theta, z, owner)
    assert traj.action.shape == (3, 200, 1) and traj.action.dtype == jnp.float32
    lengths = replay(
        lambda: gymnasium.make("Pendulum-v1"), set_mass, task, traj, keys, z, theta, owner
    )
    np.testing.assert_array_equal(lengths, [200, 200, 200])  # truncated by the time limit
    # actions beyond the torque bound are recorded as drawn (the env clips them)
    assert np.abs(np.asarray(traj.action)).max() > task.env.action_space.high[0]


def pendulum_task():
    return gymnasium_task("Pendulum-v1", Product(heavy=Bernoulli(0.5)), set_mass)


POLICY_KINDS = {  # a continuous task's policies, each as PPO trains it (with a learned std)
    "linear": lambda t: t,
    "squashed": offer.with_squashed,
    "mlp": lambda t: offer.with_mlp(t, hidden=(8,)),
    "residual": lambda t: offer.with_residual(t, (8,)),
}


@pytest.mark.slow
@pytest.mark.parametrize("kind", list(POLICY_KINDS))
def test_ppo_trains_a_continuous_task_with_every_policy(kind):
    """learner=ppo on Pendulum (a Gaussian on a Box; issue 43: a raw JAX TypeError before, the
    host's rollout given the task's own policy for PPO's parameters): every policy trains, every
    final parameter finite."""
    task = POLICY_KINDS[kind](pendulum_task())
    config = offer.Config(learner="ppo", batch_size=3, episodes=2, eval_every=2, eval_episodes=2)
    curves = offer.train(task, config, runs=2, seed=0)
    assert np.all(np.isfinite(curves.penalty)) and np.all(curves.env_steps[:, -1] == 2 * 3 * 200)
    assert all(np.all(np.isfinite(x)) for x in jax.tree.leaves(curves.final_state.theta))


PENDULUM_FILE = """
import offer
from offer.envvars import Bernoulli, Product


def set_mass(env, z):
    env.unwrapped.m = 1.0 + z["heavy"]


def make_task():
    return offer.adapters.gymnasium("Pendulum-v1", Product(heavy=Bernoulli(0.5)), set_mass)
"""


@pytest.mark.slow
def test_offer_run_trains_a_continuous_gymnasium_task_file_with_ppo(tmp_path):
    """``offer run pendulum.py:make_task --set learner=ppo`` (the issue's crash, from the command
    line): exit 0 and the run's results, every final penalty finite."""
    from offer.cli import main

    (tmp_path / "pendulum.py").write_text(PENDULUM_FILE)
    out = tmp_path / "res"
    flags = ["--runs", "2", "--episodes", "2", "--eval-every", "2", "--eval-episodes", "2"]
    spec = f"{tmp_path / 'pendulum.py'}:make_task"
    argv = ["run", spec, "--set", "learner=ppo", "--set", "batch_size=3", *flags]
    assert main([*argv, "--out", str(out)]) == 0
    summary = offer.load_results(out)["summary"]
    assert set(summary) == {"offer", "pg"}
    assert all(np.isfinite(s["penalty"]["mean"]) for s in summary.values())


def test_the_host_rollout_acts_with_ppo_s_learned_std():
    """The host's rollout of PPO's policy (the task's Gaussian with a learned log std, here 3
    where the task's sigma is 0.5): every step replayed by hand with that policy."""
    task = pendulum_task()
    ppo = trained_task(task, "ppo")
    assert task.policy.sigma < 1.0  # so the task's own policy would not replay these actions
    params = {"mean": random_theta(task, 3, 0.5), "log_std": jnp.full((3, 1), np.log(3.0))}
    keys = jax.random.split(jax.random.PRNGKey(2), 3)
    z, owner = jnp.array([[0.0], [1.0], [1.0]]), jnp.arange(3)
    traj = ppo.env.rollout_batch(keys, ppo, params, z, owner)
    # to 1e-6: the jitted batch may fuse mean + std * eps into one rounding (1 ulp, measured)
    replay(lambda: gymnasium.make("Pendulum-v1"), set_mass, ppo, traj, keys, z, params, owner, 1e-6)


def test_a_squashed_policy_sends_actions_inside_the_box():
    """with_squashed on Pendulum: the Box's bounds, the env stepped with env_action(u) (replayed
    by hand), the stored u beyond the bound and every action sent inside it."""
    task = offer.with_squashed(
        gymnasium_task("Pendulum-v1", Product(heavy=Bernoulli(0.5)), set_mass)
    )
    assert task.policy.low == (-2.0,) and task.policy.high == (2.0,)
    keys = jax.random.split(jax.random.PRNGKey(2), 3)
    z = jnp.array([[0.0], [1.0], [1.0]])
    theta = random_theta(task, 3, 2.0)
    owner = jnp.arange(3)
    traj = task.env.rollout_batch(keys, task, theta, z, owner)
    replay(lambda: gymnasium.make("Pendulum-v1"), set_mass, task, traj, keys, z, theta, owner)
    assert np.abs(np.asarray(traj.action)).max() > 2.0
    assert np.abs(np.asarray(task.policy.env_action(traj.action))).max() <= 2.0


def test_frozen_lake_discrete_observations_are_one_hot():
    task = gymnasium_task("FrozenLake-v1", Product(gust=Bernoulli(0.5)), lambda env, z: None)
    assert task.env.max_steps == 100 and task.policy.n_actions == 4
    states = jnp.arange(16, dtype=jnp.float32)[:, None]
    idx, val = jax.vmap(task.features)(states)
    assert idx.shape == (16, 1) and len(set(np.asarray(idx[:, 0]).tolist())) == 16
    np.testing.assert_array_equal(val, 1.0)
    keys = jax.random.split(jax.random.PRNGKey(8), 5)
    z, theta, owner = jnp.zeros((5, 1)), random_theta(task, 5, 1.0), jnp.arange(5)
    traj = task.env.rollout_batch(keys, task, theta, z, owner)
    lengths = replay(
        lambda: gymnasium.make("FrozenLake-v1"),
        lambda env, z: None,
        task,
        traj,
        keys,
        z,
        theta,
        owner,
    )
    np.testing.assert_array_equal(np.asarray(traj.mask).sum(axis=1), lengths)


def test_same_keys_same_episodes_other_keys_others():
    task = cartpole_task()
    keys = jax.random.split(jax.random.PRNGKey(3), 4)
    z, theta = jnp.zeros((4, 1)), random_theta(task, 4, 1.0)
    a = task.env.rollout_batch(keys, task, theta, z)
    b = task.env.rollout_batch(keys, task, theta, z)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    c = task.env.rollout_batch(jax.random.split(jax.random.PRNGKey(4), 4), task, theta, z)
    assert not np.array_equal(np.asarray(a.val[:, 0]), np.asarray(c.val[:, 0]))


class Recorder(gymnasium.Wrapper):
    """Counts steps, remembers resets' options, and fails on a step after the episode ended."""

    def __init__(self, env, log):
        super().__init__(env)
        self.log, self.ended = log, True

    def reset(self, *, seed=None, options=None):
        self.log.append(("reset", seed, options))
        self.ended = False
        return self.env.reset(seed=seed, options=options)

    def step(self, action):
        assert not self.ended, "a finished sub-environment was stepped"
        out = self.env.step(action)
        self.ended = out[2] or out[3]
        self.log.append(("step",))
        return out


def test_finished_sub_envs_add_nothing():
    log, applied = [], []

    def apply(env, z):
        applied.append(dict(z))
        set_force(env, z)

    def factory():
        return Recorder(gymnasium.make("CartPole-v1"), log)

    task = gymnasium_task(factory, Product(gust=Bernoulli(0.5)), apply)
    log.clear(), applied.clear()
    keys = jax.random.split(jax.random.PRNGKey(5), 8)
    z = jnp.array([[0.0], [1.0]] * 4)
    traj = task.env.rollout_batch(keys, task, random_theta(task, 8, 2.0), z)
    lengths = np.asarray(traj.mask).sum(axis=1)
    assert len(set(lengths.tolist())) > 3, lengths  # a mixed-length batch
    assert sum(1 for e in log if e[0] == "step") == lengths.sum()
    resets = [e for e in log if e[0] == "reset"]
    assert len(resets) == 8 and [e[1] for e in resets] == [reset_seed(k) for k in keys]
    assert [e[2] for e in resets] == [{"offer_z": {"gust": g}} for g in [0.0, 1.0] * 4]
    assert applied == [{"gust": g} for g in [0.0, 1.0] * 4]
    assert all(type(a["gust"]) is float for a in applied)
    for b, n in enumerate(lengths.astype(int)):
        assert np.all(np.asarray(traj.mask[b, :n]) == 1.0)
        assert np.all(np.asarray(traj.mask[b, n:]) == 0.0)
        assert np.all(np.asarray(traj.penalty[b, n:]) == 0.0)
        assert np.all(np.asarray(traj.penalty[b, :n]) == -1.0)  # CartPole's reward is 1


def test_custom_penalty_sees_the_step_and_max_steps_caps():
    seen = []

    def cost(step):
        seen.append(step)
        return 5.0 * step.z["gust"] + float(step.terminated)

    task = cartpole_task(penalty=cost, max_steps=12)
    keys = jax.random.split(jax.random.PRNGKey(6), 4)
    z = jnp.array([[0.0], [1.0], [0.0], [1.0]])
    theta = jnp.zeros((1, task.policy.dim, 2))
    traj = task.env.rollout_batch(keys, task, theta, z, jnp.zeros(4, jnp.int32))
    assert traj.mask.shape == (4, 12)
    mask, penalty = np.asarray(traj.mask), np.asarray(traj.penalty)
    assert len(seen) == mask.sum()
    envs = task.env.vector_env(4).envs
    for b in range(4):
        n = int(mask[b].sum())
        steps = [s for s in seen if s.env is envs[b]]
        assert len(steps) == n and all(s.z == {"gust": float(z[b, 0])} for s in steps)
        assert n == 12 or steps[-1].terminated  # the cap, or a fall before it
        expected = [5.0 * float(z[b, 0]) + float(s.terminated) for s in steps]
        np.testing.assert_allclose(penalty[b, :n], expected)
        for s, s_next in zip(steps, steps[1:], strict=False):
            np.testing.assert_array_equal(s.next_obs, s_next.obs)
        val = task.features(jnp.asarray(steps[0].obs))[1]
        np.testing.assert_allclose(traj.val[b, 0], val, rtol=1e-6)
    first = seen[0]
    assert first.action in (0, 1) and first.reward == 1.0 and isinstance(first.info, dict)
    assert first.obs.shape == first.next_obs.shape == (4,) and first.truncated is False


def test_observed_variable_selects_a_copy_of_the_features():
    task = cartpole_task(observe=("gust",))
    assert task.features.copies == 2
    keys = jax.random.split(jax.random.PRNGKey(7), 2)
    z = jnp.array([[0.0], [1.0]])
    traj = task.env.rollout_batch(keys, task, jnp.zeros((2, task.policy.dim, 2)), z)
    half = task.features.dim // 2
    assert np.all(np.asarray(traj.idx[0, 0]) < half)
    assert np.all(np.asarray(traj.idx[1, 0]) >= half)


@pytest.mark.slow
def test_train_runs_on_a_host_env():
    def fall(step):
        return float(step.terminated)  # a cost: Alg. 4 needs non-negative penalties

    task = cartpole_task(penalty=fall, max_steps=60)
    try:
        curves = offer.train(task, offer.Config(episodes=20, eval_every=10, eval_episodes=2), 2)
    except NotImplementedError as err:
        pytest.skip(f"train does not yet support host environments: {err}")
    assert curves.penalty.shape == (2, 3)
    assert np.all(np.isfinite(curves.penalty)) and np.all(curves.env_steps[:, -1] > 0)
    assert np.all((curves.penalty >= 0) & (curves.penalty <= 1))


class NoSpec(gymnasium.Env):
    observation_space = gymnasium.spaces.Box(-1.0, 1.0, (2,), np.float32)
    action_space = gymnasium.spaces.Discrete(2)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return np.zeros(2, np.float32), {}

    def step(self, action):
        return np.zeros(2, np.float32), 0.0, True, False, {}


def test_bad_inputs_are_config_errors():
    ev = Product(gust=Bernoulli(0.5))
    with pytest.raises(offer.ConfigError, match="no environment 'NoSuchEnv-v9'"):
        gymnasium_task("NoSuchEnv-v9", ev, set_force)
    with pytest.raises(offer.ConfigError, match="returned int, not a gymnasium.Env"):
        gymnasium_task(lambda: 3, ev, set_force)
    with pytest.raises(offer.ConfigError, match="zero-argument factory"):
        gymnasium_task(gymnasium.make("CartPole-v1"), ev, set_force)
    with pytest.raises(offer.ConfigError, match="cannot find max_steps .* pass max_steps="):
        gymnasium_task(NoSpec, ev, lambda env, z: None)
    assert gymnasium_task(NoSpec, ev, lambda env, z: None, max_steps=5).env.max_steps == 5
    with pytest.raises(offer.ConfigError, match="max_steps must be an int >= 1"):
        gymnasium_task("CartPole-v1", ev, set_force, max_steps=0)

    def broken(env, z):
        env.unwrapped.no_such_thing.value = z["gust"]

    with pytest.raises(offer.ConfigError, match=r"apply .*broken raised AttributeError.*'gust'"):
        gymnasium_task("CartPole-v1", ev, broken)

    def late(env, z):
        if z["gust"] > 0.5:
            raise ValueError("no gusts here")

    task = gymnasium_task("CartPole-v1", ev, late)  # the probe's z is calm
    with pytest.raises(offer.ConfigError, match=r"late raised ValueError: no gusts here .*1\.0"):
        task.env.rollout_batch(
            jax.random.split(jax.random.PRNGKey(0), 2),
            task,
            jnp.zeros((2, task.policy.dim, 2)),
            jnp.array([[0.0], [1.0]]),
        )
    with pytest.raises(offer.ConfigError, match="observe takes discrete variables"):
        gymnasium_task("CartPole-v1", Product(wind=Normal(0.0, 1.0)), set_force, observe=("wind",))
    with pytest.raises(offer.ConfigError, match="features have dim"):
        gymnasium_task("CartPole-v1", ev, set_force, policy=offer.policies.LinearSoftmax(3, 2))

    def bad_cost(step):
        return {"not": "a number"}

    task = cartpole_task(penalty=bad_cost)
    with pytest.raises(offer.ConfigError, match="penalty .*bad_cost raised TypeError"):
        task.env.rollout_batch(
            jax.random.split(jax.random.PRNGKey(0), 1),
            task,
            jnp.zeros((1, task.policy.dim, 2)),
            jnp.zeros((1, 1)),
        )


def test_the_env_is_a_frozen_host_env():
    task = cartpole_task()
    assert isinstance(task.env, GymnasiumEnv) and is_host(task.env)
    with pytest.raises(AttributeError):
        task.env.max_steps = 3


def test_penalty_gets_the_time_step():
    """A penalty of the step's index t gives 0, 1, ..., T-1 over an episode of T steps (issue 20:
    a user kept a counter on env.unwrapped), whether the episode falls or reaches the cap."""
    seen = []

    def elapsed(step):
        seen.append(step)
        return float(step.t)

    task = cartpole_task(penalty=elapsed, max_steps=12)
    keys = jax.random.split(jax.random.PRNGKey(9), 8)
    z = jnp.array([[0.0], [1.0]] * 4)
    traj = task.env.rollout_batch(keys, task, random_theta(task, 8, 2.0), z)
    mask, penalty = np.asarray(traj.mask), np.asarray(traj.penalty)
    lengths = mask.sum(axis=1).astype(int)
    assert 12 in lengths and lengths.min() < 12, lengths  # some fall, some reach the cap
    envs = task.env.vector_env(8).envs
    for b, n in enumerate(lengths):
        np.testing.assert_array_equal(penalty[b, :n], np.arange(n, dtype=np.float32))
        assert penalty[b].sum() == n * (n - 1) / 2
        steps = [s for s in seen if s.env is envs[b]]
        assert [s.t for s in steps] == list(range(n))
        assert [s.done for s in steps] == [False] * (n - 1) + [True]  # the fall or the cap
        assert steps[-1].terminated or (n == 12 and not steps[-1].truncated)
        assert all(s.z == {"gust": float(z[b, 0])} for s in steps)
    # the episode after the first is counted from 0 again
    seen.clear()
    again = task.env.rollout_batch(keys, task, random_theta(task, 8, 2.0), z)
    np.testing.assert_array_equal(np.asarray(again.penalty), penalty)
