"""The PPO learner (``offer.learners.ppo``): the surrogate's gradient at theta_old is the
IS-weighted policy gradient (autodiff against closed forms, and unbiased under a proposal's
weights on a task with a closed-form gradient), clipping, the learned log std's score, GAE and
the weighted value regression against NumPy, per-episode gradients against a loop of
``jax.grad``, every sampler with it, the switch's budget, resume and saved policies.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import offer
from offer import features
from offer.core.algorithm import algorithms
from offer.core.learner import trained_task, with_learner
from offer.core.rollout import Trajectory, rollout_batch
from offer.core.train import make_train, run_keys
from offer.learners.ppo import (
    ValueFn,
    episode_gradients,
    gae,
    policy_loss,
    prepare,
    value_function,
    value_loss,
    weighted_normalise,
)
from offer.policies import LinearGaussian, LinearSoftmax
from offer.policies.learned_std import LearnedStd, with_learned_std
from testkit.reach import expected_gradient, reach_task

PPO = offer.Config(learner="ppo", eval_episodes=2, adam_lr=3e-4, batch_size=8)
DIM, K, T, N = 6, 2, 5, 4  # features, active per state, steps, episodes


def random_batch(policy, rng, discrete: bool):
    """N episodes of T steps with random features, actions and ends (masks), as a Trajectory."""
    idx = np.stack([rng.choice(DIM, (T, K), replace=True) for _ in range(N)])
    idx = np.sort(idx, axis=-1)
    idx[..., 1] = np.where(idx[..., 1] == idx[..., 0], (idx[..., 0] + 1) % DIM, idx[..., 1])
    val = rng.normal(size=(N, T, K))
    lengths = rng.integers(1, T + 1, N)
    mask = (np.arange(T)[None] < lengths[:, None]).astype(np.float32)
    if discrete:
        action = rng.integers(0, policy.n_actions, (N, T))
    else:
        action = rng.normal(size=(N, T, policy.n_actions))
    as32 = lambda x: jnp.asarray(x, jnp.float32)  # noqa: E731
    return Trajectory(
        jnp.asarray(idx, jnp.int32),
        as32(val),
        jnp.asarray(action, jnp.int32) if discrete else as32(action),
        jnp.zeros((N, T, policy.n_actions)),
        as32(rng.uniform(0, 2, (N, T)) * mask),
        jnp.asarray(mask),
        jnp.zeros((N, 1)),
    )


def flat_steps(policy, theta, trajs, w, adv):
    """A minibatch of every step at theta_old: log pi_old, advantages ``adv``, weights w."""
    logp = jax.vmap(jax.vmap(policy.log_prob, (None, 0, 0, 0)), (None, 0, 0, 0))(
        theta, trajs.idx, trajs.val, trajs.action
    )
    steps = {
        "idx": trajs.idx,
        "val": trajs.val,
        "action": trajs.action,
        "logp": logp,
        "adv": adv,
        "weight": w[:, None] * trajs.mask,
        "mask": trajs.mask,
    }
    return jax.tree.map(lambda x: x.reshape(-1, *x.shape[2:]), steps)


def dense(idx, val):
    x = np.zeros(DIM)
    np.add.at(x, idx, val)
    return x


# one case in the default suite, the rest in the slow suite
# (issue 41: the default suite's four minutes)
@pytest.mark.parametrize("kind", [pytest.param("softmax", marks=pytest.mark.slow), "gaussian"])
def test_at_theta_old_the_surrogate_gradient_is_the_is_weighted_policy_gradient(kind):
    """-d/dtheta of the clipped surrogate at theta = theta_old equals (1/T) sum_j w_j sum_t
    grad log pi(a_jt|s_jt) A_jt with grad log pi in closed form: a softmax's x (1[a] - pi), a
    learned Gaussian's x (a - mu) / sigma^2 and, for log std, (a - mu)^2 / sigma^2 - 1."""
    rng = np.random.default_rng(0)
    discrete = kind == "softmax"
    policy = LinearSoftmax(DIM, 3) if discrete else with_learned_std(LinearGaussian(DIM, 2, 0.5))
    theta = policy.init(jax.random.PRNGKey(0))
    theta = jax.tree.map(lambda x: x + jnp.asarray(rng.normal(size=x.shape), x.dtype) * 0.3, theta)
    trajs = random_batch(policy, rng, discrete)
    w = jnp.asarray(rng.uniform(0.1, 3.0, N), jnp.float32)
    adv = jnp.asarray(rng.normal(size=(N, T)), jnp.float32) * trajs.mask
    steps = flat_steps(policy, theta, trajs, w, adv)
    got = jax.grad(lambda th: -policy_loss(policy, th, steps, 0.2))(theta)
    total = float(np.sum(trajs.mask))
    th = jax.tree.map(np.asarray, theta)
    expected = jax.tree.map(np.zeros_like, th)
    for j in range(N):
        for t in range(T):
            if trajs.mask[j, t] == 0:
                continue
            x = dense(np.asarray(trajs.idx[j, t]), np.asarray(trajs.val[j, t]))
            c = float(w[j] * adv[j, t]) / total
            a = np.asarray(trajs.action[j, t])
            if discrete:
                logits = x @ th
                pi = np.exp(logits - logits.max()) / np.exp(logits - logits.max()).sum()
                expected += c * np.outer(x, np.eye(3)[a] - pi)
            else:
                mu, sigma = x @ th["mean"], np.exp(th["log_std"])
                expected["mean"] += c * np.outer(x, (a - mu) / sigma**2)
                expected["log_std"] += c * ((a - mu) ** 2 / sigma**2 - 1.0)
    for g, e in zip(jax.tree.leaves(got), jax.tree.leaves(expected), strict=True):
        np.testing.assert_allclose(g, e, rtol=1e-4, atol=1e-6)


