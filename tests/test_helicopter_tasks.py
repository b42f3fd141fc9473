"""The helicopter tasks: the gust, the policy's start, the significance of the rare event, and
the unbiasedness of the weighted gradient on their environment variables (wind x gust)."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.flatten_util import ravel_pytree

import offer
from offer.core.critics import critic_reinforce
from offer.core.primary import gradient_and_hessian
from offer.core.rollout import rollout
from offer.envs.helicopter import (
    BASELINE_GAINS,
    Gust,
    Helicopter,
    HelicopterParams,
    baseline_controller,
    gust_at,
)
from offer.envvars import importance_weight
from offer.policies import LinearGaussian


@pytest.fixture(scope="module")
def gust_task():
    return offer.make("helicopter-gust")


def test_the_baseline_gains_are_the_competitions_controller():
    obs = jax.random.normal(jax.random.PRNGKey(0), (100, 12))
    by_gains = jnp.concatenate([obs, jnp.ones((100, 1))], 1) @ jnp.asarray(BASELINE_GAINS)
    np.testing.assert_allclose(by_gains, jax.vmap(baseline_controller)(obs), atol=1e-6)


def test_the_policy_starts_at_the_baseline_controller(gust_task):
    task = gust_task
    theta = task.policy.init(jax.random.PRNGKey(0))

    def body(state, t):  # along a trajectory, away from the all-zero start
        obs = task.env.observation(state)
        _, mean = task.policy.act(theta, *task.features(obs), jnp.zeros(4))
        state, _, _ = task.env.step(jax.random.PRNGKey(t), state, mean)
        return state, (obs, mean)

    state = task.env.reset(jax.random.PRNGKey(1), jnp.asarray([0.3, -0.2, 0.0]))
    obs, mean = jax.jit(lambda s: jax.lax.scan(body, s, jnp.arange(20))[1])(state)
    np.testing.assert_allclose(mean, jax.vmap(baseline_controller)(obs), atol=1e-6)
    assert float(jnp.abs(obs).max()) > 0.01


def test_a_gust_without_its_flag_in_z_is_refused(gust_task):
    from offer.core.task import TaskError
    from offer.envvars import Normal, Product

    with pytest.raises(TaskError, match="needs z of 3 entries"):
        dataclasses.replace(gust_task, envvars=Product(wind=Normal(0.0, 0.2, shape=(2,))))


def test_a_bad_initial_theta_is_refused():
    with pytest.raises(ValueError, match=r"initial must have shape \(dim, n_actions\) = \(13, 4\)"):
        LinearGaussian(13, 4, sigma=0.1, initial=((0.0,) * 4,) * 12)
    with pytest.raises(ValueError, match="a gust needs duration > 0"):
        Gust(duration=0.0)


def test_the_gust_is_a_one_minus_cosine_pulse():
    gust = jnp.asarray([3.0, -4.0, 10.0])  # peak (3, -4): 5 m/s, onset at 10 s
    at = jax.vmap(lambda tau: gust_at(gust, 4.0, tau))
    tau = jnp.linspace(0.0, 20.0, 20001)
    wind = np.asarray(at(tau))
    inside = (tau > 10.0) & (tau < 14.0)
    assert np.all(wind[~np.asarray(inside)] == 0.0) and np.all(wind[:, 2] == 0.0)
    np.testing.assert_allclose(at(jnp.asarray([12.0]))[0], [3.0, -4.0, 0.0], rtol=1e-6)
    # the pulse's integral is peak x duration / 2
    np.testing.assert_allclose(wind[:, :2].sum(0) * 0.001, [6.0, -8.0], rtol=1e-3)


@pytest.mark.slow
def test_the_gust_is_drawn_per_episode_and_absent_without_its_flag(gust_task):
    env, g = gust_task.env, gust_task.env.gust
    keys = jax.random.split(jax.random.PRNGKey(0), 4000)
    states = jax.vmap(env.reset, (0, None))(keys, jnp.asarray([0.1, 0.2, 1.0]))
    peak, onset = np.asarray(states.gust[:, :2]), np.asarray(states.gust[:, 2])
    np.testing.assert_allclose(np.linalg.norm(peak, axis=1), g.speed, rtol=1e-5)
    assert onset.min() >= g.earliest and onset.max() <= g.latest
    # uniform directions and onsets: means within 4 standard errors
    n = len(onset)
    assert np.all(np.abs(peak.mean(0)) < 4 * g.speed / np.sqrt(2 * n))
    width = g.latest - g.earliest
    assert abs(onset.mean() - (g.earliest + g.latest) / 2) < 4 * width / np.sqrt(12 * n)
    # a calm episode of the gust task is the hover task's episode (to rounding: XLA fuses the
    # two programs' arithmetic differently)
    hover = offer.make("helicopter-hover")
    z = jnp.asarray([0.2, -0.1, 0.0])

    def costs(task, z):
        return rollout(jax.random.PRNGKey(3), task, task.policy.init(None), z).penalty

    np.testing.assert_allclose(costs(gust_task, z), costs(hover, z[:2]), rtol=1e-5)


def test_noise_off_is_deterministic_and_noise_on_is_not():
    def total(env, key):
        state = env.reset(key, jnp.asarray([0.3, -0.4]))

        def body(state, t):
            action = baseline_controller(env.observation(state))
            state, cost, _ = env.step(jax.random.fold_in(key, t), state, action)
            return state, cost

        return jnp.sum(jax.lax.scan(body, state, jnp.arange(env.max_steps))[1])

    keys = jax.random.split(jax.random.PRNGKey(0), 8)
    quiet = Helicopter(HelicopterParams(max_steps=200, noise_std=(0.0,) * 6))
    noisy = Helicopter(HelicopterParams(max_steps=200))
    assert len(set(np.asarray(jax.vmap(lambda k: total(quiet, k))(keys)).tolist())) == 1
    assert len(set(np.asarray(jax.vmap(lambda k: total(noisy, k))(keys)).tolist())) == 8


def _baseline_totals(env, z, seed):
    """Summed cost and steps flown of the baseline controller's episodes, one per z row."""

    def episode(key, z):
        state = env.reset(jax.random.fold_in(key, 1), z)

        def body(carry, t):
            state, total = carry
            action = baseline_controller(env.observation(state))
            state, cost, _ = env.step(jax.random.fold_in(key, t), state, action)
            return (state, total + cost), None

        (state, total), _ = jax.lax.scan(body, (state, 0.0), jnp.arange(env.max_steps))
        return total, state.time

    keys = jax.random.split(jax.random.PRNGKey(seed), z.shape[0])
    return jax.device_get(jax.jit(jax.vmap(episode))(keys, z))


