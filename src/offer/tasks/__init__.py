"""The task catalogue: the built-in tasks, MLP policies in place of a task's own, and tasks loaded
from users' files, modules and entry points."""

from offer.core.task import Task, TaskError
from offer.tasks.loading import load_task, make, registered, tasks
from offer.tasks.mlp import mlp_fields, with_mlp, with_policy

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
]
