"""Neural policies and the policy interface (docs/design.md s.10).

Oracles: the sparse closed forms of the linear softmax (a network with no hidden layer on
one-hot tile features is that policy), the information identity E_a[(grad log pi)^2] =
-E_a[diag hess log pi] (exact enumeration, Gauss-Hermite quadrature, Monte Carlo within its
s.e.), per-step autodiff gradients (the MLP's per-layer Fisher form), finite differences, and
NumPy's mean and variance (the running input normalisation).
"""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.flatten_util import ravel_pytree
from jax.test_util import check_grads

import offer
from offer.core.rollout import Trajectory, rollout
from offer.envvars import Bernoulli, Product
from offer.features import Raw
from offer.policies import MLP, Discrete, Gaussian, LinearGaussian, LinearSoftmax, Policy

STEPS = 7


def _trajectory(policy, params, key, obs_dim):
    """Random inputs and actions drawn from the policy at them, as a Trajectory."""
    k_obs, k_noise = jax.random.split(key)
    idx = jnp.tile(jnp.arange(obs_dim, dtype=jnp.int32), (STEPS, 1))
    val = jax.random.normal(k_obs, (STEPS, obs_dim)) * 2.0 + 0.5
    noise = policy.noise(k_noise, STEPS)
    action, dist = jax.vmap(policy.act, (None, 0, 0, 0))(params, idx, val, noise)
    ones = jnp.ones((STEPS,))
    return Trajectory(idx, val, action, dist, ones, ones, jnp.zeros((1,)))


def _random_params(policy, key, scale=1.0):
    """Parameters away from the (near-uniform) initialisation; statistics not the defaults."""
    params = policy.init(key)
    flat, unravel = ravel_pytree(params)
    noise = jax.random.normal(jax.random.fold_in(key, 1), flat.shape)
    params = unravel(flat + scale * noise)
    if "obs" in params:
        params["obs"]["var"] = jnp.abs(params["obs"]["var"]) + 0.5
    return params


POLICIES = {
    "discrete": MLP(4, Discrete(3), hidden=(5, 6)),
    "gaussian": MLP(4, Gaussian(2, log_std=-0.3), hidden=(5,), normalize=False),
    "gaussian-learned-std": MLP(4, Gaussian(2, log_std=-0.3, learn_std=True), hidden=(5,)),
    "relu-no-bias": MLP(4, Discrete(2), hidden=(3,), activation="relu", use_bias=False),
}


def _float64(tree):
    return jax.tree.map(
        lambda x: jnp.asarray(x, jnp.float64) if jnp.issubdtype(x.dtype, jnp.floating) else x,
        tree,
    )


# one case in the default suite, the rest in the slow suite
# (issue 41: the default suite's four minutes)
@pytest.mark.parametrize(
    "name",
    [
        pytest.param(n, marks=pytest.mark.slow) if n != "gaussian-learned-std" else n
        for n in POLICIES
    ],
)
def test_per_layer_fisher_equals_per_step_autodiff(name):
    policy = POLICIES[name]
    with jax.enable_x64(True):
        params = _float64(_random_params(policy, jax.random.PRNGKey(0)))
        traj = _float64(_trajectory(policy, params, jax.random.PRNGKey(1), 4))
        coef = jax.random.uniform(
            jax.random.PRNGKey(2), (STEPS,), jnp.float64, minval=-1.0, maxval=2.0
        )
        coef_h = jax.random.uniform(jax.random.PRNGKey(3), (STEPS,), jnp.float64)
        fast = policy.fisher(params, traj, coef)
        slow = Policy.fisher(policy, params, traj, coef)  # per-step jax.grad, chunked
        assert jax.tree.structure(fast) == jax.tree.structure(params)
        for a, b in zip(jax.tree.leaves(fast), jax.tree.leaves(slow), strict=True):
            np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-12)
        # and the score is the coefficient-weighted sum of the per-step gradients
        per_step = jax.vmap(jax.grad(policy.log_prob), (None, 0, 0, 0))(
            params, traj.idx, traj.val, traj.action
        )
        fused, fused_fisher = policy.score_and_fisher(params, traj, coef, coef_h)
        slow = Policy.fisher(policy, params, traj, coef_h)
        for score in (policy.score(params, traj, coef), fused):
            for s, g in zip(jax.tree.leaves(score), jax.tree.leaves(per_step), strict=True):
                expected = jnp.tensordot(coef, g, axes=1)
                np.testing.assert_allclose(s, expected, rtol=1e-10, atol=1e-12)
        for a, b in zip(jax.tree.leaves(fused_fisher), jax.tree.leaves(slow), strict=True):
            np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-12)