def test_the_baseline_controller_hovers_a_full_noisy_episode_without_wind():
    """Noise on, no wind, 6000 steps: airborne throughout, summed error of the order the
    reference reports (960-1050 over three seeds; our noise draws differ from its)."""
    env = Helicopter(HelicopterParams(max_steps=6000))
    totals, flown = _baseline_totals(env, jnp.zeros((8, 2)), seed=0)
    assert np.all(flown == 6000)
    assert np.all((totals > 700) & (totals < 1400)), totals


@pytest.mark.slow
def test_the_gust_is_a_significant_rare_event(gust_task):
    """Before any learning: the baseline controller never crashes in calm episodes, crashes in
    a large fraction of gust episodes, and p x (cost in gusts) exceeds (1 - p) x (cost in calm),
    each with 3 standard errors to spare (the significance of the rare event, as for the arm)."""
    task, n = gust_task, 256
    z_calm = jax.vmap(task.envvars.sample_p)(jax.random.split(jax.random.PRNGKey(1), n))
    z_calm, z_gust = z_calm.at[:, 2].set(0.0), z_calm.at[:, 2].set(1.0)
    calm, calm_flown = _baseline_totals(task.env, z_calm, seed=2)
    gust, gust_flown = _baseline_totals(task.env, z_gust, seed=2)
    steps = task.env.max_steps
    assert np.all(calm_flown == steps)
    crashed = np.mean(gust_flown < steps)
    assert crashed - 3 * np.sqrt(crashed * (1 - crashed) / n) > 0.2, crashed
    p = float(task.envvars.members["gust"].p)
    low = p * (gust.mean() - 3 * gust.std() / np.sqrt(n))
    high = (1 - p) * (calm.mean() + 3 * calm.std() / np.sqrt(n))
    assert low > high, (low, high)


