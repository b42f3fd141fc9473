"""Batched PPO (Schulman et al. 2017) under importance weights: any sampler's batch of episodes.

Per iteration and run: ``batch_size`` whole episodes, episode j with z_j from the sampler and
its weight w_j, every episode following theta (the policy's own noise on its actions; a Gaussian
policy's log std learned, ``with_learned_std``). With r = -penalty (a reward), a value function
V(s) = scale * v(s), v linear on the task's features x(s) or, for a policy with a network, a
network of its widths on x(s) (``ValueFn``), blind to z, so it estimates returns under p given s:

    GAE        delta_t = r_t + gamma V(s_t+1) (1 - done_t) - V(s_t),
               A_t = delta_t + gamma lambda (1 - done_t) A_t+1   (the cap ends an episode too)
    targets    R_t = A_t + V(s_t)
    advantages normalised by their w-weighted mean and std over the batch's steps
    loss       (1/T) sum_j w_j sum_t [ -min(rho A, clip(rho, 1 +- eps) A)
                                       + c_v (v(s) - R/scale)^2 / 2 ] - c_e entropy

with T the minibatch's steps, rho = pi(a|s) / pi_old(a|s); ``ppo_epochs`` epochs of
``ppo_minibatches`` minibatches of the batch's steps, Adam (``adam_lr``) after a global-norm
clip (``ppo_max_grad_norm``). At theta = theta_old the loss's gradient is the IS-weighted policy
gradient, so its mean under f is the true-p gradient (docs/design.md s.13). ``scale`` is the
targets' weighted RMS, renewed each iteration with v's output rescaled so that V is unchanged
(PopArt's rule without the shift), which keeps the regression in units of one whatever the
task's costs.
Alg. 5 gets per episode ||g_j||^2 of g_j = sum_t grad log pi(a_jt|s_jt) A_jt at theta_old (the
advantages before normalisation). The trust region, where set, bounds each iteration's whole
step on theta.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from offer.core.learner import Learning, Step, register, squared_norms
from offer.core.primary import TrustState, bound_step, trust_init
from offer.core.rollout import Trajectory
from offer.core.shuffle import permutation
from offer.policies import MLP, Params, Policy, Residual
from offer.policies.learned_std import LearnedStd, with_learned_std
from offer.policies.mlp import Network
from offer.policies.squashed import Squashed

SHUFFLE = 0x5F0F  # folded into the batch's first episode key for the minibatches' permutations
VALUE_INIT = 0x7A1E  # the key of a value network's initialisation (the same for every run)
TINY = 1e-8  # keeps a normalisation's denominator above 0


class Value(NamedTuple):
    """The value function's state: V(s) = scale * v(params, s) (``ValueFn``)."""

    params: Params  # a linear v's weights phi (dim,), or a network's parameters
    scale: jax.Array  # (): the targets' weighted RMS at the last fit


@dataclass(frozen=True)
class ValueFn:
    """v(s) before its scale: linear on the task's features (phi^T x(s)), or for a policy with
    a network (an MLP, the residual) a network of the same widths and activation on x(s)."""

    dim: int
    hidden: tuple[int, ...] = ()
    activation: str = "tanh"

    def init(self) -> Params:
        """phi = 0, or the network with flax's initialisation from a fixed key, its output 0."""
        if not self.hidden:
            return jnp.zeros((self.dim,), jnp.float32)
        net = self.network.init(jax.random.PRNGKey(VALUE_INIT), jnp.zeros((self.dim,)))
        params = dict(net["params"])
        params["out"] = jax.tree.map(jnp.zeros_like, params["out"])
        return params

    @property
    def network(self) -> Network:
        """The value network (hidden layers, then one output)."""
        return Network(self.hidden, 1, self.activation, True)

    def __call__(self, params: Params, idx: jax.Array, val: jax.Array) -> jax.Array:
        """v(s) at one state's sparse features."""
        if not self.hidden:
            return val @ params[idx]
        x = jnp.zeros((self.dim,), val.dtype).at[idx].add(val)
        return self.network.apply({"params": params}, x)[0]

    def rescale(self, params: Params, ratio: jax.Array) -> Params:
        """Parameters whose v is ``ratio`` times this one's (the output layer scaled)."""
        if not self.hidden:
            return params * ratio
        return {**params, "out": jax.tree.map(lambda x: x * ratio, params["out"])}


