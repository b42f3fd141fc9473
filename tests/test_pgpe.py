"""PGPE (``learners/pgpe.py``): its estimator against a Python loop of the likelihood-ratio form,
the whole training step unbiased under a proposal's weights by exact enumeration over z on a
task with a closed-form gradient (and biased without the weights), pairs that share z and keys
and follow mu +- sigma eps, only learned leaves perturbed, every sampler with it, and learning to
the closed-form optimum under p. The paper's learner keeps its numbers: tests/test_regression.py.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import offer
from offer.core.algorithm import algorithms
from offer.core.train import make_train, run_keys
from offer.learners.pgpe import perturbation, pgpe_gradients
from offer.policies import MLP
from testkit.reach import P_RARE, TARGETS, expected_gradient, optimum, reach_task, strata

PGPE = offer.Config(learner="pgpe", eval_episodes=2, pgpe_sigma=0.2)


def test_the_estimator_equals_a_loop_over_episodes_of_the_likelihood_ratio_form():
    """g_mu, g_log_sigma, H and the pairs' ||g_i||^2 against a slow loop, with unequal weights
    within pairs (EPOpt's) and a baseline per episode."""
    rng = np.random.default_rng(0)
    n = 5
    eps = {"a": rng.normal(size=(n, 3)), "b": rng.normal(size=(n, 2, 2))}
    sigma = {"a": rng.uniform(0.1, 1.0, 3), "b": rng.uniform(0.1, 1.0, (2, 2))}
    returns, baseline = -rng.uniform(1, 10, 2 * n), -rng.uniform(1, 10, 2 * n)
    w = rng.uniform(0.1, 3.0, 2 * n)
    as32 = lambda t: jax.tree.map(lambda x: jnp.asarray(x, jnp.float32), t)  # noqa: E731
    got = pgpe_gradients(as32(eps), as32(sigma), *map(jnp.float32, (returns, baseline, w)))
    for leaf in ("a", "b"):
        g_mu = np.zeros_like(sigma[leaf])
        g_ls = np.zeros_like(sigma[leaf])
        h = np.zeros_like(sigma[leaf])
        for e in range(2 * n):
            i, side = e // 2, 1.0 if e % 2 == 0 else -1.0
            coef = w[e] * (returns[e] - baseline[e]) / (2 * n)
            g_mu += coef * side * eps[leaf][i] / sigma[leaf]
            g_ls += coef * (eps[leaf][i] ** 2 - 1.0)
            h += w[e] * -returns[e] / sigma[leaf] ** 2 / (2 * n)
        for value, expected in zip(got[:3], (g_mu, g_ls, h), strict=True):
            np.testing.assert_allclose(value[leaf], expected, rtol=2e-5)
    norms = [
        ((returns[2 * i] - returns[2 * i + 1]) / 2) ** 2
        * sum(np.sum((eps[k][i] / sigma[k]) ** 2) for k in eps)
        for i in range(n)
    ]
    np.testing.assert_allclose(got[3], norms, rtol=2e-5)


def test_with_a_pair_s_weights_equal_the_baseline_cancels_in_mu():
    """g_mu = (1/N) sum_i w_i (J_i+ - J_i-) eps_i / (2 sigma), whatever the baseline of z (the
    same for both episodes of a pair, which share z)."""
    rng = np.random.default_rng(1)
    n = 4
    eps, sigma = jnp.asarray(rng.normal(size=(n, 3)), jnp.float32), jnp.float32(0.3)
    returns = jnp.asarray(-rng.uniform(1, 10, 2 * n), jnp.float32)
    w = jnp.repeat(jnp.asarray(rng.uniform(0.1, 3, n), jnp.float32), 2)
    one = pgpe_gradients(eps, sigma, returns, jnp.zeros(2 * n), w)[0]
    baseline = jnp.repeat(jnp.asarray(rng.normal(size=n) * 5, jnp.float32), 2)
    other = pgpe_gradients(eps, sigma, returns, baseline, w)[0]
    pairs = (returns[::2] - returns[1::2]) * w[::2]
    np.testing.assert_allclose(one, (pairs[:, None] * eps).mean(0) / (2 * sigma), rtol=1e-5)
    np.testing.assert_allclose(one, other, rtol=1e-5, atol=1e-6)


FAR = "rare=0.5,kind=0.2/0.3/0.5"  # a proposal far from p = (0.05; 0.6/0.3/0.1)


def one_iteration(task, trainer, states):
    """Alg. 3's loop once for every run, as ``make_train``'s chunk steps it (no evaluation)."""
    from offer.core.rollout import rollout_batch

    states, keys, z, owner = trainer.draw(states)
    params, owner = trainer.follow(states, keys, owner)
    return trainer.learn_batch(states, rollout_batch(keys, task, params, z, owner), keys)


def first_steps(algo: str, runs: int, **changes) -> tuple[np.ndarray, np.ndarray]:
    """Every run's first PGPE gradient on the reach task: Newton's step at alpha = 1 and no
    damping is g / H, and H is the state's H_M after one step, so g = step x H_M."""
    task = reach_task()
    config = PGPE.replace(
        algo=algo, primary="newton", alpha=1.0, damping=0.0, batch_size=1, **changes
    )
    trainer = make_train(task, config)
    states = jax.jit(jax.vmap(trainer.init))(run_keys(0, runs))
    after = jax.jit(lambda s: one_iteration(task, trainer, s))(states)
    step = np.asarray(after.theta - states.theta, np.float64)
    g = step * np.asarray(after.primary.mu.h_mean, np.float64)
    return g.reshape(runs, -1), expected_gradient(np.asarray(states.theta[0])).reshape(-1)


# one case in the default suite, the rest in the slow suite
# (issue 41: the default suite's four minutes)
@pytest.mark.parametrize(
    ("algo", "changes", "unbiased"),
    [
        pytest.param("pg", {}, True, marks=pytest.mark.slow),
        pytest.param("fixed-is", {"fixed_q": FAR}, True, marks=pytest.mark.slow),
        ("offer", {}, True),
        # q without the weights: power
        pytest.param("oversample", {"fixed_q": FAR}, False, marks=pytest.mark.slow),
    ],
)
def test_the_training_step_is_unbiased_for_the_gradient_under_p(algo, changes, unbiased):
    """Exact enumeration over the Bernoulli x Categorical z: E_p[dJ/dtheta] = sum_z p(z) (-2
    (theta[1] - c_z)) in closed form; the mean over 6,000 runs' first steps agrees within 4 s.e.
    with the weights, and is > 8 s.e. away without them (z from q far from p)."""
    g, exact = first_steps(algo, 6000, **changes)
    z_scores = np.abs(g.mean(0) - exact) / (g.std(0, ddof=1) / np.sqrt(g.shape[0]))
    if unbiased:
        assert np.all(z_scores < 4), z_scores
    else:
        assert np.max(z_scores) > 8, z_scores


def test_each_pair_shares_z_and_keys_and_follows_mu_plus_and_minus_sigma_eps():
    task = reach_task()
    config = PGPE.replace(algo="offer", batch_size=4, pgpe_sigma=0.3)
    trainer = make_train(task, config)
    states = jax.jit(jax.vmap(trainer.init))(run_keys(2, 3))

    @jax.jit
    def drawn(states):
        states, keys, z, owner = trainer.draw(states)
        return (states, keys, z, *trainer.follow(states, keys, owner))

    states, keys, z, params, owner = drawn(states)
    assert keys.shape[0] == z.shape[0] == 3 * 4 * 2 and owner.tolist() == list(range(24))
    np.testing.assert_array_equal(keys[::2], keys[1::2])
    np.testing.assert_array_equal(z[::2], z[1::2])
    d = np.asarray(params) - np.repeat(np.asarray(states.theta), 8, axis=0)
    np.testing.assert_allclose(d[::2], -d[1::2], rtol=1e-6)
    eps = jax.vmap(perturbation, (0, None, None))(keys[::2], states.theta[0], True)
    np.testing.assert_allclose(d[::2], 0.3 * np.asarray(eps), rtol=1e-5, atol=1e-7)
    assert len({tuple(row.ravel()) for row in d[::2]}) == 12  # a perturbation per pair


@pytest.mark.slow
def test_a_network_s_input_statistics_are_not_perturbed():
    task = offer.with_mlp(reach_task(), hidden=(4,), normalize=True)
    config = PGPE.replace(algo="pg", batch_size=2)
    trainer = make_train(task, config)
    states = jax.vmap(trainer.init)(run_keys(0, 2))
    states, keys, z, owner = trainer.draw(states)
    params, _ = trainer.follow(states, keys, owner)
    assert isinstance(task.policy, MLP)
    for name in ("mean", "var", "count"):
        np.testing.assert_array_equal(
            params["obs"][name], np.repeat(states.theta["obs"][name], 4, axis=0)
        )
    kernel = params["net"]["out"]["kernel"] - np.repeat(states.theta["net"]["out"]["kernel"], 4, 0)
    assert np.all(np.abs(kernel) > 0)


BENCHMARKED = ("offer", "pg", "epopt")


@pytest.mark.parametrize(
    "algo",
    [  # offer, pg and epopt train under PGPE in the slow suite's benchmark end to end too
        pytest.param(a, marks=pytest.mark.full if a in BENCHMARKED else pytest.mark.slow)
        for a in algorithms()
    ],
)
def test_every_sampler_trains_with_pgpe(algo):
    """Each sampler's weights, proposal step and diagnostics with pairs: finite, env steps
    counted for both episodes of every pair, weights bounded where the sampler bounds them."""
    config = PGPE.replace(algo=algo, batch_size=10, episodes=6, eval_every=3, defensive=0.1)
    curves = offer.train(reach_task(), config, runs=2, seed=0)
    assert np.all(np.isfinite(curves.penalty)) and np.all(np.isfinite(curves.q))
    np.testing.assert_array_equal(curves.env_steps[:, -1], 6 * 10 * 2)
    assert np.all(curves.max_w[:, 1:] <= 1 / 0.1 + 1e-4) or algo == "epopt"


@pytest.mark.slow
def test_pgpe_learns_the_optimum_under_p():
    """OFFER with PGPE moves theta[1] from 0 to the optimum E_p[c_z] in closed form: the mean
    over 8 runs closes at least 90% of the distance, and the expected penalty falls to within
    10% of its minimum's excess at the start."""
    task = reach_task()
    config = PGPE.replace(
        algo="offer",
        primary="adam",
        adam_lr=0.02,
        batch_size=8,
        episodes=400,
        eval_every=200,
        eval_episodes=50,
    )
    curves = offer.train(task, config, runs=8, seed=1)
    best = optimum()
    final = np.asarray(curves.final_state.theta)[:, 1].mean(0)
    assert np.linalg.norm(final - best) < 0.1 * np.linalg.norm(best)
    spread = sum(p * np.sum((target - best) ** 2) for p, target in strata())
    least = spread + 2 * 0.1**2  # the action noise's share
    start, end = curves.penalty[:, 0].mean(), curves.penalty[:, -1].mean()
    assert end - least < 0.1 * (start - least), (start, end, least)


@pytest.mark.slow
def test_a_stopped_pgpe_run_resumes_to_the_uninterrupted_one(tmp_path):
    """Stopped after its first chunk and resumed from the checkpoint, a PGPE run with a learned
    sigma gives the uninterrupted run's curves and final state (mu, log sigma, Adam's states,
    the baseline) bit for bit."""
    from offer.experiment.run import Interrupted, train_and_save

    task = reach_task()
    config = PGPE.replace(algo="offer", primary="adam", pgpe_sigma_lr=0.05, batch_size=4)
    configs = [config.replace(episodes=30, eval_every=10)]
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
    sigma = np.exp(np.asarray(whole["offer"].final_state.primary.log_sigma))
    assert not np.allclose(sigma, 0.2)  # sigma was learned


@pytest.mark.parametrize(
    ("flags", "expected"),
    [
        ([], {"learner": "pgpe", "batch_size": 50, "episodes": 100, "eval_every": 5}),
        ([], {"pgpe_sigma": 0.001, "adam_lr": 2e-4}),  # the helicopter's learner_defaults
        (["--set", "adam_lr=0.001"], {"pgpe_sigma": 0.001, "adam_lr": 0.001}),
        (["--set", "batch_size=25"], {"batch_size": 25, "episodes": 200, "eval_every": 10}),
        (["--episodes", "20000"], {"batch_size": 50, "episodes": 200, "eval_every": 5}),
        (["--set", "episodes=30"], {"batch_size": 50, "episodes": 30, "eval_every": 5}),
        (["--set", "primary=newton"], {"primary": "newton", "episodes": 100}),
        (["--preset", "robust"], {"defensive": 0.1, "trust_ratio": 3.0, "episodes": 100}),
    ],
)
def test_the_switch_keeps_the_task_s_budget_of_episodes(flags, expected):
    """``offer run helicopter-gust --set learner=pgpe``: 50 pairs and Adam by default, and the
    task's 10,000 episodes (eval every 500), or ``--episodes``, in iterations of 2 x batch_size
    episodes; a field given with ``--set`` is kept as given (Config's own unit, iterations)."""
    from offer.cli.main import build_parser
    from offer.cli.run import _configs

    task = offer.make("helicopter-gust")
    args = build_parser().parse_args(["run", "helicopter-gust", "--set", "learner=pgpe", *flags])
    for config in _configs(task, args, {}):
        assert {k: getattr(config, k) for k in expected} == expected
        if "--episodes" not in flags and "episodes=30" not in flags:
            assert config.episodes * 2 * config.batch_size == task.defaults.episodes
    paper = _configs(task, build_parser().parse_args(["run", "helicopter-gust"]), {})[0]
    assert (paper.learner, paper.episodes, paper.batch_size) == ("paper", 10_000, 1)


def test_on_a_quadratic_the_pair_estimates_have_the_closed_form_means():
    """J(theta) = -||theta - c||^2 smoothed by N(mu, diag sigma^2): E[J] = -||mu - c||^2 -
    sum sigma^2, so d/dmu = -2 (mu - c) and d/dlog sigma = -2 sigma^2; the means of g_mu and
    g_log_sigma over 20,000 single pairs agree within 4 s.e. (and with the baseline's b = 0)."""
    mu = jnp.asarray([0.3, -1.0, 2.0], jnp.float32)
    c = jnp.asarray([1.0, 0.5, -0.5], jnp.float32)
    sigma = jnp.asarray([0.1, 0.5, 1.0], jnp.float32)

    def one_pair(key):
        eps = jax.random.normal(key, (1, 3))
        returns = jnp.stack([-jnp.sum((mu + s * sigma * eps[0] - c) ** 2) for s in (1.0, -1.0)])
        g_mu, g_log_sigma, _, _ = pgpe_gradients(eps, sigma, returns, jnp.zeros(2), jnp.ones(2))
        return g_mu, g_log_sigma

    g_mu, g_ls = jax.jit(jax.vmap(one_pair))(jax.random.split(jax.random.PRNGKey(0), 20_000))
    for estimate, exact in ((g_mu, -2 * (mu - c)), (g_ls, -2 * sigma**2)):
        estimate = np.asarray(estimate, np.float64)
        se = estimate.std(0, ddof=1) / np.sqrt(estimate.shape[0])
        assert np.all(np.abs(estimate.mean(0) - np.asarray(exact)) < 4 * se), (
            estimate.mean(0),
            exact,
        )


def test_a_pair_without_a_perturbation_flies_the_same_episode_bit_for_bit():
    """Common random numbers: the two episodes of a pair, both at mu, have the same trajectory
    (start, z, action noise); different pairs do not."""
    from offer.core.rollout import rollout_batch

    task = reach_task(sigma_a=0.5)
    trainer = make_train(task, PGPE.replace(algo="offer", batch_size=6))
    states = jax.jit(jax.vmap(trainer.init))(run_keys(3, 2))

    @jax.jit
    def rolled(states):
        states, keys, z, owner = trainer.draw(states)
        return rollout_batch(keys, task, states.theta, z, owner)

    trajs = rolled(states)
    for leaf in jax.tree.leaves(trajs):
        np.testing.assert_array_equal(leaf[::2], leaf[1::2])
    assert len(set(np.asarray(trajs.action[::2]).ravel().tolist())) == 2 * 6 * 2


@pytest.mark.slow
def test_alg5_on_the_pairs_gradients_learns_the_trace_minimising_proposal():
    """With mu held at 0 (a negligible step) and no action noise to speak of, a pair's
    ||g_i||^2 = ((J+ - J-)/2)^2 ||eps / sigma||^2 has E[. | z] = 24 ||c_z||^2 (eps in 4
    dimensions, 2 of which move the action), so f*(rare) = p ||c_rare|| / (p ||c_rare|| + (1 - p)
    ||c_normal||) = 0.320. Over 16 runs the learned P(rare), averaged over the last half of each
    run, and the trainer's implied f* are within 4 s.e. of it."""
    p, (c0, c1) = P_RARE, (np.linalg.norm(TARGETS[0]), np.linalg.norm(TARGETS[1]))
    fstar = p * c1 / (p * c1 + (1 - p) * c0)
    config = PGPE.replace(
        algo="offer",
        primary="adam",
        adam_lr=1e-9,
        batch_size=8,
        episodes=4000,
        eval_every=200,
        proposal_lr=0.01,
    )
    curves = offer.train(reach_task(sigma_a=1e-4, kinds=False), config, runs=16, seed=4)
    for values in (curves.q[:, 11:, 0], curves.fstar[:, 11:, 0]):
        per_run = values.mean(axis=1)
        se = per_run.std(ddof=1) / np.sqrt(per_run.shape[0])
        assert abs(per_run.mean() - fstar) < 4 * se, (per_run.mean(), fstar, se)


@pytest.mark.slow
def test_a_gymnasium_task_trains_with_pgpe():
    """A host task (Gymnasium's CartPole through the adapter, a gust flag in its physics): each
    episode follows its own perturbed parameters on the host; both episodes of every pair count."""
    from offer.studies.bench import _host_task

    task = _host_task("CartPole-v1")
    config = PGPE.replace(algo="offer", primary="adam", batch_size=3, episodes=4, eval_every=2)
    curves = offer.train(task, config, runs=2, seed=0)
    assert np.all(np.isfinite(curves.penalty)) and np.all(curves.env_steps[:, -1] >= 4 * 3 * 2)
    theta = np.asarray(curves.final_state.theta)
    assert np.all(np.abs(theta).sum(axis=(1, 2)) > 0)  # mu moved from 0
