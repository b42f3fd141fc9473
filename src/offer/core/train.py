"""OFFER, Alg. 3: sample z ~ f_psi and a trajectory, then the primary and secondary steps.

``make_train(task, config)`` returns pure functions (PureJaxRL-style): per run, ``init(key)`` and
``learn(state, trajectories)``; over a batch of runs (a leading axis on every leaf of the
state), ``chunk(states)`` (``eval_every`` iterations of Alg. 3 followed by an evaluation) and
``evaluate(states)``. The batch is explicit in ``chunk`` so that all runs' episodes are stepped
together and stop as soon as all have ended (see ``rollout.py``); everything per run is
vmapped. ``train`` jits them and calls ``chunk`` once per evaluation point, which is where the
progress bar advances. What the algorithms share is here; what differs (the proposal's start,
the weights, the proposal's step) is their ``Algorithm`` (``core/algorithm.py``, ``offer.algos``):
``algo="pg"`` is the same primary optimisation with f = p fixed (so w = 1) and no secondary
optimisation.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from offer.core.algorithm import get_algorithm
from offer.core.allocation import discrete_only, draw_z
from offer.core.config import Config, ConfigError
from offer.core.devices import parallel_over_runs
from offer.core.diagnostics import (
    WeightStats,
    ess_fraction,
    max_weight,
    mean_w2,
    weight_stats_add,
    weight_stats_fresh,
    weight_stats_init,
)
from offer.core.evaluate import combine_strata, combined_se, evaluate_strata
from offer.core.learner import get_learner, trained_task
from offer.core.rollout import Trajectory, rollout_batch
from offer.core.secondary import (
    GradNorms,
    grad_norms_close,
    grad_norms_init,
    grad_norms_update,
    implied_proposal,
)
from offer.core.task import Task, is_host
from offer.policies import Params


class RunState(NamedTuple):
    """Everything one run carries from one iteration of Alg. 3 to the next."""

    key: jax.Array
    eval_key: jax.Array  # the next evaluation's key
    last_eval_key: jax.Array  # the key the last evaluation used (to reproduce it, offer evaluate)
    theta: Params  # the policy's parameters (an array for linear policies, else a pytree)
    primary: Any  # the primary optimiser's state: Newton's running H_M and i, or Adam's
    psi: jax.Array
    opt_state: optax.OptState
    critic: Any  # the critic's state: Alg. 1's baseline or Alg. 2's weights
    env_steps: jax.Array
    grad_norms: GradNorms  # E[w_c^2 ||g_raw||^2] per discrete combination, for f* (secondary)
    weight_stats: WeightStats  # the importance weights since the last evaluation (diagnostics)


class EvalPoint(NamedTuple):
    """One evaluation on the original MDP."""

    env_steps: jax.Array
    penalty: jax.Array
    penalty_strata: jax.Array
    eval_se: jax.Array
    q: jax.Array
    fstar: jax.Array  # the implied optimal proposal f* (``fstar_names``) from the last chunk
    ess_fraction: jax.Array  # the last chunk's weights: (sum w)^2 / (n sum w^2); NaN before
    max_w: jax.Array  # ... their largest
    mean_w2: jax.Array  # ... and the mean of w^2


@dataclass(frozen=True)
class Trainer:
    """The pure per-run functions of ``make_train``."""

    init: Callable[[jax.Array], RunState]  # one run
    learn: Callable[[RunState, Trajectory, jax.Array], RunState]  # one run: its episodes, keys
    chunk: Callable[[RunState], tuple[RunState, EvalPoint]]  # a batch of runs
    evaluate: Callable[[RunState], tuple[RunState, EvalPoint]]  # a batch of runs
    draw: Callable[[RunState], tuple[RunState, jax.Array, jax.Array, jax.Array]]  # a batch
    follow: Callable[[RunState, jax.Array, jax.Array], tuple[Params, jax.Array]]  # a batch
    learn_batch: Callable[[RunState, Trajectory, jax.Array], RunState]  # a batch of runs
    task: Task  # the task as the learner trains it (``trained_task``: PPO's learned std)


POLICY_INIT = 0x9E37  # folded into a run's key for its policy's initial parameters


def chunk_lengths(episodes: int, eval_every: int) -> list[int]:
    """Iterations between evaluations: ``eval_every`` each, the last one shorter if need be."""
    full, rest = divmod(episodes, eval_every)
    return [eval_every] * full + ([rest] if rest else [])


def make_train(task: Task, config: Config, chunk_length: int | None = None) -> Trainer:
    """Build the pure functions of one run of ``config.algo`` on ``task``.

    ``chunk`` runs ``chunk_length`` iterations (default ``config.eval_every``) then evaluates.
    """
    chunk_length = config.eval_every if chunk_length is None else chunk_length
    task = trained_task(task, config.learner)  # the learner's policy (PPO's learned log std)
    envvars, policy = task.envvars, task.policy
    algorithm = get_algorithm(config.algo)
    if config.allocation == "systematic" and (why := discrete_only(envvars)):
        raise ConfigError(
            f"allocation='systematic' allocates a batch over discrete strata, and {task.name!r} "
            f"has none to allocate over: {why}; use allocation='iid'"
        )
    optimizer = optax.adam(config.proposal_lr, b1=config.proposal_b1, b2=config.proposal_b2)
    learner = get_learner(config.learner)
    learning, spread = learner.build(task, config), learner.spread

    def init(key: jax.Array) -> RunState:
        theta = policy.init(jax.random.fold_in(key, POLICY_INIT))
        primary, critic = learning.init(theta)
        key, eval_key = jax.random.split(key)
        psi = algorithm.psi_init(envvars, config)
        return RunState(
            key,
            eval_key,
            eval_key,
            theta,
            primary,
            psi,
            algorithm.proposal_state(optimizer, psi),
            critic,
            jnp.zeros((), jnp.int32),
            grad_norms_init(envvars.n_discrete),
            weight_stats_init(),
        )

    def learn(state: RunState, trajs: Trajectory, keys: jax.Array) -> RunState:
        """The learner's step (Alg. 4 for the paper's) and Alg. 5 on one run's batch."""
        w = algorithm.weights(envvars, config, state.psi, trajs)
        step = learning.learn(state.theta, state.primary, state.critic, trajs, w, keys)
        grad_norms = state.grad_norms
        if envvars.n_discrete:
            grad_norms = grad_norms_update(grad_norms, envvars, state.psi, step.z, step.g_sqnorm)
        psi, opt_state = algorithm.proposal_step(
            envvars, config, optimizer, state.opt_state, state.psi, step.z, step.w, step.g_sqnorm
        )
        return state._replace(
            theta=step.theta,
            primary=step.primary,
            psi=psi,
            opt_state=opt_state,
            critic=step.critic,
            env_steps=state.env_steps + jnp.sum(trajs.mask).astype(jnp.int32),
            grad_norms=grad_norms,
            weight_stats=weight_stats_add(state.weight_stats, step.w),
        )

    def draw(states: RunState) -> tuple[RunState, jax.Array, jax.Array, jax.Array]:
        """Alg. 3 lines 1-2 for every run: z ~ f and the episodes' keys (runs x m each, times
        the learner's spread: a draw's episodes share its z and key), and each one's run."""
        runs, m = states.key.shape[0], config.batch_size
        keys = jax.vmap(lambda k: jax.random.split(k, 3))(states.key)

        z = jax.vmap(lambda k, psi: draw_z(algorithm, envvars, config, k, psi, m))(
            keys[:, 1], states.psi
        )
        tau_keys = jax.vmap(lambda k: jax.random.split(k, m))(keys[:, 2]).reshape(runs * m, -1)
        z = z.reshape(runs * m, -1)
        if spread > 1:
            tau_keys, z = jnp.repeat(tau_keys, spread, axis=0), jnp.repeat(z, spread, axis=0)
        owner = jnp.repeat(jnp.arange(runs), m * spread)
        return states._replace(key=keys[:, 0]), tau_keys, z, owner

    def follow(states: RunState, keys: jax.Array, owner: jax.Array) -> tuple[Params, jax.Array]:
        """The parameters the drawn episodes follow and whose each is: theta of its run, or
        the learner's own per episode (``Learning.explore``; then each episode owns its row)."""
        if learning.explore is None:
            return states.theta, owner
        runs = states.key.shape[0]
        per_run = keys.reshape(runs, -1, *keys.shape[1:])
        params = jax.vmap(learning.explore)(states.theta, states.primary, per_run)
        flat = jax.tree.map(lambda x: x.reshape(-1, *x.shape[2:]), params)
        return flat, jnp.arange(keys.shape[0])

    def learn_batch(states: RunState, trajs: Trajectory, keys: jax.Array) -> RunState:
        """``learn`` for every run, on its episodes (a leading axis of runs x episodes)."""
        runs = states.key.shape[0]
        trajs = jax.tree.map(lambda x: x.reshape(runs, -1, *x.shape[1:]), trajs)
        return jax.vmap(learn)(states, trajs, keys.reshape(runs, -1, *keys.shape[1:]))

    def iteration(states: RunState, _: None) -> tuple[RunState, None]:
        """One pass of Alg. 3's loop for every run: z ~ f_psi, tau ~ pi_theta, then learn."""
        states, keys, z, owner = draw(states)
        params, owner = follow(states, keys, owner)
        trajs = rollout_batch(keys, task, params, z, owner)
        return learn_batch(states, trajs, keys), None

    def evaluate(states: RunState) -> tuple[RunState, EvalPoint]:
        keys = jax.vmap(jax.random.split)(states.eval_key)
        strata = evaluate_strata(keys[:, 1], task, states.theta, config.eval_episodes)
        grad_norms = jax.vmap(grad_norms_close)(states.grad_norms)
        fstar = jax.vmap(lambda lm: implied_proposal(envvars, lm))(grad_norms.log_mean)
        point = EvalPoint(
            states.env_steps,
            combine_strata(task, strata.mean),
            strata.mean,
            combined_se(task, strata.var, config.eval_episodes),
            jax.vmap(envvars.report)(states.psi),
            fstar,
            jax.vmap(ess_fraction)(states.weight_stats),
            jax.vmap(max_weight)(states.weight_stats),
            jax.vmap(mean_w2)(states.weight_stats),
        )
        states = states._replace(
            eval_key=keys[:, 0],
            last_eval_key=keys[:, 1],
            grad_norms=grad_norms,
            weight_stats=weight_stats_fresh(states.key.shape[0]),
        )
        return states, point

    def chunk(states: RunState) -> tuple[RunState, EvalPoint]:
        states, _ = jax.lax.scan(iteration, states, None, length=chunk_length)
        return evaluate(states)

    return Trainer(init, learn, chunk, evaluate, draw, follow, learn_batch, task)