def value_function(policy: Policy, dim: int) -> ValueFn:
    """The value function for ``policy`` (``ValueFn``): a network where the policy has one."""
    inner = policy
    while isinstance(inner, Squashed | LearnedStd):
        inner = inner.inner
    network = inner.network if isinstance(inner, Residual) else inner
    if isinstance(network, MLP):
        return ValueFn(dim, network.hidden, network.activation)
    return ValueFn(dim)


class PPOState(NamedTuple):
    """Adam's state over (theta, phi) and the trust region's on theta's steps."""

    opt: optax.OptState
    trust: TrustState


def gae(
    penalty: jax.Array, values: jax.Array, mask: jax.Array, gamma: float, lam: float
) -> jax.Array:
    """GAE(gamma, lambda) advantages of one episode (``values`` V(s_t) per step; steps with
    mask 0 are after the end and get 0; the step before them ends the episode: no bootstrap)."""
    alive_next = jnp.concatenate([mask[1:], jnp.zeros((1,), mask.dtype)])
    next_values = jnp.concatenate([values[1:], jnp.zeros((1,), values.dtype)]) * alive_next
    delta = (-penalty + gamma * next_values - values) * mask

    def back(a_next: jax.Array, step: tuple[jax.Array, jax.Array]) -> tuple[jax.Array, jax.Array]:
        d, alive = step
        a = d + gamma * lam * alive * a_next
        return a, a

    zero = jnp.zeros((), delta.dtype)
    _, advantages = jax.lax.scan(back, zero, (delta, alive_next), reverse=True)
    return advantages * mask


def weighted_normalise(x: jax.Array, weight: jax.Array) -> jax.Array:
    """(x - mean) / std with the weighted mean and std (weight: w_j on every step, 0 on padding)."""
    total = jnp.maximum(jnp.sum(weight), TINY)
    mean = jnp.sum(weight * x) / total
    std = jnp.sqrt(jnp.sum(weight * (x - mean) ** 2) / total)
    return (x - mean) / (std + TINY)


def clipped_surrogate(
    logp: jax.Array, logp_old: jax.Array, advantage: jax.Array, clip: float
) -> jax.Array:
    """min(rho A, clip(rho, 1 - eps, 1 + eps) A) per step (to maximise)."""
    ratio = jnp.exp(logp - logp_old)
    return jnp.minimum(ratio * advantage, jnp.clip(ratio, 1.0 - clip, 1.0 + clip) * advantage)


def entropy(policy: Policy, params: Params, idx: jax.Array, val: jax.Array) -> jax.Array:
    """The policy's entropy at a state: a softmax's -sum pi log pi, a learned Gaussian's closed
    form (a squashed one's before the squashing), else 0 (a fixed sigma has no gradient)."""
    if policy.discrete:
        actions = jnp.arange(policy.n_actions)
        logp = jax.vmap(policy.log_prob, (None, None, None, 0))(params, idx, val, actions)
        return -jnp.sum(jnp.exp(logp) * logp)
    inner = policy.inner if isinstance(policy, Squashed) else policy
    if isinstance(inner, LearnedStd):
        return inner.entropy(params)
    return jnp.zeros(())


def episode_gradients(policy: Policy, theta: Params, trajs: Trajectory, adv: jax.Array) -> Params:
    """g_j = sum_t grad log pi(a_jt|s_jt) A_jt of each episode (a leading axis of episodes)."""
    return jax.vmap(policy.score, (None, 0, 0))(theta, trajs, adv * trajs.mask)