@pytest.mark.slow
def test_running_statistics_are_not_learned():
    policy = POLICIES["discrete"]
    params = _random_params(policy, jax.random.PRNGKey(0))
    traj = _trajectory(policy, params, jax.random.PRNGKey(1), 4)
    score = policy.score(params, traj, jnp.ones((STEPS,)))
    fisher = policy.fisher(params, traj, jnp.ones((STEPS,)))
    for tree in (score, fisher):
        assert all(np.all(np.asarray(x) == 0) for x in jax.tree.leaves(tree["obs"]))
        assert any(np.any(np.asarray(x) != 0) for x in jax.tree.leaves(tree["net"]))


# one case in the default suite, the rest in the slow suite
# (issue 41: the default suite's four minutes)
@pytest.mark.parametrize(
    "name", ["discrete", pytest.param("gaussian-learned-std", marks=pytest.mark.slow)]
)
def test_finite_differences_of_log_pi(name):
    policy = POLICIES[name]
    with jax.enable_x64(True):
        params = _float64(_random_params(policy, jax.random.PRNGKey(4)))
        traj = _float64(_trajectory(policy, params, jax.random.PRNGKey(5), 4))
        learned = {k: v for k, v in params.items() if k != "obs"}  # statistics are not learned
        for t in range(3):
            check_grads(
                lambda p, t=t: policy.log_prob(
                    {**params, **p}, traj.idx[t], traj.val[t], traj.action[t]
                ),
                (learned,),
                order=1,
                modes=("rev",),
                eps=1e-6,
                atol=1e-6,
                rtol=1e-6,
            )


def _diag_hessian(fn, params):
    """diag hess fn at params (flattened), by jax.hessian (small networks only)."""
    flat, unravel = ravel_pytree(params)
    return jnp.diag(jax.hessian(lambda f: fn(unravel(f)))(flat))


@pytest.mark.slow
def test_information_identity_mlp_softmax_by_enumeration():
    policy = MLP(3, Discrete(4), hidden=(5,), normalize=False)
    with jax.enable_x64(True):
        params = _float64(_random_params(policy, jax.random.PRNGKey(6)))
        idx = jnp.arange(3, dtype=jnp.int32)
        for seed in range(3):
            val = jax.random.normal(jax.random.PRNGKey(seed), (3,), jnp.float64)
            pi = policy.act(params, idx, val, jnp.asarray(0.5))[1]
            actions = [jnp.asarray(a) for a in range(4)]
            sq = sum(
                pi[a] * ravel_pytree(jax.grad(policy.log_prob)(params, idx, val, a))[0] ** 2
                for a in actions
            )
            hess = sum(
                pi[a]
                * _diag_hessian(lambda p, a=a, val=val: policy.log_prob(p, idx, val, a), params)
                for a in actions
            )
            np.testing.assert_allclose(sq, -hess, rtol=1e-9, atol=1e-12)


def test_information_identity_mlp_gaussian_by_monte_carlo():
    policy = MLP(2, Gaussian(2, log_std=-0.5, learn_std=True), hidden=(3,), normalize=False)
    params = _random_params(policy, jax.random.PRNGKey(7), scale=0.5)
    idx, val = jnp.arange(2, dtype=jnp.int32), jnp.asarray([0.3, -1.2])
    n = 40_000
    noise = policy.noise(jax.random.PRNGKey(8), n)
    actions = jax.vmap(lambda e: policy.act(params, idx, val, e)[0])(noise)

    def both(a):
        g = ravel_pytree(jax.grad(policy.log_prob)(params, idx, val, a))[0]
        h = _diag_hessian(lambda p: policy.log_prob(p, idx, val, a), params)
        return g**2, h

    sq, hess = jax.lax.map(both, actions, batch_size=1000)
    diff = np.asarray(sq + hess, np.float64)  # E[diff] = 0 by the identity
    se = diff.std(0) / np.sqrt(n)
    assert np.all(np.abs(diff.mean(0)) < 4 * se + 1e-7), (diff.mean(0), se)
    assert np.asarray(sq).mean(0).sum() > 10 * np.sqrt(np.sum(se**2))  # not 0 = 0