@pytest.mark.slow
def test_the_weighted_gradient_is_unbiased_on_wind_and_gust(gust_task):
    """E_f[w g] = E_p[g] for a proposal far from p in both variables (gust 0.5, wind shifted
    and wider), and so is that of the episode's cost, J; without the weights the estimate is
    off (the test has power: through J, as at the baseline controller the gradient's mean is
    small next to its noise, so its directions alone would not detect a wrong w). Short episodes
    (6 s, a 20 m/s gust early) keep it cheap; the oracle is stratified: (1 - p) E[g | calm] +
    p E[g | gust], each with the wind drawn from p."""
    env = Helicopter(HelicopterParams(max_steps=60), Gust(20.0, 2.0, 0.5, 3.0))
    task = dataclasses.replace(gust_task, env=env)
    ev, n = task.envvars, 6000
    theta = task.policy.init(None)

    def returns(key, z):
        traj = rollout(key, task, theta, z)
        return critic_reinforce(traj, jnp.zeros(traj.mask.shape), 1.0)[1]

    def draw_stratum(flag, seed, count):
        keys = jax.random.split(jax.random.PRNGKey(seed), count)
        return jax.vmap(ev.stratum_sample, (0, None))(keys, jnp.asarray(flag))

    # a baseline per stratum (independent pilot episodes) keeps the estimates' noise down
    baseline = jnp.stack(
        [
            jax.jit(jax.vmap(returns))(
                jax.random.split(jax.random.PRNGKey(40 + flag), 500), draw_stratum(flag, 50, 500)
            ).mean(0)
            for flag in (0, 1)
        ]
    )

    def grad(key, z):
        traj = rollout(key, task, theta, z)
        u, q = critic_reinforce(traj, baseline[ev.stratum_index(z)], 1.0)
        g = gradient_and_hessian(task.policy, theta, traj, u, q, 1.0, None)[0]
        return jnp.concatenate([ravel_pytree(g)[0], jnp.sum(traj.penalty)[None]])

    def sample(psi, seed, count):
        z = jax.vmap(ev.sample_f, (0, None))(jax.random.split(jax.random.PRNGKey(seed), count), psi)
        g = jax.jit(jax.vmap(grad))(jax.random.split(jax.random.PRNGKey(seed + 1), count), z)
        return np.asarray(z), np.asarray(g)

    def stratum(flag, seed):
        z = draw_stratum(flag, seed, n)
        g = jax.jit(jax.vmap(grad))(jax.random.split(jax.random.PRNGKey(seed + 1), n), z)
        return np.asarray(g)

    p = float(ev.members["gust"].p)
    calm, gust = stratum(0, 10), stratum(1, 20)
    exact = (1 - p) * calm.mean(0) + p * gust.mean(0)
    exact_var = (1 - p) ** 2 * calm.var(0) / n + p**2 * gust.var(0) / n
    psi = jnp.asarray([0.2, -0.2, np.log(0.35), np.log(0.35), 0.0], jnp.float32)
    z_f, g_f = sample(psi, 30, 2 * n)
    w = np.asarray(jax.vmap(lambda z: importance_weight(ev.log_p(z), ev.log_f(psi, z)))(z_f))
    assert 0.4 < z_f[:, 2].mean() < 0.6
    # directions to compare along: each stratum's mean gradient and the unweighted mean under
    # f, each from an independent pilot sample, and random ones
    pilot = np.stack(
        [stratum(0, 60).mean(0), stratum(1, 70).mean(0), sample(psi, 80, n)[1].mean(0)]
    )
    directions = np.concatenate([pilot, np.random.default_rng(0).normal(size=(5, 53))])
    directions[:, -1] = 0.0  # the gradient's directions, then the episode's cost on its own
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    directions = np.concatenate([directions, np.eye(53)[-1:]])
    for estimate, must_agree in ((w[:, None] * g_f, True), (g_f, False)):
        proj = estimate @ directions.T
        se = np.sqrt(proj.var(0) / proj.shape[0] + directions**2 @ exact_var)
        z_scores = np.abs(proj.mean(0) - directions @ exact) / se
        if must_agree:
            assert np.all(z_scores < 4), z_scores
        else:
            assert np.max(z_scores) > 5, z_scores