def test_a_clipped_ratio_gives_no_gradient_in_the_clipped_direction():
    """One step of a softmax: with rho > 1 + eps and A > 0 (or rho < 1 - eps and A < 0) the
    surrogate is flat in theta; on the other side of the clip (rho > 1 + eps, A < 0) it is not."""
    policy = LinearSoftmax(DIM, 3)
    theta = jnp.zeros((DIM, 3))
    idx, val = jnp.asarray([[1, 4]]), jnp.asarray([[1.0, 0.5]])
    logp_of = lambda th: policy.log_prob(th, idx[0], val[0], 2)  # noqa: E731
    up = theta.at[1, 2].set(1.0)  # pi(a=2) up from 1/3: rho = pi / (1/3) > 1.2
    down = theta.at[1, 2].set(-1.0)
    assert np.exp(logp_of(up) - logp_of(theta)) > 1.2 > 0.8 > np.exp(logp_of(down) - logp_of(theta))

    def grad_at(th, a_sign):
        mb = {
            "idx": idx,
            "val": val,
            "action": jnp.asarray([2]),
            "logp": logp_of(theta)[None],
            "adv": jnp.asarray([a_sign]),
            "weight": jnp.ones(1),
            "mask": jnp.ones(1),
        }
        return np.asarray(jax.grad(lambda t: policy_loss(policy, t, mb, 0.2))(th))

    np.testing.assert_array_equal(grad_at(up, 1.0), 0.0)
    np.testing.assert_array_equal(grad_at(down, -1.0), 0.0)
    assert np.abs(grad_at(up, -1.0)).max() > 0.1  # pessimistic side: not clipped
    assert np.abs(grad_at(theta, 1.0)).max() > 0.1  # inside the clip