def test_information_identity_linear_policies_exactly(unaliased):
    rng = np.random.default_rng(0)
    soft = LinearSoftmax(dim=6, n_actions=3)
    idx, val = jnp.asarray([0, 2, 5]), jnp.asarray(rng.normal(size=3), jnp.float32)
    theta = jnp.asarray(rng.normal(size=(6, 3)), jnp.float32)
    pi = soft.probs(theta, idx, val)
    sq = sum(pi[a] * soft.grad_log_prob_rows(pi, val, jnp.asarray(a)) ** 2 for a in range(3))
    np.testing.assert_allclose(sq, -soft.hess_diag_rows(pi, val), rtol=1e-5, atol=1e-7)

    gauss = LinearGaussian(dim=6, n_actions=2, sigma=0.4)
    mu = gauss.mean(theta[:, :2], idx, val)
    nodes, weights = np.polynomial.hermite_e.hermegauss(8)  # exact for degree <= 15
    weights = weights / weights.sum()
    sq = 0.0
    for e0, w0 in zip(nodes, weights, strict=True):
        for e1, w1 in zip(nodes, weights, strict=True):
            a = mu + gauss.sigma * jnp.asarray([e0, e1], jnp.float32)
            sq = sq + w0 * w1 * gauss.grad_log_prob_rows(mu, val, a) ** 2
    np.testing.assert_allclose(sq, -gauss.hess_diag_rows(mu, val), rtol=1e-5)


class ZeroInit(MLP):
    """A network with no hidden layer and no bias, starting at 0: the linear softmax."""

    def init(self, key):
        params = super().init(key)
        return jax.tree.map(jnp.zeros_like, params)


def _as_network(task):
    net = ZeroInit(task.policy.dim, Discrete(3), hidden=(), normalize=False, use_bias=False)
    return dataclasses.replace(task, policy=net)


@pytest.mark.slow
def test_network_on_one_hot_tiles_has_the_linear_gradients(unaliased):
    net_task = _as_network(unaliased)
    rng = np.random.default_rng(1)
    theta = jnp.asarray(rng.normal(scale=0.3, size=(unaliased.policy.dim, 3)), jnp.float32)
    params = {"net": {"out": {"kernel": theta}}}
    traj = rollout(jax.random.PRNGKey(0), unaliased, theta, jnp.zeros((1,)))
    same = rollout(jax.random.PRNGKey(0), net_task, params, jnp.zeros((1,)))
    np.testing.assert_allclose(same.dist, traj.dist, rtol=1e-5, atol=1e-6)
    coef = jnp.linspace(-2.0, 1.0, traj.mask.shape[0]) * traj.mask
    linear, network = unaliased.policy, net_task.policy
    for method in ("score", "fisher"):
        sparse = getattr(linear, method)(theta, traj, coef)
        dense = getattr(network, method)(params, traj, coef)["net"]["out"]["kernel"]
        np.testing.assert_allclose(dense, sparse, rtol=1e-4, atol=1e-4)