def step_indices(
    mb: dict[str, jax.Array], indices: np.ndarray | None
) -> tuple[jax.Array, int | None]:
    """A minibatch's feature indices and their vmap axis: the feature map's ``fixed_indices``
    where it has them, unbatched, so that XLA slices theta instead of gathering (and scattering
    its gradient), else the steps' own."""
    return (mb["idx"], 0) if indices is None else (jnp.asarray(indices), None)


def policy_loss(
    policy: Policy,
    theta: Params,
    mb: dict[str, jax.Array],
    clip: float,
    indices: np.ndarray | None = None,
) -> jax.Array:
    """-(1/T) sum w min(rho A, clip(rho) A) over a minibatch's steps (T: those with mask 1)."""
    n = jnp.maximum(jnp.sum(mb["mask"]), 1.0)
    idx, axis = step_indices(mb, indices)
    logp = jax.vmap(policy.log_prob, (None, axis, 0, 0))(theta, idx, mb["val"], mb["action"])
    return -jnp.sum(mb["weight"] * clipped_surrogate(logp, mb["logp"], mb["adv"], clip)) / n


def value_loss(
    v: ValueFn, params: Params, mb: dict[str, jax.Array], indices: np.ndarray | None = None
) -> jax.Array:
    """(1/T) sum w (v(s) - R / scale)^2 / 2 over a minibatch's steps: weighted regression."""
    n = jnp.maximum(jnp.sum(mb["mask"]), 1.0)
    idx, axis = step_indices(mb, indices)
    values = jax.vmap(v, (None, axis, 0))(params, idx, mb["val"])
    return 0.5 * jnp.sum(mb["weight"] * (values - mb["target"]) ** 2) / n


def prepare(
    policy: Policy,
    theta: Params,
    v: ValueFn,
    value: Value,
    trajs: Trajectory,
    w: jax.Array,
    config: Any,
    indices: np.ndarray | None = None,
) -> tuple[dict[str, jax.Array], jax.Array, Value]:
    """A batch's steps for the epochs, flat (advantages normalised, targets in the new scale;
    no indices where the features' are ``indices``), each episode's GAE advantages before
    normalisation, and V in the new scale (same values)."""
    values = jax.vmap(jax.vmap(v, (None, 0, 0)), (None, 0, 0))
    v_old = value.scale * values(value.params, trajs.idx, trajs.val)
    adv = jax.vmap(gae, (0, 0, 0, None, None))(
        trajs.penalty, v_old, trajs.mask, config.gamma, config.ppo_lambda
    )
    targets = adv + v_old
    weight = w[:, None] * trajs.mask
    rms = jnp.sqrt(jnp.sum(weight * targets**2) / jnp.maximum(jnp.sum(weight), TINY))
    scale = jnp.where(rms > 0, rms, value.scale)
    log_prob = jax.vmap(jax.vmap(policy.log_prob, (None, 0, 0, 0)), (None, 0, 0, 0))
    steps = {} if indices is not None else {"idx": trajs.idx}
    steps |= {
        "val": trajs.val,
        "action": trajs.action,
        "logp": log_prob(theta, trajs.idx, trajs.val, trajs.action),
        "adv": weighted_normalise(adv, weight),
        "target": targets / scale,
        "weight": weight,
        "mask": trajs.mask,
    }
    flat = jax.tree.map(lambda x: x.reshape(-1, *x.shape[2:]), steps)
    return flat, adv, Value(v.rescale(value.params, value.scale / scale), scale)


def minibatches(x: jax.Array, order: jax.Array, count: int) -> jax.Array:
    """Steps (S, ...) padded with zeros to P = count x ceil(S / count), taken in ``order`` (a
    permutation of P), as (count, P / count, ...)."""
    padded = jnp.pad(x, [(0, order.shape[0] - x.shape[0])] + [(0, 0)] * (x.ndim - 1))
    return padded[order].reshape(count, -1, *x.shape[1:])


