"""The presets of ``offer run --preset``: ``faithful``, the paper's algorithm (every task's
defaults), and ``robust``, the measured-best levers of docs/design.md s.11 on top of them."""

from __future__ import annotations

from offer.core.config import Config, ConfigError
from offer.core.task import Task
from offer.tasks.mlp import can_squash, with_squashed

PRESETS = ("faithful", "robust")


def robust(task: Task, config: Config | None = None) -> tuple[Task, Config]:
    """The task with its continuous actions squashed into their bounds (where it has both), and
    ``config`` (default: the task's defaults) with the robust levers on (``Config.robust``)."""
    config = task.defaults if config is None else config
    return (with_squashed(task) if can_squash(task) else task), config.robust()


def with_preset(name: str, task: Task, config: Config | None = None) -> tuple[Task, Config]:
    """The task and config of a preset; ``faithful`` changes nothing."""
    config = task.defaults if config is None else config
    if name == "faithful":
        return task, config
    if name == "robust":
        return robust(task, config)
    raise ConfigError(f"unknown preset {name!r}; choose from {', '.join(PRESETS)}")