@dataclass(frozen=True)
class Curves:
    """Evaluation curves of one algorithm over runs: arrays are (runs, points[, ...]); the last
    axis of ``penalty_strata`` is named by ``strata``, of ``q`` by ``q_names`` and of ``fstar``
    by ``fstar_names`` (the task's ``stratum_names``, ``report_names``, ``fstar_names``)."""

    algo: str
    episode: np.ndarray  # (points,) iterations of Alg. 3 per run (episodes when m = 1) so far:
    # 0, eval_every, 2 eval_every, ..., and ``episodes`` last
    env_steps: np.ndarray  # (runs, points) environment steps used for training so far
    penalty: np.ndarray  # (runs, points) expected penalty on the original MDP
    penalty_strata: np.ndarray  # (runs, points, n_strata)
    eval_se: np.ndarray  # (runs, points) the evaluation's own standard error of ``penalty``
    q: np.ndarray  # (runs, points, n_reported) the proposal's probabilities (or mean, std)
    fstar: np.ndarray  # (runs, points, n_fstar) the implied optimal proposal (NaN until seen)
    # the importance weights over each interval (runs, points), NaN at the first point and where
    # not recorded (results written before offer recorded them): ESS / n, the largest, mean w^2
    ess_fraction: np.ndarray | None = None
    max_w: np.ndarray | None = None
    mean_w2: np.ndarray | None = None
    final_state: RunState | None = None  # every run's state after the last iteration (host)
    strata: tuple[str, ...] = ()
    q_names: tuple[str, ...] = ()
    fstar_names: tuple[str, ...] = ()

    def named(self, task: Task) -> Curves:
        """These curves with the task's names of their strata, q and f* entries."""
        ev = task.envvars
        return replace(
            self, strata=ev.stratum_names(), q_names=ev.report_names(), fstar_names=ev.fstar_names()
        )


