"""Critics that turn trajectories into advantage estimates u_t (Alg. 1 and Alg. 2).

``critic_reinforce`` is Alg. 1: u_t is the discounted return-to-go minus a baseline b_t. Our
baseline is a running mean of the return-to-go indexed by (stratum of z, time step t). It may
depend on z because z is fixed before any action is taken, so subtracting it leaves the
gradient unbiased; it is what keeps the 1000x penalties of rare events from swamping the
baseline of normal ones. Each (stratum, t) cell starts as an exact mean of what it has seen and
becomes an exponential moving average with rate ``lr`` once it has seen ``1/lr`` episodes.

``critic_ac`` is Alg. 2, TD(lambda) with a linear critic V(s) = phi(s)^T w on the policy's
features, with u_t the TD error. We write it in the standard indexing, delta_t = r_t +
gamma V(s_{t+1}) - V(s_t) with V = 0 after the episode's last step, e_t = gamma lambda e_{t-1} +
phi(s_t), w <- w + beta delta_t e_t; the paper's line 8 (``w <- beta delta e``) is a typo for
that update, and its lines 3-5 shift the indices by one step. w carries over between episodes.

Either way, q_t (used by the Hessian estimate of Alg. 4, see ``primary.py``) is the
return-to-go without any baseline.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from offer.core.config import Config
from offer.core.rollout import Trajectory


class Baseline(NamedTuple):
    """Time-indexed running mean of returns-to-go per stratum, and how many it has seen."""

    value: jax.Array  # float32[n_strata, T]
    count: jax.Array  # float32[n_strata, T]


def init_baseline(n_strata: int, horizon: int) -> Baseline:
    """An empty baseline."""
    zeros = jnp.zeros((n_strata, horizon), jnp.float32)
    return Baseline(zeros, zeros)


def returns_to_go(rewards: jax.Array, gamma: float) -> jax.Array:
    """G_t = sum_{i >= t} gamma^(i-t) r_i."""

    def body(following, r):
        g = r + gamma * following
        return g, g

    _, g = jax.lax.scan(body, jnp.zeros((), rewards.dtype), rewards, reverse=True)
    return g


def critic_reinforce(
    traj: Trajectory, baseline_row: jax.Array, gamma: float
) -> tuple[jax.Array, jax.Array]:
    """Alg. 1: u_t = G_t - b_t; also returns G_t (the q_t of the Hessian estimate)."""
    q = returns_to_go(-traj.penalty, gamma) * traj.mask
    return (q - baseline_row) * traj.mask, q


def update_baseline(
    baseline: Baseline, stratum: jax.Array, q: jax.Array, mask: jax.Array, lr: float
) -> Baseline:
    """Move the baseline row of ``stratum`` towards the returns-to-go q at the steps taken."""
    count = baseline.count[stratum] + mask
    rate = jnp.where(mask > 0, jnp.maximum(1.0 / jnp.maximum(count, 1.0), lr), 0.0)
    value = baseline.value[stratum] + rate * (q - baseline.value[stratum])
    return Baseline(baseline.value.at[stratum].set(value), baseline.count.at[stratum].set(count))


def critic_ac(
    w: jax.Array, traj: Trajectory, gamma: float, lam: float, beta: float
) -> tuple[jax.Array, jax.Array]:
    """Alg. 2 (line 8 fixed): online TD(lambda) over one trajectory; returns (u = delta, w)."""
    following_mask = jnp.concatenate([traj.mask[1:], jnp.zeros((1,), traj.mask.dtype)])

    def body(carry, t):
        w, trace = carry
        v_now = jnp.dot(traj.val[t], w[traj.idx[t]])
        t_next = jnp.minimum(t + 1, traj.mask.shape[0] - 1)
        v_next = jnp.dot(traj.val[t_next], w[traj.idx[t_next]]) * following_mask[t]
        delta = (-traj.penalty[t] + gamma * v_next - v_now) * traj.mask[t]
        trace = (gamma * lam * trace).at[traj.idx[t]].add(traj.val[t] * traj.mask[t])
        return (w + beta * delta * trace, trace), delta

    (w, _), u = jax.lax.scan(body, (w, jnp.zeros_like(w)), jnp.arange(traj.mask.shape[0]))
    return u, w


@dataclass(frozen=True)
class Critic:
    """A critic's initial state and its map (state, m trajectories, strata) -> (u, q, state)."""

    init: Callable[[], Any]
    advantages: Callable[[Any, Trajectory, jax.Array], tuple[jax.Array, jax.Array, Any]]


def make_critic(config: Config, n_strata: int, horizon: int, dim: int) -> Critic:
    """The ``reinforce`` (Alg. 1) or ``ac`` (Alg. 2) critic over batches of m trajectories."""
    gamma, rate = config.gamma, config.baseline_lr
    lam, beta = config.critic_lambda, config.critic_lr

    if config.critic == "reinforce":

        def reinforce(baseline: Baseline, trajs: Trajectory, strata: jax.Array):
            u, q = jax.vmap(critic_reinforce, (0, 0, None))(trajs, baseline.value[strata], gamma)
            for j in range(strata.shape[0]):
                baseline = update_baseline(baseline, strata[j], q[j], trajs.mask[j], rate)
            return u, q, baseline

        return Critic(lambda: init_baseline(n_strata, horizon), reinforce)

    def actor_critic(w: jax.Array, trajs: Trajectory, strata: jax.Array):
        del strata
        us = []
        for j in range(trajs.mask.shape[0]):
            u, w = critic_ac(w, jax.tree.map(lambda x, j=j: x[j], trajs), gamma, lam, beta)
            us.append(u)
        q = jax.vmap(returns_to_go, (0, None))(-trajs.penalty, gamma) * trajs.mask
        return jnp.stack(us), q, w

    return Critic(lambda: jnp.zeros((dim,), jnp.float32), actor_critic)
