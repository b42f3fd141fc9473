"""An estimate of the memory a training run needs, checked before anything is allocated."""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp

from offer.core.config import Config, ConfigError
from offer.core.learner import episodes_per_iteration
from offer.core.rollout import padded_steps
from offer.core.task import Task, is_host, reset_env
from offer.core.train import make_train

GIB = 2**30
ROW_BYTES = 200  # host bytes of one curves.csv row read back as Python objects (csv.DictReader)
VALUE_BYTES = 170  # ... and of each of its values (a string in a dict, then in an array)
WORK_COPIES = 3  # per-step gradient terms alive at once while learning (rows, scaled, curvature)


@dataclass(frozen=True)
class Footprint:
    """The sizes (bytes) that a run's memory scales with, from the task's and config's shapes."""

    state: int  # one run's state (``RunState``)
    train_episode: int  # one training episode: its rollout buffers and its gradient's terms
    eval_episode: int  # one evaluation episode: its penalties, masks, noise and env state
    point: int  # one run's evaluation point (``EvalPoint``) on the device
    columns: int  # the values of one curves.csv row


@dataclass(frozen=True)
class Estimate:
    """Estimated peak bytes of a training run: on the device (state, rollouts) and the host."""

    state: int  # every run's state, before and after a chunk
    training: int  # a training iteration's episodes (runs x episodes per iteration)
    evaluation: int  # an evaluation's episodes (runs x strata x eval_episodes)
    curves: int  # the evaluation points, fetched to the host, then stacked
    rows: int  # curves.csv's rows as Python objects, written and read back

    @property
    def rollouts(self) -> int:
        """A chunk's episodes at its peak: training's or evaluation's (never both at once)."""
        return max(self.training, self.evaluation)

    @property
    def device(self) -> int:
        """What the accelerator holds at the peak of a chunk: the states and the episodes."""
        return self.state + self.rollouts

    @property
    def host(self) -> int:
        """What the host holds besides: the evaluation points (fetched after each chunk)."""
        return self.curves + self.rows

    @property
    def total(self) -> int:
        """What a CPU backend holds at the peak (device and host are one memory)."""
        return self.device + self.host


def tree_bytes(tree: Any) -> int:
    """Bytes of a pytree of arrays (or of ``jax.ShapeDtypeStruct``s)."""
    return sum(math.prod(x.shape) * jnp.dtype(x.dtype).itemsize for x in jax.tree.leaves(tree))


def estimate(
    footprint: Footprint,
    runs: int,
    batch_size: int,
    eval_episodes: int,
    n_strata: int,
    points: int,
) -> Estimate:
    """The peak memory of ``runs`` runs of ``points`` evaluation points (pure arithmetic).

    A chunk holds every run's state twice (in and out), then either a training iteration's
    runs x batch_size episodes or an evaluation's runs x n_strata x eval_episodes, whichever is
    larger (they are not alive at once); the curves keep runs x points evaluation points,
    stacked once more at the end, and curves.csv's rows are Python objects while written.
    """
    return Estimate(
        state=2 * runs * footprint.state,
        training=runs * batch_size * footprint.train_episode,
        evaluation=runs * n_strata * eval_episodes * footprint.eval_episode,
        curves=2 * runs * points * footprint.point,
        rows=runs * points * (ROW_BYTES + VALUE_BYTES * footprint.columns),
    )


def _per_step_work(task: Task, k: int) -> int:
    """Floats per step that computing a trajectory's gradient and curvature holds."""
    policy = task.policy
    hidden = getattr(policy, "hidden", None)
    if hidden is not None:  # an MLP: every layer's input and error at every step
        return int(getattr(policy, "obs_dim", k)) + sum(hidden) + policy.n_actions
    return k * max(int(getattr(policy, "n_actions", 1)), 1)


def episode_bytes(task: Task) -> tuple[int, int]:
    """Bytes of one training episode (its rollout buffers, its gradient's terms) and of one
    evaluation episode (penalties, masks, noise, environment state), by shape only."""
    policy, env, ev = task.policy, task.env, task.envvars
    key = jax.ShapeDtypeStruct((2,), jnp.uint32)
    theta = jax.eval_shape(policy.init, key)
    z = jax.ShapeDtypeStruct((ev.size,), jnp.float32)
    if is_host(env):  # stepped on the host: no environment state on the device
        obs = jax.ShapeDtypeStruct((env.observation_length(),), jnp.float32)
        env_state = 0
    else:
        shapes = jax.eval_shape(lambda k, z: reset_env(env, ev, k, z), key, z)
        obs = jax.eval_shape(env.observation, shapes)
        env_state = tree_bytes(shapes)
    idx, val = jax.eval_shape(task.features, obs)
    noise = jax.eval_shape(lambda k: policy.noise(k, 1), key)
    step_noise = jax.ShapeDtypeStruct(noise.shape[1:], noise.dtype)
    action, dist = jax.eval_shape(policy.act, theta, idx, val, step_noise)
    steps = int(env.max_steps)
    padded = padded_steps(steps)  # the rollout's buffers are whole blocks
    scalars = 2 * 4  # a step's penalty and mask
    record = tree_bytes((idx, val, action, dist)) + scalars
    common = padded * tree_bytes(step_noise) + 2 * env_state + tree_bytes(theta) + tree_bytes(z)
    work = steps * 4 * WORK_COPIES * _per_step_work(task, int(idx.shape[0]))
    training = 2 * padded * record + work + 2 * tree_bytes(theta) + common
    return training, 2 * padded * scalars + common


