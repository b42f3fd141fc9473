"""The task catalogue: the built-in tasks, other policies in place of a task's own (an MLP, a
residual network, squashed actions), the presets, and tasks loaded from users' files, modules
and entry points."""

from offer.core.task import Task, TaskError
from offer.tasks.loading import load_task, make, registered, tasks
from offer.tasks.mlp import mlp_fields, with_mlp, with_policy, with_residual, with_squashed
from offer.tasks.presets import PRESETS, robust, with_preset

__all__ = [
    "PRESETS",
    "Task",
    "TaskError",
    "load_task",
    "make",
    "mlp_fields",
    "registered",
    "robust",
    "tasks",
    "with_mlp",
    "with_policy",
    "with_preset",
    "with_residual",
    "with_squashed",
]
