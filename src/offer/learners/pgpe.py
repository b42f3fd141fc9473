"""PGPE (Sehnke et al. 2010): exploration in parameter space, with antithetic pairs under weights.

A Gaussian hyper-policy N(mu, diag sigma^2) over the policy's parameters; theta (what the
evaluation and the saved policy use) is mu. Per draw i of z, one perturbation eps_i and a pair of
episodes theta = mu + sigma eps_i and mu - sigma eps_i that share z and the episode's keys
(common random numbers: the same start, environment noise and action noise). With J_e the
episode's return (minus its discounted penalty), w_e its weight from the sampler, b a baseline per
stratum of z (a running mean of J), s_e = +1 or -1 the episode's side and N the draws:

    g_mu        = (1/2N) sum_e w_e (J_e - b) s_e eps_e / sigma
                = (1/N) sum_i w_i (J_i+ - J_i-) eps_i / (2 sigma)    (a pair's weights equal)
    g_log_sigma = (1/2N) sum_e w_e (J_e - b) (eps_e^2 - 1)
    H (Newton)  = (1/2N) sum_e w_e (-J_e) / sigma^2                   (hess_mu log N = -1/sigma^2)

each the likelihood-ratio gradient of the sigma-smoothed E_p[J] in the hyper-policy's parameters,
unbiased under f because E_f[w x] = E_p[x] (docs/design.md s.12). mu moves by ``config.primary``
(Adam, or Alg. 4's diagonal Newton step with H, under the trust region if set); log sigma by
Adam at ``pgpe_sigma_lr`` (0: sigma fixed). Alg. 5 gets one ||g_i||^2 per pair, the summand of
g_mu without its weight: ((J_i+ - J_i-)/2)^2 ||eps_i / sigma||^2. Only the leaves the policy
learns are perturbed (``Policy.explored``: not a network's input statistics). No fitness
shaping: ranks would bias the weighted estimate.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import optax

from offer.core.critics import Baseline, init_baseline, update_baseline
from offer.core.learner import Learning, Step, register
from offer.core.primary import make_primary
from offer.core.rollout import Trajectory
from offer.policies import Params, Policy

EXPLORE = 0x9E55  # folded into a pair's episode key for its perturbation eps


class PGPEState(NamedTuple):
    """The hyper-policy's state beside mu (= theta): the step's state on mu, log sigma (a
    pytree like theta) and Adam's state on log sigma."""

    mu: Any
    log_sigma: Params
    sigma_opt: optax.OptState


def perturbation(key: jax.Array, theta: Params, explored: Params) -> Params:
    """eps ~ N(0, I) shaped like theta, from a pair's key; 0 on the leaves not explored."""
    leaves, treedef = jax.tree.flatten(theta)
    keys = jax.random.split(jax.random.fold_in(key, EXPLORE), len(leaves))
    eps = [jax.random.normal(k, x.shape, x.dtype) for k, x in zip(keys, leaves, strict=True)]
    return jax.tree.map(
        jnp.where, explored, jax.tree.unflatten(treedef, eps), jax.tree.map(jnp.zeros_like, theta)
    )


def episode_returns(trajs: Trajectory, gamma: float) -> jax.Array:
    """J_e = -sum_t gamma^t penalty_t mask_t of each episode (a leading axis of episodes)."""
    discount = gamma ** jnp.arange(trajs.mask.shape[-1], dtype=jnp.float32)
    return -jnp.sum(trajs.penalty * trajs.mask * discount, axis=-1)


def sides(n_pairs: int) -> jax.Array:
    """s_e: +1 for the first episode of each pair, -1 for the second."""
    return jnp.tile(jnp.asarray([1.0, -1.0], jnp.float32), n_pairs)


def pgpe_gradients(
    eps: Params, sigma: Params, returns: jax.Array, baseline: jax.Array, w: jax.Array
) -> tuple[Params, Params, Params, jax.Array]:
    """g_mu, g_log_sigma, Newton's H and each pair's ||g_i||^2 (the module doc's formulas).

    ``eps`` has a leading axis of pairs, ``returns``, ``baseline`` and ``w`` one of episodes
    (two per pair, the + side first).
    """
    n_pairs = returns.shape[0] // 2
    coef = w * (returns - baseline)
    signed = (coef * sides(n_pairs)).reshape(n_pairs, 2).sum(axis=1) / (2 * n_pairs)
    summed = coef.reshape(n_pairs, 2).sum(axis=1) / (2 * n_pairs)
    curvature = jnp.mean(w * -returns)
    g_mu = jax.tree.map(lambda e, s: jnp.tensordot(signed, e, axes=1) / s, eps, sigma)
    g_log_sigma = jax.tree.map(lambda e: jnp.tensordot(summed, e**2 - 1.0, axes=1), eps)
    h = jax.tree.map(lambda s: curvature / s**2, sigma)
    half = (returns.reshape(n_pairs, 2) @ jnp.asarray([0.5, -0.5], jnp.float32)) ** 2
    scaled = jax.tree.leaves(jax.tree.map(lambda e, s: e / s, eps, sigma))
    norms = sum(jnp.sum(x**2, axis=tuple(range(1, x.ndim))) for x in scaled)
    return g_mu, g_log_sigma, h, half * norms