def footprint(task: Task, config: Config) -> Footprint:
    """The sizes of ``task`` and ``config``'s arrays, by shape only (``jax.eval_shape``): each
    episode also holds a copy of its run's theta (``rollout_batch`` gathers it per episode)."""
    ev = task.envvars
    key = jax.ShapeDtypeStruct((2,), jnp.uint32)
    state = tree_bytes(jax.eval_shape(make_train(task, config).init, key))
    train_episode, eval_episode = episode_bytes(task)
    reported = len(ev.report_names()) + len(ev.fstar_names())
    point = 4 * (8 + ev.n_strata + reported)
    columns = 9 + ev.n_strata + len(ev.marginal_names()) + reported
    return Footprint(state, train_episode, eval_episode, point, columns)


def run_estimate(task: Task, config: Config, runs: int) -> Estimate:
    """The estimated peak memory of training ``runs`` runs of ``config`` on ``task``."""
    points = 1 + -(-config.episodes // config.eval_every)
    return estimate(
        footprint(task, config),
        runs,
        episodes_per_iteration(config),
        config.eval_episodes,
        task.envvars.n_strata,
        points,
    )


def host_available() -> int | None:
    """Bytes of host memory available now: MemAvailable, else the physical memory (or None)."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def device_available() -> int | None:
    """Bytes free on the accelerators (summed over the local devices: runs are split over
    them, ``parallel_over_runs``), or None on a CPU or where the backend does not tell."""
    free = 0
    for device in jax.local_devices():
        if device.platform == "cpu":
            return None
        try:
            stats = device.memory_stats() or {}
        except Exception:  # noqa: BLE001 - a backend without memory statistics
            return None
        if "bytes_limit" not in stats:
            return None
        free += int(stats["bytes_limit"]) - int(stats.get("bytes_in_use", 0))
    return free or None


def _gib(n: float) -> str:
    """Bytes in GiB, to one decimal (three figures below 0.1 GiB)."""
    return f"{n / GIB:,.1f} GiB" if n >= GIB / 10 else f"{n / GIB:.3g} GiB"


def _advice(config: Config, runs: int, need: Estimate, part: int, free: int) -> str:
    """What to lower: runs (with the most that would fit), then the lever that weighs most."""
    fit = int(free // (part / runs))
    levers = [f"runs (at most about {fit:,} fit)"] if fit >= 1 else []
    if need.host > need.rollouts:
        levers.append("the evaluation points (raise eval_every or lower episodes)")
    elif need.evaluation >= need.training and config.eval_episodes > 1:
        levers.append("eval_episodes (evaluation episodes per stratum)")
    elif need.training > need.evaluation and config.batch_size > 1:
        levers.append("batch_size (episodes per iteration)")
    if not levers:
        return "even one run does not fit: the task's episodes or its policy are too large"
    return "lower " + ", or ".join(levers)


def check_memory(task: Task, configs: list[Config], runs: int) -> None:
    """Refuse a run whose estimated memory exceeds what this machine has free (``ConfigError``
    giving both figures in GiB and what to lower), before anything is allocated."""
    device, host = device_available(), host_available()
    for config in configs:
        need = run_estimate(task, config.validated(), runs)
        checks = [(need.total, host, "host memory")]
        if device is not None:
            checks = [(need.device, device, "accelerator memory"), (need.host, host, "host memory")]
        for part, free, where in checks:
            if free is not None and part > free:
                raise ConfigError(
                    f"{runs:,} run(s) of {config.algo} on {task.name} need about {_gib(part)} "
                    f"of {where}, more than the {_gib(free)} free: "
                    f"{_advice(config, runs, need, part, free)}"
                )


def check_evaluation_memory(task: Task, runs: int, episodes: int) -> None:
    """Refuse evaluating ``runs`` saved policies with ``episodes`` episodes per stratum where
    those episodes (all rolled out at once) would not fit in the free memory."""
    free = device_available() or host_available()
    need = runs * task.envvars.n_strata * episodes * episode_bytes(task)[1]
    if free is not None and need > free:
        fit = int(free // (need / episodes))
        raise ConfigError(
            f"evaluating {runs:,} run(s) of {task.name} with {episodes:,} episodes per stratum "
            f"needs about {_gib(need)} of memory, more than the {_gib(free)} free: lower the "
            f"episodes per stratum (--episodes{f', at most about {fit:,} fit' if fit else ''})"
        )