def test_the_learned_log_std_s_score_is_the_closed_form():
    """d log N(a; mu, sigma^2) / d log sigma = (a - mu)^2 / sigma^2 - 1 per dimension; the
    wrapper starts at the inner policy's sigma and acts as it does."""
    inner = LinearGaussian(DIM, 3, sigma=0.4)
    policy = with_learned_std(inner)
    assert isinstance(policy, LearnedStd)
    params = policy.init(jax.random.PRNGKey(0))
    np.testing.assert_allclose(np.exp(params["log_std"]), 0.4, rtol=1e-6)
    params = {**params, "log_std": jnp.asarray([-1.0, 0.0, 0.5])}
    params["mean"] = jnp.asarray(np.random.default_rng(2).normal(size=(DIM, 3)), jnp.float32)
    idx, val, a = jnp.asarray([0, 3]), jnp.asarray([1.0, -0.7]), jnp.asarray([0.3, -0.2, 1.5])
    got = jax.grad(lambda p: policy.log_prob(p, idx, val, a))(params)["log_std"]
    mu = val @ params["mean"][idx]
    expected = (a - mu) ** 2 / np.exp(params["log_std"]) ** 2 - 1.0
    np.testing.assert_allclose(got, expected, rtol=1e-5)
    eps = jnp.asarray([0.5, -1.0, 2.0])
    start = policy.init(jax.random.PRNGKey(0))
    np.testing.assert_allclose(
        policy.act(start, idx, val, eps)[0], inner.act(start["mean"], idx, val, eps)[0], rtol=1e-6
    )
    assert with_learned_std(LinearSoftmax(DIM, 2)) == LinearSoftmax(DIM, 2)


def test_gae_against_a_numpy_loop_with_episode_ends():
    """A_t = delta_t + gamma lambda A_t+1 inside the episode, no bootstrap past its last step
    (the cap included), 0 after it."""
    rng = np.random.default_rng(3)
    gamma, lam = 0.97, 0.9
    for length in (1, 4, 7):
        penalty = rng.uniform(0, 3, 7) * (np.arange(7) < length)
        values = rng.normal(size=7)
        mask = (np.arange(7) < length).astype(np.float32)
        got = gae(*(jnp.asarray(x, jnp.float32) for x in (penalty, values, mask)), gamma, lam)
        expected, a_next = np.zeros(7), 0.0
        for t in reversed(range(length)):
            v_next = values[t + 1] if t + 1 < length else 0.0
            delta = -penalty[t] + gamma * v_next - values[t]
            a_next = delta + (gamma * lam * a_next if t + 1 < length else 0.0)
            expected[t] = a_next
        np.testing.assert_allclose(got, expected, rtol=1e-5, atol=1e-6)


def test_the_weighted_value_regression_is_minimised_at_weighted_lstsq():
    """The value loss's gradient vanishes at the weighted least-squares solution (numpy's lstsq
    on rows scaled by sqrt(w_j)) and not at the unweighted one (power)."""
    rng = np.random.default_rng(4)
    trajs = random_batch(LinearSoftmax(DIM, 2), rng, True)
    w = jnp.asarray(rng.uniform(0.05, 5.0, N), jnp.float32)
    target = jnp.asarray(rng.normal(size=(N, T)), jnp.float32)
    mb = {
        "idx": trajs.idx.reshape(N * T, K),
        "val": trajs.val.reshape(N * T, K),
        "target": target.reshape(-1),
        "weight": (w[:, None] * trajs.mask).reshape(-1),
        "mask": trajs.mask.reshape(-1),
    }
    pairs = zip(np.asarray(mb["idx"]), np.asarray(mb["val"]), strict=True)
    rows = np.stack([dense(i, v) for i, v in pairs])
    root = np.sqrt(np.asarray(mb["weight"], np.float64))
    weighted = np.linalg.lstsq(rows * root[:, None], np.asarray(mb["target"]) * root, rcond=None)
    plain = np.linalg.lstsq(rows[mb["mask"] > 0], np.asarray(mb["target"])[mb["mask"] > 0])
    v = ValueFn(DIM)

    def grad(phi):
        return np.asarray(jax.grad(lambda q: value_loss(v, q, mb))(jnp.asarray(phi, jnp.float32)))

    assert np.abs(grad(weighted[0])).max() < 1e-5
    assert np.abs(grad(plain[0])).max() > 1e-2