class PGPE:
    """Parameter-exploring policy gradients with antithetic pairs (see the module doc)."""

    name = "pgpe"
    spread = 2  # an antithetic pair per draw
    defaults: dict[str, Any] = {"batch_size": 50, "primary": "adam"}  # noqa: RUF012
    batched = True

    def policy(self, policy: Policy) -> Policy:
        """The task's policy, as it is."""
        return policy

    def build(self, task: Any, config: Any) -> Learning:
        """Pairs around mu, the step of ``config.primary`` on mu, Adam on log sigma."""
        envvars, policy = task.envvars, task.policy
        primary = make_primary(config, policy)
        newton = config.primary == "newton"
        sigma_adam = optax.adam(config.pgpe_sigma_lr)

        def init(theta: Params) -> tuple[PGPEState, Baseline]:
            log_sigma = jax.tree.map(
                lambda x: jnp.full(x.shape, jnp.log(config.pgpe_sigma), x.dtype), theta
            )
            state = PGPEState(primary.init(theta), log_sigma, sigma_adam.init(log_sigma))
            return state, init_baseline(envvars.n_strata, 1)

        def explore(theta: Params, state: PGPEState, keys: jax.Array) -> Params:
            """theta_e = mu + s_e sigma eps_e for each episode of one run (pairs share keys)."""
            explored = policy.explored(theta)
            eps = jax.vmap(perturbation, (0, None, None))(keys, theta, explored)
            s = sides(keys.shape[0] // 2)
            sigma = jax.tree.map(jnp.exp, state.log_sigma)

            def leaf(mu: jax.Array, sd: jax.Array, e: jax.Array) -> jax.Array:
                return mu + s.reshape(-1, *[1] * mu.ndim) * sd * e

            return jax.tree.map(leaf, theta, sigma, eps)

        def learn(
            theta: Params,
            state: PGPEState,
            baseline: Baseline,
            trajs: Trajectory,
            w: jax.Array,
            keys: jax.Array,
        ) -> Step:
            """One step of mu (and log sigma) from a batch of pairs."""
            explored = policy.explored(theta)
            eps = jax.vmap(perturbation, (0, None, None))(keys[::2], theta, explored)
            sigma = jax.tree.map(jnp.exp, state.log_sigma)
            returns = episode_returns(trajs, config.gamma)
            strata = jax.vmap(envvars.stratum_index)(trajs.z)
            g_mu, g_log_sigma, h, g_sqnorm = pgpe_gradients(
                eps, sigma, returns, baseline.value[strata, 0], w
            )
            mu_state, d_mu = primary.step(state.mu, g_mu, h if newton else None)
            theta = jax.tree.map(jnp.add, theta, d_mu)
            log_sigma, sigma_opt = state.log_sigma, state.sigma_opt
            if config.pgpe_sigma_lr > 0:
                ascent = jax.tree.map(lambda g, e: jnp.where(e, -g, 0.0), g_log_sigma, explored)
                updates, sigma_opt = sigma_adam.update(ascent, sigma_opt)
                log_sigma = optax.apply_updates(log_sigma, updates)

            def add(b: Baseline, episode: tuple[jax.Array, jax.Array]) -> tuple[Baseline, None]:
                stratum, value = episode
                one = jnp.ones((1,), jnp.float32)  # an episode's one entry: its return
                return update_baseline(b, stratum, value[None], one, config.baseline_lr), None

            baseline, _ = jax.lax.scan(add, baseline, (strata, returns))
            return Step(
                policy.update(theta, trajs),
                PGPEState(mu_state, log_sigma, sigma_opt),
                baseline,
                trajs.z[::2],
                0.5 * (w[::2] + w[1::2]),
                g_sqnorm,
            )

        return Learning(init, explore, learn)


PGPE_LEARNER = register(PGPE())
