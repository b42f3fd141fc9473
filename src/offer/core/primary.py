"""Primary optimisation (Alg. 4): the importance-weighted gradient step on theta.

``primary="newton"`` is the paper's diagonal Newton step alpha_i g / (H_M + damping), with H the
exact Hessian diagonal of log pi (``curvature="hessian"``, linear policies) or the Fisher form
sum_t gamma^t (-q_t) (grad log pi)^2 (``curvature="fisher"``, any policy; docs/design.md s.10).
``primary="adam"`` is optax's Adam on the same gradient (ascent), with no curvature. Either
step can be bounded by a trust region relative to the steps' running scale (``trust_ratio``,
``bound_step``; docs/design.md s.11).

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


TRUST_WINDOW = 100  # steps over which the trust region's reference scale is averaged


class TrustState(NamedTuple):
    """The trust region's reference: the running mean of log |step| over the (bounded) steps
    taken, an average of the first TRUST_WINDOW and an exponential one after them."""

    log_norm: jax.Array
    n: jax.Array


def trust_init() -> TrustState:
    """No step taken yet: no reference, so the first step is not bounded."""
    return TrustState(jnp.zeros((), jnp.float32), jnp.zeros((), jnp.int32))


def bound_step(state: TrustState, step: Params, ratio: float) -> tuple[TrustState, Params]:
    """A trust region on the primary step: scaled down to global norm ``ratio`` x the
    geometric mean of the past bounded steps' norms where it is longer (its direction kept).

    The reference is in the step's own units, so one ``ratio`` fits every task; a bounded step
    enters it at its bounded norm, so a huge step raises log of the reference by at most
    log(ratio) / min(n, TRUST_WINDOW) at the n-th step.
    """
    norm = optax.tree.norm(step)
    limit = jnp.where(state.n > 0, ratio * jnp.exp(state.log_norm), jnp.inf)
    scale = jnp.where(norm > limit, limit / jnp.where(norm > 0, norm, 1.0), 1.0)
    moved = norm > 0
    n = state.n + moved.astype(jnp.int32)
    log_bounded = jnp.log(jnp.where(moved, norm * scale, 1.0))
    share = 1.0 / jnp.minimum(jnp.maximum(n, 1), TRUST_WINDOW).astype(jnp.float32)
    log_norm = jnp.where(
        moved, state.log_norm + share * (log_bounded - state.log_norm), state.log_norm
    )
    return TrustState(log_norm, n), jax.tree.map(lambda x: x * scale.astype(x.dtype), step)


def bounded(primary: Primary, ratio: float) -> Primary:
    """``primary`` with its steps bounded by the trust region (``bound_step``); itself for
    ``ratio = 0`` (the paper's step, and its state unchanged)."""
    if ratio == 0.0:
        return primary

    def init(theta: Params) -> tuple[Any, TrustState]:
        return primary.init(theta), trust_init()

    def step(state: tuple[Any, TrustState], g: Params, h: Params | None):
        inner, trust = state
        inner, d_theta = primary.step(inner, g, h)
        trust, d_theta = bound_step(trust, d_theta, ratio)
        return (inner, trust), d_theta

    return Primary(primary.curvature, init, step)


def make_primary(config: Config, policy: Policy) -> Primary:
    """``config.primary``'s rule: the diagonal Newton step of Alg. 4, or Adam (ascent), each
    bounded by the trust region of ``config.trust_ratio``."""
    if config.primary == "adam":
        adam = optax.adam(config.adam_lr)

        def adam_step(state: Any, g: Params, h: None) -> tuple[Any, Params]:
            updates, state = adam.update(jax.tree.map(jnp.negative, g), state)
            return state, updates

        return bounded(Primary(None, adam.init, adam_step), config.trust_ratio)

    def newton_step(state: PrimaryState, g: Params, h: Params) -> tuple[PrimaryState, Params]:
        alpha_i = step_size(
            config.alpha, config.alpha_schedule, config.alpha_tau, config.alpha_power, state.i + 1
        )
        return diag_newton_step(state, g, h, alpha_i, config.damping)

    curvature = resolve_curvature(config.curvature, policy)
    return bounded(Primary(curvature, init_primary, newton_step), config.trust_ratio)