def host_chunk(
    trainer: Trainer, eval_every: int
) -> Callable[[RunState], tuple[RunState, EvalPoint]]:
    """``chunk`` for an environment stepped on the host (Gymnasium): the same jitted draw and
    learning step around the host's rollout of the trainer's own task (PPO's policy acts with its
    learned std), then an evaluation (rolled out on the host too)."""
    task = trainer.task
    draw, follow = jax.jit(trainer.draw), jax.jit(trainer.follow)
    learn_batch = jax.jit(trainer.learn_batch)

    def chunk(states: RunState) -> tuple[RunState, EvalPoint]:
        for _ in range(eval_every):
            states, keys, z, owner = draw(states)
            params, owner = follow(states, keys, owner)
            states = learn_batch(states, rollout_batch(keys, task, params, z, owner), keys)
        return trainer.evaluate(states)

    return chunk


def run_keys(seed: int, runs: int) -> jax.Array:
    """One PRNG key per run; the same for every algorithm (common random numbers)."""
    return jax.random.split(jax.random.PRNGKey(seed), runs)


class Snapshot(NamedTuple):
    """Where a training run stands: its state after the last chunk and every point so far."""

    state: RunState
    points: list[EvalPoint]  # the initial evaluation, then one per chunk done


def check_trainable(task: Task) -> None:
    """Refuse a true p that makes a flag's value impossible (p = 0 or 1): there is nothing to
    learn or estimate for that value (its weight p/f is 0, its stratum's weight 0), and the
    baseline's log p is infinite. Evaluating under such a p is fine (``offer evaluate --p``)."""
    for name, member in task.envvars.members.items():
        p = getattr(member, "p", None)
        if isinstance(p, float) and p in (0.0, 1.0):
            raise ConfigError(
                f"{task.name}: {name} has true probability {p:g}, so its value "
                f"{'1' if p == 0.0 else '0'} never happens: there is nothing to learn or "
                "estimate for it; train with a probability strictly between 0 and 1 (or leave "
                "the variable out); offer evaluate --p may still use 0 or 1"
            )