def test_per_episode_gradients_against_a_loop_of_jax_grad():
    rng = np.random.default_rng(5)
    policy = with_learned_std(LinearGaussian(DIM, 2, 0.3))
    theta = policy.init(jax.random.PRNGKey(1))
    trajs = random_batch(policy, rng, False)
    adv = jnp.asarray(rng.normal(size=(N, T)), jnp.float32)
    got = episode_gradients(policy, theta, trajs, adv)
    for j in range(N):
        one = jax.tree.map(lambda x, j=j: x[j], trajs)

        def total(th, one=one, j=j):
            logp = jax.vmap(policy.log_prob, (None, 0, 0, 0))(th, one.idx, one.val, one.action)
            return jnp.sum(one.mask * adv[j] * logp)

        for g, e in zip(jax.tree.leaves(got), jax.tree.leaves(jax.grad(total)(theta)), strict=True):
            np.testing.assert_allclose(g[j], e, rtol=1e-5, atol=1e-6)


def test_weighted_normalisation_has_weighted_mean_0_and_std_1():
    rng = np.random.default_rng(6)
    x, weight = jnp.asarray(rng.normal(3, 2, 50)), jnp.asarray(rng.uniform(0, 4, 50))
    y = np.asarray(weighted_normalise(x, weight), np.float64)
    wt = np.asarray(weight, np.float64)
    assert abs(np.sum(wt * y) / wt.sum()) < 1e-5
    assert abs(np.sum(wt * y**2) / wt.sum() - 1.0) < 1e-4


FAR = "rare=0.5,kind=0.2/0.3/0.5"  # a proposal far from p = (0.05; 0.6/0.3/0.1)


def first_gradients(algo: str, runs: int, **changes) -> tuple[np.ndarray, np.ndarray]:
    """Every run's first-epoch gradient on the reach task (one step per episode, V = 0 at the
    start, so A = r): -grad of the surrogate at theta_old with the sampler's weights and the
    advantages before normalisation, against the true-p gradient of E_p[J] (closed form)."""
    task = trained_task(reach_task(sigma_a=1.0), "ppo")  # wide noise: a small s.e. without V
    config = PPO.replace(algo=algo, batch_size=1, **changes)
    trainer = make_train(task, config)
    policy = task.policy
    from offer.core.algorithm import get_algorithm

    algorithm = get_algorithm(algo)

    def one(states):
        states, keys, z, owner = trainer.draw(states)
        trajs = rollout_batch(keys, task, states.theta, z, owner)

        def per_run(state, traj):
            traj = jax.tree.map(lambda x: x[None], traj)
            w = algorithm.weights(task.envvars, config, state.psi, traj)
            v = value_function(policy, task.features.dim)
            steps, adv, _ = prepare(policy, state.theta, v, state.critic, traj, w, config)
            steps["adv"] = adv.reshape(-1)
            return jax.grad(lambda th: -policy_loss(policy, th, steps, 0.2))(state.theta)

        return jax.vmap(per_run)(states, trajs)

    states = jax.jit(jax.vmap(trainer.init))(run_keys(0, runs))
    g = jax.jit(one)(states)["mean"]
    mean0 = np.asarray(states.theta["mean"][0])
    return np.asarray(g, np.float64).reshape(runs, -1), expected_gradient(mean0).reshape(-1)


# one case in the default suite, the rest in the slow suite
# (issue 41: the default suite's four minutes)
@pytest.mark.parametrize(
    ("algo", "changes", "unbiased"),
    [
        ("offer", {}, True),
        pytest.param("fixed-is", {"fixed_q": FAR}, True, marks=pytest.mark.slow),
        # q without the weights: power
        pytest.param("oversample", {"fixed_q": FAR}, False, marks=pytest.mark.slow),
    ],
)
def test_the_first_epoch_gradient_is_unbiased_for_the_gradient_under_p(algo, changes, unbiased):
    """Over z from the Bernoulli x Categorical proposal and the policy's actions, the mean of
    the first-epoch gradient over 6,000 runs is within 4 s.e. of sum_z p(z) dE[J|z]/dtheta
    (closed form) with the weights, and > 8 s.e. away without them."""
    g, exact = first_gradients(algo, 6000, **changes)
    moved = g.std(0) > 0  # theta[0] reads the observation, 0: no gradient
    np.testing.assert_array_equal(g[:, ~moved], 0.0)
    np.testing.assert_array_equal(exact[~moved], 0.0)
    se = g[:, moved].std(0, ddof=1) / np.sqrt(g.shape[0])
    z_scores = np.abs(g[:, moved].mean(0) - exact[moved]) / se
    if unbiased:
        assert np.all(z_scores < 4), z_scores
    else:
        assert np.max(z_scores) > 8, z_scores