def test_euler_angles_of_single_axis_rotations():
    from offer.envs.helicopter import quat_from_rotation
    from offer.studies.helicopter import euler_degrees

    for axis in range(3):
        for degrees in (-25.0, 10.0, 40.0):
            phi = jnp.zeros(3).at[axis].set(np.radians(degrees))
            want = np.zeros(3)
            want[axis] = degrees
            np.testing.assert_allclose(euler_degrees(quat_from_rotation(phi)), want, atol=1e-4)


@pytest.mark.slow
def test_crashes_are_counted_per_stratum(gust_task):
    """``ended_early``: with theta = 0 (all controls 0, so no collective) the helicopter falls
    (w passes 5 m/s on step 6, the reference's figure) and crashes in every episode; the
    baseline controller never does in calm air."""
    from offer.studies.helicopter import final_strata

    task = dataclasses.replace(gust_task, env=Helicopter(HelicopterParams(max_steps=100)))
    start = task.policy.init(None)
    falling = jnp.zeros_like(start)
    result = final_strata(task, jnp.stack([start, falling]), episodes=8)
    np.testing.assert_array_equal(result.crashed[1], [1.0, 1.0])
    assert result.crashed[0, 0] == 0.0
    np.testing.assert_allclose(result.combined, result.cost @ task.envvars.stratum_p(), rtol=1e-5)


@pytest.mark.slow
def test_a_traced_episode_follows_the_environment(gust_task, tmp_path):
    from offer.studies.helicopter import plot_episodes, trace_episode

    task, theta = gust_task, gust_task.policy.init(None)
    z, key = jnp.asarray([0.2, -0.1, 1.0]), jax.random.PRNGKey(4)
    trace = trace_episode(task, np.asarray(theta), z, key)  # as saved: NumPy arrays
    state = task.env.reset(jax.random.fold_in(key, 1), z)
    for t in range(30):  # the same steps by hand, with the policy's mean action
        idx, val = task.features(task.env.observation(state))
        _, mean = task.policy.act(theta, idx, val, jnp.zeros(4))
        state, _, _ = task.env.step(jax.random.fold_in(key, t), state, mean)
        np.testing.assert_allclose(trace["position"][t], state.position, rtol=1e-4, atol=1e-5)
    onset, gust = float(state.gust[2]), trace["gust"]
    assert gust.max() == pytest.approx(task.env.gust.speed, rel=1e-2)
    assert np.all(gust[(trace["time"] < onset) | (trace["time"] > onset + 4.1)] == 0.0)
    path = plot_episodes({"baseline controller": trace}, tmp_path / "episode.png", "test")
    assert path.stat().st_size > 10_000


@pytest.mark.slow
def test_the_study_of_a_results_directory(tmp_path):
    """``offer run helicopter-gust`` (tiny budget), then the study: a row per policy with crash
    rates per stratum, the rendering, and a clear error for a task without gusts."""
    from offer.cli import main
    from offer.studies.helicopter import study_dir

    out = tmp_path / "heli"
    flags = ["--runs", "2", "--episodes", "2", "--eval-every", "2", "--eval-episodes", "2"]
    assert main(["run", "helicopter-gust", *flags, "--out", str(out)]) == 0
    text = study_dir(out).read_text()
    for name in ("| baseline controller (start) |", "| OFFER |", "| PG |", "crashed gust"):
        assert name in text
    assert (out / "episode.png").stat().st_size > 10_000 and "](episode.png)" in text
    hover = tmp_path / "hover"
    assert main(["run", "helicopter-hover", *flags, "--algo", "pg", "--out", str(hover)]) == 0
    with pytest.raises(ValueError, match="not of a helicopter task with gusts"):
        study_dir(hover)
