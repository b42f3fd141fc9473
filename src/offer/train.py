"""OFFER, Alg. 3: sample z ~ f_psi and a trajectory, then the primary and secondary steps.

``make_train(task, config)`` returns pure functions of one run (PureJaxRL-style): ``init(key)``,
``chunk(state)`` (``eval_every`` iterations of Alg. 3 followed by an evaluation) and
``evaluate(state)``. ``train`` jits them vmapped over runs and calls ``chunk`` once per
evaluation point, which is where the progress bar advances. ``algo="pg"`` is the same primary
optimisation with f = p fixed (so w = 1) and no secondary optimisation.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from offer.config import Config
from offer.critics import Baseline, critic_reinforce, init_baseline, update_baseline
from offer.envvars import importance_weight
from offer.evaluate import combine_strata, evaluate_strata
from offer.primary import (
    PrimaryState,
    diag_newton_step,
    gradient_and_hessian,
    init_primary,
    step_size,
)
from offer.rollout import Trajectory, rollout
from offer.secondary import secondary_optimisation, trace_cov_grad
from offer.tasks import Task


class RunState(NamedTuple):
    """Everything one run carries from one iteration of Alg. 3 to the next."""

    key: jax.Array
    eval_key: jax.Array
    theta: jax.Array
    primary: PrimaryState
    psi: jax.Array
    opt_state: optax.OptState
    baseline: Baseline
    env_steps: jax.Array


class EvalPoint(NamedTuple):
    """One evaluation on the original MDP."""

    env_steps: jax.Array
    penalty: jax.Array
    penalty_strata: jax.Array
    q: jax.Array


@dataclass(frozen=True)
class Trainer:
    """The pure per-run functions of ``make_train``."""

    init: Callable[[jax.Array], RunState]
    learn: Callable[[RunState, Trajectory], RunState]
    chunk: Callable[[RunState], tuple[RunState, EvalPoint]]
    evaluate: Callable[[RunState], tuple[RunState, EvalPoint]]


def make_train(task: Task, config: Config) -> Trainer:
    """Build the pure functions of one run of ``config.algo`` on ``task``."""
    envvars, policy = task.envvars, task.policy
    offer = config.algo == "offer"
    optimizer = optax.adam(config.proposal_lr, b1=config.proposal_b1, b2=config.proposal_b2)

    def init(key: jax.Array) -> RunState:
        key, eval_key = jax.random.split(key)
        theta = policy.init()
        psi = envvars.psi_from_probs(config.proposal_init) if offer else envvars.psi_true()
        psi = envvars.project(psi, config.q_min) if offer else psi
        return RunState(
            key,
            eval_key,
            theta,
            init_primary(theta),
            psi,
            optimizer.init(psi),
            init_baseline(envvars.n_strata, task.env.max_steps),
            jnp.zeros((), jnp.int32),
        )

    def learn(state: RunState, trajs: Trajectory) -> RunState:
        """Alg. 4 (primary) and Alg. 5 (secondary) on a batch of m trajectories."""
        strata = jax.vmap(envvars.stratum_index)(trajs.z)
        u, q = jax.vmap(critic_reinforce, (0, 0, None))(
            trajs, state.baseline.value[strata], config.gamma
        )
        log_w = jax.vmap(envvars.log_p)(trajs.z) - jax.vmap(envvars.log_f, (None, 0))(
            state.psi, trajs.z
        )
        w = importance_weight(log_w, 0.0) if offer else jnp.ones_like(log_w)
        g_raw, h_raw = jax.vmap(gradient_and_hessian, (None, 0, 0, 0, None))(
            policy, trajs, u, q, config.gamma
        )
        g = jnp.mean(w[:, None, None] * g_raw, axis=0)
        h = jnp.mean(w[:, None, None] * h_raw, axis=0)
        alpha_i = step_size(
            config.alpha,
            config.alpha_schedule,
            config.alpha_tau,
            config.alpha_power,
            state.primary.i + 1,
        )
        primary, d_theta = diag_newton_step(state.primary, g, h, alpha_i, config.damping)
        psi, opt_state = state.psi, state.opt_state
        if offer:
            grad_log_f = jax.vmap(envvars.grad_log_f, (None, 0))(psi, trajs.z)
            grad = trace_cov_grad(w, jnp.sum(g_raw**2, axis=(1, 2)), grad_log_f)
            psi, opt_state = secondary_optimisation(
                optimizer, opt_state, psi, grad, envvars, config.q_min
            )
        baseline = state.baseline
        for j in range(trajs.z.shape[0]):
            baseline = update_baseline(baseline, strata[j], q[j], trajs.mask[j], config.baseline_lr)
        return state._replace(
            theta=state.theta + d_theta,
            primary=primary,
            psi=psi,
            opt_state=opt_state,
            baseline=baseline,
            env_steps=state.env_steps + jnp.sum(trajs.mask).astype(jnp.int32),
        )

    def iteration(state: RunState, _: None) -> tuple[RunState, None]:
        """One pass of Alg. 3's loop: z ~ f_psi, tau ~ pi_theta, then learn."""
        key, key_z, key_tau = jax.random.split(state.key, 3)
        m = config.batch_size
        z = jax.vmap(envvars.sample_f, (0, None))(jax.random.split(key_z, m), state.psi)
        trajs = jax.vmap(rollout, (0, None, None, 0))(
            jax.random.split(key_tau, m), task, state.theta, z
        )
        return learn(state._replace(key=key), trajs), None

    def evaluate(state: RunState) -> tuple[RunState, EvalPoint]:
        eval_key, key = jax.random.split(state.eval_key)
        strata = evaluate_strata(key, task, state.theta, config.eval_episodes)
        point = EvalPoint(
            state.env_steps, combine_strata(task, strata), strata, envvars.probs(state.psi)
        )
        return state._replace(eval_key=eval_key), point

    def chunk(state: RunState) -> tuple[RunState, EvalPoint]:
        state, _ = jax.lax.scan(iteration, state, None, length=config.eval_every)
        return evaluate(state)

    return Trainer(init, learn, chunk, evaluate)