def test_the_switch_keeps_the_task_s_budget_and_takes_public_defaults():
    """``--set learner=ppo``: 50 episodes per iteration, Adam at 3e-4 (the helicopter's own
    3e-6), PureJaxRL's epochs, minibatches, clip, lambda and coefficients; 10,000 episodes are
    200 iterations."""
    task = offer.make("helicopter-gust")
    config = with_learner(task.defaults.replace(learner="ppo"), (), task.learner_defaults)
    assert (config.batch_size, config.episodes, config.eval_every) == (50, 200, 10)
    assert config.adam_lr == 3e-6  # the helicopter's own (learner_defaults); PureJaxRL's 3e-4:
    assert with_learner(task.defaults.replace(learner="ppo")).adam_lr == 3e-4
    assert (config.ppo_epochs, config.ppo_minibatches, config.ppo_clip) == (4, 32, 0.2)
    assert (config.ppo_lambda, config.ppo_vf_coef, config.ppo_ent_coef) == (0.95, 0.5, 0.0)
    assert config.ppo_max_grad_norm == 0.5
    policy = trained_task(task, "ppo").policy
    assert isinstance(policy, LearnedStd) and trained_task(task, "paper") is task


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("ppo_epochs", 0, "ppo_epochs must be >= 1"),
        ("ppo_minibatches", 0, "ppo_minibatches must be >= 1"),
        ("ppo_clip", 0.0, "ppo_clip must be > 0"),
        ("ppo_lambda", 1.5, "ppo_lambda must be in \\[0, 1\\]"),
        ("ppo_ent_coef", -0.1, "ppo_ent_coef must be >= 0"),
    ],
)
def test_bad_ppo_fields_are_named(field, value, message):
    with pytest.raises(offer.ConfigError, match=message):
        offer.Config().replace(**{field: value})


BENCHMARKED = ("offer", "pg", "epopt")


@pytest.mark.parametrize(
    "algo",
    [  # offer, pg and epopt train under PPO in the slow suite's benchmark end to end too
        pytest.param(a, marks=pytest.mark.full if a in BENCHMARKED else pytest.mark.slow)
        for a in algorithms()
    ],
)
def test_every_sampler_trains_with_ppo(algo):
    """Each sampler's weights, proposal step and diagnostics under PPO: finite, and the env
    steps every episode of every batch."""
    config = PPO.replace(algo=algo, batch_size=10, episodes=6, eval_every=3, defensive=0.1)
    curves = offer.train(reach_task(), config, runs=2, seed=0)
    assert np.all(np.isfinite(curves.penalty)) and np.all(np.isfinite(curves.q))
    assert np.all(np.asarray(curves.final_state.env_steps) == 6 * 10)


@pytest.mark.slow
def test_ppo_runs_bit_for_bit_again_and_with_the_trust_region():
    task = reach_task()
    config = PPO.replace(algo="offer", episodes=4, eval_every=2)
    a, b = (offer.train(task, config, runs=2, seed=3) for _ in range(2))
    np.testing.assert_array_equal(a.penalty, b.penalty)
    bounded = offer.train(task, config.replace(trust_ratio=1.0), runs=2, seed=3)
    assert np.all(np.isfinite(bounded.penalty))
    assert int(np.asarray(bounded.final_state.primary.trust.n)[0]) == 4


