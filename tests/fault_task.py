"""A task file for the sweep's fault test: mountain car whose process dies at its first episode.

With ``OFFER_TEST_KILL_MARKER`` set to a path that does not exist yet, the first episode that
training steps writes the marker and kills its process (``os._exit``), once: a worker lost
mid-cell. Checking a task (``jax.eval_shape``) runs no callback, so the driver that loads the
task to check the sweep never dies. The numbers are those of mountain-car-unaliased.
"""

import os
from dataclasses import dataclass, replace
from pathlib import Path

import jax

import offer
from offer.envs import MountainCar


def _die_once(_: jax.Array) -> None:
    marker = os.environ.get("OFFER_TEST_KILL_MARKER")
    if marker and not Path(marker).exists():
        Path(marker).write_text("killed once")
        os._exit(1)


@dataclass(frozen=True)
class DyingMountainCar(MountainCar):
    """Mountain car whose reset calls ``_die_once`` on the host."""

    def reset(self, key, z):
        jax.debug.callback(_die_once, z)
        return super().reset(key, z)


def task() -> offer.Task:
    """mountain-car-unaliased with the dying environment."""
    base = offer.make("mountain-car-unaliased")
    return replace(base, env=DyingMountainCar(**vars(base.env)))