class PPO:
    """Batched PPO with a weighted value regression and surrogate (see the module doc)."""

    name = "ppo"
    spread = 1
    # 50 episodes per iteration (10,000 / 50 and eval_every 250 or 500 / 50 exact); Adam's step
    # PureJaxRL's 3e-4 (its epochs, minibatches, clip, lambda and coefficients are Config's)
    defaults: dict[str, Any] = {"batch_size": 50, "primary": "adam", "adam_lr": 3e-4}  # noqa: RUF012
    batched = True

    def policy(self, policy: Policy) -> Policy:
        """A Gaussian policy's log std learned (``with_learned_std``); a softmax as it is."""
        return with_learned_std(policy)

    def build(self, task: Any, config: Any) -> Learning:
        """GAE, the weighted value regression and the clipped surrogate on ``task``'s policy
        (already the learner's: ``policy`` above)."""
        policy = task.policy
        v = value_function(policy, task.features.dim)
        adam = optax.chain(
            optax.clip_by_global_norm(config.ppo_max_grad_norm), optax.adam(config.adam_lr)
        )
        epochs, count = config.ppo_epochs, config.ppo_minibatches
        indices = getattr(task.features, "fixed_indices", None)  # features.py

        def init(theta: Params) -> tuple[PPOState, Value]:
            value = Value(v.init(), jnp.ones((), jnp.float32))
            return PPOState(adam.init((theta, value.params)), trust_init()), value

        def loss(params: tuple[Params, jax.Array], mb: dict[str, jax.Array]) -> jax.Array:
            """The minibatch's loss (module doc): surrogate, value regression, entropy."""
            theta, value_params = params
            total = policy_loss(policy, theta, mb, config.ppo_clip, indices)
            total += config.ppo_vf_coef * value_loss(v, value_params, mb, indices)
            if config.ppo_ent_coef > 0:
                n = jnp.maximum(jnp.sum(mb["mask"]), 1.0)
                idx, axis = step_indices(mb, indices)
                h = jax.vmap(entropy, (None, None, axis, 0))(policy, theta, idx, mb["val"])
                total -= config.ppo_ent_coef * jnp.sum(mb["weight"] * h) / n
            return total

        def learn(
            theta: Params,
            state: PPOState,
            value: Value,
            trajs: Trajectory,
            w: jax.Array,
            keys: jax.Array,
        ) -> Step:
            """One iteration of PPO on a run's batch of episodes with weights w."""
            steps, adv, value = prepare(policy, theta, v, value, trajs, w, config, indices)
            g_sqnorm = squared_norms(episode_gradients(policy, theta, trajs, adv))
            padded = -(-steps["mask"].shape[0] // count) * count

            def epoch(carry: tuple, key: jax.Array) -> tuple[tuple, None]:
                order = permutation(key, padded)
                batches = jax.tree.map(lambda x: minibatches(x, order, count), steps)

                def minibatch(carry: tuple, mb: dict[str, jax.Array]) -> tuple[tuple, None]:
                    params, opt = carry
                    grads = jax.grad(loss)(params, mb)
                    updates, opt = adam.update(grads, opt, params)
                    return (optax.apply_updates(params, updates), opt), None

                return jax.lax.scan(minibatch, carry, batches)[0], None

            shuffle = jax.random.split(jax.random.fold_in(keys[0], SHUFFLE), epochs)
            (params, opt), _ = jax.lax.scan(epoch, ((theta, value.params), state.opt), shuffle)
            new_theta, value_params = params
            trust = state.trust
            if config.trust_ratio > 0:
                d_theta = jax.tree.map(jnp.subtract, new_theta, theta)
                trust, d_theta = bound_step(trust, d_theta, config.trust_ratio)
                new_theta = jax.tree.map(jnp.add, theta, d_theta)
            return Step(
                policy.update(new_theta, trajs),
                PPOState(opt, trust),
                value._replace(params=value_params),
                trajs.z,
                w,
                g_sqnorm,
            )

        return Learning(init, None, learn)


PPO_LEARNER = register(PPO())