@pytest.mark.slow
def test_a_stopped_ppo_run_resumes_to_the_uninterrupted_one(tmp_path):
    """Stopped after its first chunk and resumed from the checkpoint, a PPO run gives the
    uninterrupted run's curves and final state (theta with its log std, Adam's state, V) bit
    for bit; its saved policy is the learner's (a learned log std) and evaluates as trained."""
    from offer.experiment.run import Interrupted, train_and_save

    task = reach_task()
    configs = [PPO.replace(algo="offer", batch_size=4, episodes=6, eval_every=2)]
    spec = "testkit.reach:reach_task"
    whole, _ = train_and_save(task, configs, 2, 0, tmp_path / "whole", spec=spec)
    asked = iter([True])
    with pytest.raises(Interrupted):
        train_and_save(
            task,
            configs,
            2,
            0,
            tmp_path / "part",
            spec=spec,
            checkpoint_every=1,
            stop=lambda: next(asked),
        )
    resumed, _ = train_and_save(task, configs, 2, 0, tmp_path / "part", spec=spec, resume=True)
    np.testing.assert_array_equal(resumed["offer"].penalty, whole["offer"].penalty)
    for a, b in zip(
        jax.tree.leaves(resumed["offer"].final_state),
        jax.tree.leaves(whole["offer"].final_state),
        strict=True,
    ):
        np.testing.assert_array_equal(a, b)
    saved = offer.load_policy(tmp_path / "whole", "offer", 1)
    assert isinstance(saved.task.policy, LearnedStd)
    np.testing.assert_array_equal(
        saved.theta["log_std"], np.asarray(whole["offer"].final_state.theta["log_std"])[1]
    )
    from offer.experiment.saved import evaluate_saved

    table = evaluate_saved(tmp_path / "whole")
    assert table["algos"]["offer"]["penalty"]["mean"] == pytest.approx(
        float(np.mean(whole["offer"].penalty[:, -1])), rel=1e-5
    )


# one case in the default suite, the rest in the slow suite
# (issue 41: the default suite's four minutes)
@pytest.mark.parametrize("kind", ["linear", pytest.param("mlp", marks=pytest.mark.slow)])
def test_renewing_the_value_s_scale_keeps_its_values(kind):
    """V = scale * v(s): the rescaled parameters at the new scale give the same V everywhere,
    a network's (the output layer scaled) as a linear one's."""
    v = ValueFn(DIM, (8, 8)) if kind == "mlp" else ValueFn(DIM)
    params = jax.tree.map(
        lambda x: x + 0.3 * jax.random.normal(jax.random.PRNGKey(1), x.shape), v.init()
    )
    idx, val = jnp.asarray([0, 2]), jnp.asarray([0.7, -1.2])
    old, new = 3.0, 11.0
    np.testing.assert_allclose(
        new * v(v.rescale(params, old / new), idx, val), old * v(params, idx, val), rtol=1e-5
    )
    assert value_function(offer.with_mlp(reach_task(), hidden=(8, 8)).policy, 2).hidden == (8, 8)
    assert value_function(with_learned_std(LinearGaussian(DIM, 2, 0.3)), DIM).hidden == ()


@pytest.mark.slow
def test_a_gymnasium_task_trains_with_ppo():
    """A host task (Gymnasium's CartPole through the adapter, a gust flag in its physics): every
    episode of every batch stepped on the host, the softmax's weights moved by the epochs."""
    from offer.studies.bench import _host_task

    task = _host_task("CartPole-v1")
    config = PPO.replace(algo="offer", batch_size=3, episodes=4, eval_every=2)
    curves = offer.train(task, config, runs=2, seed=0)
    assert np.all(np.isfinite(curves.penalty)) and np.all(curves.env_steps[:, -1] >= 4 * 3)
    theta = np.asarray(curves.final_state.theta)
    assert np.all(np.abs(theta).sum(axis=(1, 2)) > 0)  # moved from 0


