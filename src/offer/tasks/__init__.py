"""The task catalogue: the built-in tasks, other policies in place of a task's own (an MLP, a
residual network, squashed actions), and tasks loaded from users' files, modules
and entry points."""

from offer.core.task import Task, TaskError
from offer.tasks.loading import load_task, make, registered, tasks
from offer.tasks.mlp import mlp_fields, with_mlp, with_policy, with_residual, with_squashed

__all__ = [
    "Task",
    "TaskError",
    "load_task",
    "make",
    "mlp_fields",
    "registered",
    "tasks",
    "with_mlp",
    "with_policy",
    "with_residual",
    "with_squashed",
]