def train(
    task: Task,
    config: Config,
    runs: int,
    seed: int = 0,
    progress: Callable[[int], None] | None = None,
    devices: int | None = None,
    resume: Snapshot | None = None,
    after_chunk: Callable[[Snapshot], bool] | None = None,
) -> Curves:
    """Train ``runs`` independent runs of Alg. 3 (vmapped) and return their evaluation curves.

    ``progress(episodes)`` is called after each chunk with the episodes done per run; runs are
    split over at most ``devices`` devices (``parallel_over_runs``). The split changes no
    number on the built-in tasks' defaults (tests/test_rollout.py), but XLA compiles each device's
    share of the batch anew and may order a float operation otherwise, so a run that amplifies
    its last bits can drift from its one-device twin (robust OFFER on robot-arm-continuous:
    a 4e-7 relative difference after 250 episodes; docs/robust/README.md).
    ``after_chunk(Snapshot)`` (checkpoints, interruptions) is called after each chunk and may
    return True to stop there: the curves then end at that point. ``resume`` continues from a
    ``Snapshot`` (a checkpoint): the rest of the run is the same as an uninterrupted one.
    """
    config = config.validated()
    if runs < 1:
        raise ConfigError(f"runs must be >= 1, got {runs}")
    check_trainable(task)
    trainer = make_train(task, config)
    states = jax.jit(jax.vmap(trainer.init))(run_keys(seed, runs))
    if resume is not None:
        states = jax.tree.map(jnp.asarray, resume.state)
    lengths = chunk_lengths(config.episodes, config.eval_every)
    chunks = {}  # one compiled chunk per length: eval_every, and a shorter last one if needed
    for length in set(lengths):
        part = trainer if length == config.eval_every else make_train(task, config, length)
        if is_host(task.env):
            chunks[length] = host_chunk(part, length)
        else:
            chunks[length], _ = parallel_over_runs(part.chunk, states, devices)
    if is_host(task.env):
        evaluate = trainer.evaluate
    else:
        evaluate, states = parallel_over_runs(trainer.evaluate, states, devices)
    if resume is None:
        state, first = evaluate(states)
        points = [jax.device_get(first)]
        newton = config.primary == "newton" and config.learner != "ppo"  # PPO steps by Adam
        if newton and np.any(points[0].penalty < 0):
            warnings.warn(
                f"{task.name}: the initial policy's expected penalty is negative "
                f"({float(points[0].penalty.min()):.4g}); Alg. 4's curvature estimate needs "
                "non-negative penalties (costs), so its steps may go the wrong way: give the "
                "task a penalty that is a cost (see docs/your-own-simulator.md)",
                stacklevel=2,
            )
    else:
        state, points = states, list(resume.points)
    for length in lengths[len(points) - 1 :]:
        state, point = chunks[length](state)
        points.append(jax.device_get(point))
        if progress is not None:
            progress(sum(lengths[: len(points) - 1]))
        if after_chunk is not None and after_chunk(Snapshot(state, points)):
            break
    return curves_of(config.algo, lengths, points, jax.device_get(state)).named(task)


def curves_of(
    algo: str, lengths: list[int], points: list[EvalPoint], state: RunState | None
) -> Curves:
    """The Curves of the evaluation points so far (the first ``len(points)`` of the run)."""
    stacked = jax.tree.map(lambda *xs: np.stack(xs, axis=1), *points)
    return Curves(
        algo=algo,
        episode=np.concatenate([[0], np.cumsum(lengths)])[: len(points)].astype(np.int64),
        env_steps=stacked.env_steps,
        penalty=stacked.penalty,
        penalty_strata=stacked.penalty_strata,
        eval_se=stacked.eval_se,
        q=stacked.q,
        fstar=stacked.fstar,
        ess_fraction=stacked.ess_fraction,
        max_w=stacked.max_w,
        mean_w2=stacked.mean_w2,
        final_state=state,
    )