@dataclass(frozen=True)
class Curves:
    """Evaluation curves of one algorithm over runs: arrays are (runs, points[, ...])."""

    algo: str
    episode: np.ndarray  # (points,) episodes of training per run before each evaluation
    env_steps: np.ndarray  # (runs, points) environment steps used for training so far
    penalty: np.ndarray  # (runs, points) expected penalty on the original MDP
    penalty_strata: np.ndarray  # (runs, points, n_strata)
    q: np.ndarray  # (runs, points, n_vars) proposal probabilities


def run_keys(seed: int, runs: int) -> jax.Array:
    """One PRNG key per run; the same for every algorithm (common random numbers)."""
    return jax.random.split(jax.random.PRNGKey(seed), runs)


def train(
    task: Task,
    config: Config,
    runs: int,
    seed: int = 0,
    progress: Callable[[int], None] | None = None,
) -> Curves:
    """Train ``runs`` independent runs of Alg. 3 (vmapped) and return their evaluation curves.

    ``progress(episodes)`` is called after each chunk with the episodes done per run.
    """
    config = config.validated()
    if runs < 1:
        raise ValueError(f"runs must be >= 1, got {runs}")
    trainer = make_train(task, config)
    init = jax.jit(jax.vmap(trainer.init))
    chunk = jax.jit(jax.vmap(trainer.chunk), donate_argnums=0)
    evaluate = jax.jit(jax.vmap(trainer.evaluate), donate_argnums=0)
    state, first = evaluate(init(run_keys(seed, runs)))
    points = [jax.device_get(first)]
    for c in range(config.episodes // config.eval_every):
        state, point = chunk(state)
        points.append(jax.device_get(point))
        if progress is not None:
            progress((c + 1) * config.eval_every)
    stacked = jax.tree.map(lambda *xs: np.stack(xs, axis=1), *points)
    return Curves(
        algo=config.algo,
        episode=np.arange(len(points)) * config.eval_every,
        env_steps=stacked.env_steps,
        penalty=stacked.penalty,
        penalty_strata=stacked.penalty_strata,
        q=stacked.q,
    )
