"""Primary optimisation: the importance-weighted diagonal Newton step on theta (Alg. 4).

Curvature sign (our decision; the paper's assumption 7 needs H_M > 0): the Hessian estimate uses
q_t = the return-to-go *without* the baseline. Rewards are negative penalties, so q_t <= 0, and
for the log-concave softmax diag(hess log pi) <= 0; hence every entry of H is >= 0 and the
step ``alpha_i g / (H_M + damping)`` is an ascent step. With the baseline in q_t, entries could be
~0 or negative and the step would explode. ``damping`` guards the division; features never
visited have g = 0 and so get a zero step.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from offer.policies import Policy, scatter
from offer.rollout import Trajectory


class PrimaryState(NamedTuple):
    """Running mean H_M of the Hessian-diagonal estimates and the update count i."""

    h_mean: jax.Array
    i: jax.Array


def init_primary(theta: jax.Array) -> PrimaryState:
    """H_M = 0 before the first update."""
    return PrimaryState(jnp.zeros_like(theta), jnp.zeros((), jnp.int32))


def gradient_and_hessian(
    policy: Policy, traj: Trajectory, u: jax.Array, q: jax.Array, gamma: float
) -> tuple[jax.Array, jax.Array]:
    """Alg. 4 lines 7-8 without w: sum_t gamma^t grad log pi u_t and sum_t gamma^t diag H q_t."""
    discount = gamma ** jnp.arange(traj.mask.shape[0], dtype=jnp.float32)
    grad_rows = jax.vmap(policy.grad_log_prob_rows)(traj.dist, traj.val, traj.action)
    hess_rows = jax.vmap(policy.hess_diag_rows)(traj.dist, traj.val)
    g = scatter(policy.dim, traj.idx, grad_rows * (discount * u)[:, None, None])
    h = scatter(policy.dim, traj.idx, hess_rows * (discount * q)[:, None, None])
    return g, h


def step_size(alpha: float, schedule: str, tau: float, power: float, i: jax.Array) -> jax.Array:
    """alpha_i: constant, or Robbins-Monro alpha (tau / (tau + i - 1))^power, power in (0.5, 1]."""
    if schedule == "constant":
        return jnp.asarray(alpha, jnp.float32)
    return alpha * (tau / (tau + i.astype(jnp.float32) - 1.0)) ** power


def diag_newton_step(
    state: PrimaryState, g: jax.Array, h: jax.Array, alpha_i: jax.Array, damping: float
) -> tuple[PrimaryState, jax.Array]:
    """Alg. 4 lines 9-11: H_M <- ((i-1)/i) H_M + H/i; return alpha_i g / (H_M + damping).

    Entries with H_M = 0 (features never visited, where g = 0 too) get a zero step, so no
    0/0 arises even with ``damping = 0``.
    """
    i = state.i + 1
    h_mean = state.h_mean + (h - state.h_mean) / i.astype(jnp.float32)
    visited = h_mean > 0
    step = alpha_i * g / jnp.where(visited, h_mean + damping, 1.0)
    return PrimaryState(h_mean, i), jnp.where(visited, step, 0.0)
