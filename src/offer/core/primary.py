"""Primary optimisation (Alg. 4): the importance-weighted gradient step on theta.

``primary="newton"`` is the paper's diagonal Newton step alpha_i g / (H_M + damping), with H the
exact Hessian diagonal of log pi (``curvature="hessian"``, linear policies) or the Fisher form
sum_t gamma^t (-q_t) (grad log pi)^2 (``curvature="fisher"``, any policy; docs/design.md s.10).
``primary="adam"`` is optax's Adam on the same gradient (ascent), with no curvature.

Curvature sign (our decision; the paper's assumption 7 needs H_M > 0): the Hessian estimate uses
q_t = the return-to-go *without* the baseline. Rewards are negative penalties, so q_t <= 0, and
for the log-concave softmax diag(hess log pi) <= 0; hence every entry of H is >= 0 and the
step ``alpha_i g / (H_M + damping)`` is an ascent step. With the baseline in q_t, entries could be
~0 or negative and the step would explode. The Fisher form is >= 0 for every policy by the same
sign of q_t. ``damping`` guards the division; parameters never touched have g = 0 and so get a
zero step.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import optax

from offer.core.config import Config, ConfigError
from offer.core.rollout import Trajectory
from offer.policies import Params, Policy


class PrimaryState(NamedTuple):
    """Running mean H_M of the curvature estimates and the update count i (Newton)."""

    h_mean: Params
    i: jax.Array


def init_primary(theta: Params) -> PrimaryState:
    """H_M = 0 before the first update."""
    return PrimaryState(jax.tree.map(jnp.zeros_like, theta), jnp.zeros((), jnp.int32))


def resolve_curvature(curvature: str, policy: Policy) -> str:
    """``auto``: the exact Hessian where the policy has it (linear), else the Fisher form."""
    if curvature == "auto":
        return "hessian" if policy.exact_hessian else "fisher"
    if curvature == "hessian" and not policy.exact_hessian:
        raise ConfigError(
            f"curvature='hessian' needs a closed-form Hessian diagonal, which "
            f"{type(policy).__name__} has not; use curvature='fisher' (or 'auto')"
        )
    return curvature


def gradient_and_hessian(
    policy: Policy,
    theta: Params,
    traj: Trajectory,
    u: jax.Array,
    q: jax.Array,
    gamma: float,
    curvature: str | None,
) -> tuple[Params, Params | None]:
    """Alg. 4 lines 7-8 without w: sum_t gamma^t grad log pi u_t and the curvature H.

    H is sum_t gamma^t q_t diag hess log pi (``"hessian"``), sum_t gamma^t (-q_t) (grad log
    pi)^2 (``"fisher"``), or not computed (``None``, for Adam).
    """
    discount = gamma ** jnp.arange(traj.mask.shape[0], dtype=jnp.float32)
    if curvature == "fisher":
        return policy.score_and_fisher(theta, traj, discount * u, -(discount * q))
    g = policy.score(theta, traj, discount * u)
    if curvature == "hessian":
        return g, policy.hessian(theta, traj, discount * q)
    return g, None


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
    h_mean = jax.tree.map(lambda m, x: m + (x - m) / i.astype(jnp.float32), state.h_mean, h)

    def leaf(g: jax.Array, h_mean: jax.Array) -> jax.Array:
        visited = h_mean > 0
        step = alpha_i * g / jnp.where(visited, h_mean + damping, 1.0)
        return jnp.where(visited, step, 0.0)

    return PrimaryState(h_mean, i), jax.tree.map(leaf, g, h_mean)


@dataclass(frozen=True)
class Primary:
    """The primary optimisation's update rule: its state, and a step from g (and H)."""

    curvature: str | None  # what ``gradient_and_hessian`` must compute; None for Adam
    init: Callable[[Params], Any]
    step: Callable[[Any, Params, Params | None], tuple[Any, Params]]


def bound_step(step: Params, max_step: float) -> Params:
    """A trust region on the primary step: scaled down to global norm ``max_step`` where it is
    longer (its direction kept); unchanged for ``max_step = 0`` (the paper)."""
    if max_step == 0.0:
        return step
    clip = optax.clip_by_global_norm(max_step)
    return clip.update(step, clip.init(step))[0]


def make_primary(config: Config, policy: Policy) -> Primary:
    """``config.primary``'s rule: the diagonal Newton step of Alg. 4, or Adam (ascent), each
    bounded by ``config.max_step``."""
    if config.primary == "adam":
        adam = optax.adam(config.adam_lr)

        def adam_step(state: Any, g: Params, h: None) -> tuple[Any, Params]:
            updates, state = adam.update(jax.tree.map(jnp.negative, g), state)
            return state, bound_step(updates, config.max_step)

        return Primary(None, adam.init, adam_step)

    def newton_step(state: PrimaryState, g: Params, h: Params) -> tuple[PrimaryState, Params]:
        alpha_i = step_size(
            config.alpha, config.alpha_schedule, config.alpha_tau, config.alpha_power, state.i + 1
        )
        state, step = diag_newton_step(state, g, h, alpha_i, config.damping)
        return state, bound_step(step, config.max_step)

    return Primary(resolve_curvature(config.curvature, policy), init_primary, newton_step)
