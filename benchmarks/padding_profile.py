"""Where a full training's time goes besides the environment: prints the figures behind
docs/performance.md's "Why a reproduction trains slower than `offer bench`".

For each task named (default: mountain-car-unaliased), OFFER at the task's defaults, 48 runs,
split over the cores as ``offer`` does (one XLA device per core):

- ``compile_s``: compiling the training chunk and the evaluation (``offer bench``'s ``prepare``);
- ``train_s`` and the used environment steps per second over the whole training, compile
  excluded (``offer bench`` times only the first episodes, from the initial policy);
- at a few evaluation points, the episodes' mean length and the mean over 50 iterations of
  the longest episode on each device: a device steps its share of the runs until the longest
  has ended, so ``used`` = mean / longest is the fraction of the stepped steps that count.

    python benchmarks/padding_profile.py [TASK ...]
"""

from __future__ import annotations

import os
import sys
import time

os.environ.setdefault(  # one XLA device per core, as offer's command line sets it
    "XLA_FLAGS", f"--xla_force_host_platform_device_count={len(os.sched_getaffinity(0))}"
)

import jax
import jax.numpy as jnp
import numpy as np

from offer.core.rollout import rollout_batch
from offer.core.train import Snapshot, make_train, train
from offer.studies.bench import prepare
from offer.tasks.loading import make

RUNS, DRAWS = 48, 50


def lengths_at(task, config, state, devices: int) -> tuple[float, float]:
    """Mean episode length and mean per-device longest episode over ``DRAWS`` iterations."""
    trainer = make_train(task, config)

    @jax.jit
    def draw_and_roll(states):
        states, keys, z, owner = trainer.draw(states)
        return states, rollout_batch(keys, task, states.theta, z, owner).mask.sum(-1)

    states, rows = jax.tree.map(jnp.asarray, state), []
    for _ in range(DRAWS):
        states, steps = draw_and_roll(states)
        rows.append(np.asarray(steps))
    steps = np.array(rows).reshape(DRAWS, devices, RUNS // devices)
    return float(steps.mean()), float(steps.max(axis=2).mean())


def profile(name: str) -> None:
    """Print one task's compile time, training rate and used fraction along training."""
    task = make(name)
    config = task.defaults.replace(algo="offer").validated()
    devices = max(d for d in range(1, jax.local_device_count() + 1) if RUNS % d == 0)
    compile_s = prepare(task, config, RUNS).compile_s
    points = config.episodes // config.eval_every
    wanted = {1, points // 4, points // 2, points}
    snapshots = {}

    def keep(snapshot: Snapshot) -> bool:
        if len(snapshot.points) - 1 in wanted:
            snapshots[len(snapshot.points) - 1] = jax.device_get(snapshot.state)
        return False

    start = time.perf_counter()
    curves = train(task, config, RUNS, after_chunk=keep)
    train_s = time.perf_counter() - start - compile_s
    used = int(curves.env_steps[:, -1].sum())
    print(
        f"{name}: {devices} devices; compile {compile_s:.1f} s; training {train_s:.1f} s, "
        f"{used:,} used steps, {used / train_s / 1e6:.2f} M used steps/s"
    )
    for point, state in sorted(snapshots.items()):
        mean, longest = lengths_at(task, config, state, devices)
        print(
            f"  after {point * config.eval_every:>6,} episodes: mean length {mean:6.1f}, longest"
            f" per device {longest:6.1f} (cap {task.env.max_steps}), used {mean / longest:.2f}"
        )


if __name__ == "__main__":
    for name in sys.argv[1:] or ["mountain-car-unaliased"]:
        profile(name)