@pytest.mark.slow
def test_a_saved_ppo_policy_flies_the_exported_environment(tmp_path):
    """``load_policy`` on a PPO run and ``to_gymnasium`` on its task: the policy, with its
    learned std, acts in the Gymnasium env until the episode ends, every action finite."""
    from offer.experiment.run import train_and_save

    config = PPO.replace(algo="offer", batch_size=4, episodes=2, eval_every=2)
    train_and_save(reach_task(), [config], 2, 0, tmp_path, spec="testkit.reach:reach_task")
    saved = offer.load_policy(tmp_path, "offer", 0)
    env = offer.to_gymnasium(saved.task)
    obs, info = env.reset(seed=0)
    key, done, steps = jax.random.PRNGKey(0), False, 0
    while not done:
        key, sub = jax.random.split(key)
        action = np.asarray(saved.act(obs, sub))
        assert np.all(np.isfinite(action))
        obs, reward, terminated, truncated, info = env.step(action)
        done, steps = terminated or truncated, steps + 1
    assert steps >= 1 and np.isfinite(reward)


# one case in the default suite, the rest in the slow suite
# (issue 41: the default suite's four minutes)
@pytest.mark.parametrize("hidden", [(), pytest.param((8,), marks=pytest.mark.slow)])
def test_fixed_feature_indices_give_the_gathered_losses_and_gradients(hidden):
    """Dense features (every state's indices 0..dim-1): the losses and their gradients with the
    feature map's ``fixed_indices`` as a constant equal those that gather at the steps' own."""
    rng = np.random.default_rng(7)
    policy = with_learned_std(LinearGaussian(DIM, 2, 0.3))
    theta = jax.tree.map(
        lambda x: x + jnp.asarray(rng.normal(size=x.shape), x.dtype) * 0.3,
        policy.init(jax.random.PRNGKey(0)),
    )
    trajs = random_batch(policy, rng, False)
    trajs = trajs._replace(
        idx=jnp.broadcast_to(jnp.arange(DIM, dtype=jnp.int32), (N, T, DIM)),
        val=jnp.asarray(rng.normal(size=(N, T, DIM)), jnp.float32),
    )
    w = jnp.asarray(rng.uniform(0.1, 3.0, N), jnp.float32)
    adv = jnp.asarray(rng.normal(size=(N, T)), jnp.float32) * trajs.mask
    mb = flat_steps(policy, theta, trajs, w, adv)
    mb["target"] = jnp.asarray(rng.normal(size=N * T), jnp.float32)
    v = ValueFn(DIM, hidden)
    phi = v.init() if hidden else jnp.asarray(rng.normal(size=DIM), jnp.float32)
    fixed = features.Linear((0.0,) * (DIM - 1), (1.0,) * (DIM - 1)).fixed_indices

    def losses(indices):
        def total(th, q):
            return policy_loss(policy, th, mb, 0.2, indices) + value_loss(v, q, mb, indices)

        return total(theta, phi), jax.grad(total, argnums=(0, 1))(theta, phi)

    gathered, constant = losses(None), losses(fixed)
    for g, c in zip(jax.tree.leaves(gathered), jax.tree.leaves(constant), strict=True):
        np.testing.assert_allclose(c, g, rtol=1e-5, atol=1e-6)


def test_only_state_independent_feature_indices_are_fixed():
    """``fixed_indices`` is what every state's features return (Linear with one copy, Raw) and
    None where the indices move with the state (copies, tile coding)."""
    obs = np.random.default_rng(8).normal(size=(5, 4)).astype(np.float32)
    obs[:, 3] = [0, 1, 1, 0, 1]  # the copy selector
    dense = [features.Linear((0.0,) * 3, (2.0,) * 3), features.Raw(4)]
    for feats in dense:
        for o in obs:
            np.testing.assert_array_equal(feats(jnp.asarray(o))[0], feats.fixed_indices)
    moving = [
        features.Linear((0.0,) * 3, (2.0,) * 3, copies=2),
        features.TileCoding((-1.0,) * 3, (1.0,) * 3),
    ]
    for feats in moving:
        assert getattr(feats, "fixed_indices", None) is None
        assert len({tuple(np.asarray(feats(jnp.asarray(o))[0])) for o in obs}) > 1
