"""Where a whole training's time goes besides the step: prints the figures behind
docs/performance.md's "A whole training against `offer bench`".

For each task named (default: mountain-car-unaliased), OFFER at the task's defaults, 48 runs,
split over the cores as ``offer`` does (one XLA device per core):

- ``compile``: compiling the training chunk and the evaluation (``offer bench``'s ``prepare``);
- the training's seconds and used environment steps per second from the end of its first chunk
  (compile, the first chunk and the snapshots below excluded; ``offer bench`` times only the
  first episodes, from the initial policy);
- at a few evaluation points, over 50 iterations: the episodes' mean length, the mean longest
  episode on each device, and the mean steps each device stepped (its longest episode rounded
  up to whole blocks, since a device steps its share of the runs block by block until the
  longest has ended); ``used`` = mean length / steps stepped is the share of the stepped steps
  that count.

    python benchmarks/padding_profile.py [TASK ...]
"""

from __future__ import annotations

import os
import sys
import time

os.environ.setdefault(  # one XLA device per core, as offer's command line sets it
    "XLA_FLAGS",
    "--xla_force_host_platform_device_count="
    f"{len(os.sched_getaffinity(0)) if hasattr(os, 'sched_getaffinity') else os.cpu_count()}",
)

import jax
import jax.numpy as jnp
import numpy as np

from offer.core.config import Config
from offer.core.rollout import block_steps, rollout_batch
from offer.core.task import Task
from offer.core.train import RunState, Snapshot, make_train, train
from offer.studies.bench import prepare
from offer.tasks.loading import make

RUNS, DRAWS = 48, 50


def lengths_at(
    task: Task, config: Config, state: RunState, devices: int
) -> tuple[float, float, float]:
    """Mean episode length, mean per-device longest episode and mean per-device steps stepped
    (the longest rounded up to whole blocks) over ``DRAWS`` iterations from ``state``."""
    trainer = make_train(task, config)

    @jax.jit
    def draw_and_roll(states: RunState) -> tuple[RunState, jax.Array]:
        """Alg. 3's draw and rollout for every run: each episode's length."""
        states, keys, z, owner = trainer.draw(states)
        return states, rollout_batch(keys, task, states.theta, z, owner).mask.sum(-1)

    states, rows = jax.tree.map(jnp.asarray, state), []
    for _ in range(DRAWS):
        states, steps = draw_and_roll(states)
        rows.append(np.asarray(steps))
    steps = np.array(rows).reshape(DRAWS, devices, -1)
    longest = steps.max(axis=2)
    block = block_steps(task.env.max_steps)
    stepped = np.ceil(longest / block) * block
    return float(steps.mean()), float(longest.mean()), float(stepped.mean())


def profile(name: str) -> None:
    """Print one task's compile time, training rate and used share of steps along training."""
    task = make(name)
    config = task.defaults.replace(algo="offer").validated()
    devices = max(d for d in range(1, jax.local_device_count() + 1) if RUNS % d == 0)
    compile_s = prepare(task, config, RUNS).compile_s
    points = config.episodes // config.eval_every
    wanted = {1, points // 4, points // 2, points}
    snapshots, first, spent = {}, [], [0.0]

    def keep(snapshot: Snapshot) -> bool:
        """Note the first chunk's end and keep the wanted states (time spent here excluded)."""
        start = time.perf_counter()
        point = len(snapshot.points) - 1
        if point in wanted:
            snapshots[point] = jax.device_get(snapshot.state)
        if point == 1:
            first.append((int(np.sum(snapshot.state.env_steps)), time.perf_counter()))
        spent[0] += time.perf_counter() - start if point > 1 else 0.0
        return False

    curves = train(task, config, RUNS, after_chunk=keep)
    seconds = time.perf_counter() - first[0][1] - spent[0]
    used = int(curves.env_steps[:, -1].sum()) - first[0][0]
    print(
        f"{name}: {devices} devices; compile {compile_s:.1f} s; after the first chunk "
        f"{seconds:.1f} s for {used:,} used steps, {used / seconds / 1e6:.2f} M used steps/s"
    )
    for point, state in sorted(snapshots.items()):
        mean, longest, stepped = lengths_at(task, config, state, devices)
        print(
            f"  after {point * config.eval_every:>6,} episodes: mean length {mean:6.1f}, longest"
            f" per device {longest:6.1f}, stepped {stepped:6.1f} (cap {task.env.max_steps}),"
            f" used {mean / stepped:.2f}"
        )


if __name__ == "__main__":
    for name in sys.argv[1:] or ["mountain-car-unaliased"]:
        profile(name)