@pytest.mark.parametrize(
    ("episodes", "changes"),
    # Adam's steps are lr * g / sqrt(v): rounding-level differences in a small g become
    # full-size steps, so the two paths stay within float32 tolerance for fewer episodes
    [
        (30, {"curvature": "fisher"}),
        pytest.param(5, {"primary": "adam", "adam_lr": 0.05}, marks=pytest.mark.slow),
    ],
    ids=["newton-fisher", "adam"],
)
@pytest.mark.slow
def test_network_on_one_hot_tiles_trains_like_the_linear_path(unaliased, episodes, changes):
    config = unaliased.defaults.replace(episodes=episodes, eval_every=5, eval_episodes=4, **changes)
    linear = offer.train(unaliased, config, runs=2, seed=3)
    network = offer.train(_as_network(unaliased), config, runs=2, seed=3)
    np.testing.assert_allclose(network.penalty, linear.penalty, rtol=1e-4)
    np.testing.assert_allclose(network.q, linear.q, rtol=1e-4)
    assert np.abs(linear.final_state.theta).max() > 1e-3  # both paths moved, and alike
    np.testing.assert_allclose(
        network.final_state.theta["net"]["out"]["kernel"],
        linear.final_state.theta,
        rtol=1e-3,
        atol=1e-5,
    )


def test_running_normalisation_matches_numpy():
    policy = MLP(3, Discrete(2), hidden=(4,))
    params = policy.init(jax.random.PRNGKey(0))
    rng = np.random.default_rng(2)
    seen = []
    for _ in range(3):
        val = rng.normal(loc=[1.0, -2.0, 0.0], scale=[0.5, 3.0, 1.0], size=(2, 9, 3))
        mask = (np.arange(9)[None, :] < rng.integers(1, 10, size=(2, 1))).astype(np.float32)
        seen.append(val[mask > 0])
        idx = np.broadcast_to(np.arange(3, dtype=np.int32), val.shape)
        trajs = Trajectory(
            jnp.asarray(idx),
            jnp.asarray(val, jnp.float32),
            None,
            None,
            None,
            jnp.asarray(mask),
            None,
        )
        params = policy.update(params, trajs)
        everything = np.concatenate(seen)
        np.testing.assert_allclose(params["obs"]["count"], len(everything))
        np.testing.assert_allclose(params["obs"]["mean"], everything.mean(0), rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(params["obs"]["var"], everything.var(0), rtol=1e-4)
    x = jnp.asarray([1.0, -2.0, 0.0])
    expected = np.clip((x - everything.mean(0)) / np.sqrt(everything.var(0) + 1e-8), -10, 10)
    np.testing.assert_allclose(
        policy.inputs(params, jnp.arange(3), x), expected, rtol=1e-4, atol=1e-5
    )


def test_adam_first_step_is_lr_times_the_sign_of_g(unaliased):
    from offer.core.primary import make_primary

    config = offer.Config(primary="adam", adam_lr=0.01)
    adam = make_primary(config, unaliased.policy)
    g = {"a": jnp.asarray([3.0, -0.5, 0.0]), "b": jnp.asarray([[1e-3]])}
    state, step = adam.step(adam.init(g), g, None)
    assert adam.curvature is None
    # Adam's first step is lr * sign(g): uphill on every coordinate with a gradient
    np.testing.assert_allclose(step["a"], [0.01, -0.01, 0.0], atol=1e-6)
    np.testing.assert_allclose(step["b"], [[0.01]], atol=1e-5)


def test_curvature_choices():
    from offer.core.config import ConfigError
    from offer.core.primary import make_primary, resolve_curvature

    net = POLICIES["discrete"]
    assert resolve_curvature("auto", net) == "fisher"
    assert resolve_curvature("auto", LinearSoftmax(4, 2)) == "hessian"
    with pytest.raises(ConfigError, match="curvature='hessian' needs a closed-form"):
        make_primary(offer.Config(curvature="hessian"), net)
    with pytest.raises(ConfigError, match="unknown primary 'sgd'"):
        offer.Config(primary="sgd").validated()


@pytest.mark.slow
def test_a_user_policy_needs_only_log_prob_and_act():
    """A policy written from scratch (no gradients of its own) trains through autodiff."""

    @dataclasses.dataclass(frozen=True)
    class Logistic(Policy):
        dim: int
        n_actions: int = 2

        def init(self, key):
            return {"w": jnp.zeros((self.dim,)), "b": jnp.zeros(())}

        def noise(self, key, steps):
            return jax.random.uniform(key, (steps,))

        def act(self, params, idx, val, u):
            p1 = jax.nn.sigmoid(val @ params["w"][idx] + params["b"])
            return (u < p1).astype(jnp.int32), jnp.stack([1 - p1, p1])

        def log_prob(self, params, idx, val, a):
            logit = val @ params["w"][idx] + params["b"]
            return jnp.where(a == 1, jax.nn.log_sigmoid(logit), jax.nn.log_sigmoid(-logit))

    mc = offer.make("mountain-car-aliased")
    task = dataclasses.replace(
        mc, features=Raw(2), policy=Logistic(2), envvars=Product(rare=Bernoulli(0.2))
    )
    curves = offer.train(task, offer.Config(episodes=20, eval_every=10), runs=2)
    assert np.all(np.isfinite(curves.penalty))
    assert np.any(np.asarray(curves.final_state.theta["w"]) != 0)


def _owner_check(task):
    """Each episode's recorded pi(.|s_t) is its own owner's network at the recorded input."""
    from offer.core.rollout import rollout_batch

    params = [_random_params(task.policy, jax.random.PRNGKey(s)) for s in (10, 11)]
    theta = jax.tree.map(lambda *x: jnp.stack(x), *params)
    owner = jnp.asarray([1, 0, 1])
    z = jnp.zeros((3, task.envvars.size), jnp.float32)
    trajs = rollout_batch(jax.random.split(jax.random.PRNGKey(0), 3), task, theta, z, owner)
    for b, o in enumerate(owner.tolist()):
        t = int(trajs.mask[b].sum()) - 1
        expected = task.policy.act(params[o], trajs.idx[b, t], trajs.val[b, t], 0.5)[1]
        np.testing.assert_allclose(trajs.dist[b, t], expected, rtol=1e-5, atol=1e-6)


@pytest.mark.slow
def test_each_episode_follows_its_own_network_jax_rollout(unaliased):
    _owner_check(offer.with_mlp(unaliased, hidden=(6,)))


def test_each_episode_follows_its_own_network_gymnasium_and_features_default_to_raw():
    pytest.importorskip("gymnasium")
    ev = Product(heavy=Bernoulli(0.5))
    policy = MLP(3, Gaussian(1, log_std=-1.0, learn_std=True), hidden=(5,))
    task = offer.adapters.gymnasium("Pendulum-v1", ev, apply=lambda env, z: None, policy=policy)
    assert task.features == Raw(3)
    _owner_check(task)


@pytest.mark.slow
def test_newton_with_fisher_curvature_ascends_for_a_network(unaliased):
    """H >= 0 everywhere (and not all 0), so the diagonal Newton step has d_theta . g > 0."""
    from offer.core.critics import critic_reinforce
    from offer.core.primary import diag_newton_step, gradient_and_hessian, init_primary

    task = offer.with_mlp(unaliased, hidden=(8,))
    params = _random_params(task.policy, jax.random.PRNGKey(12), scale=0.3)
    traj = rollout(jax.random.PRNGKey(1), task, params, jnp.ones((1,)))
    u, q = critic_reinforce(traj, jnp.zeros(traj.mask.shape), 1.0)
    g, h = gradient_and_hessian(task.policy, params, traj, u, q, 1.0, "fisher")
    leaves = jax.tree.leaves(h)
    assert all(np.all(np.asarray(x) >= 0) for x in leaves)
    assert sum(float(np.sum(x)) for x in leaves) > 0
    _, step = diag_newton_step(init_primary(params), g, h, jnp.asarray(0.05), 1e-2)
    ascent = sum(
        float(jnp.vdot(a, b))
        for a, b in zip(jax.tree.leaves(step), jax.tree.leaves(g), strict=True)
    )
    assert ascent > 0


def test_a_user_policy_without_log_prob_is_refused_when_the_task_is_built(unaliased):
    class NoLogProb(LinearSoftmax):
        def log_prob(self, theta, idx, val, a):
            raise NotImplementedError

    with pytest.raises(offer.TaskError, match=r"policy.log_prob\(theta, idx, val, action\)"):
        dataclasses.replace(unaliased, policy=NoLogProb(unaliased.policy.dim, 3))
