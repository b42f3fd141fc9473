"""OFFER: off-environment reinforcement learning (Ciosek & Whiteson, AAAI 2017) in JAX."""

from offer import adapters, envvars, policies
from offer.adapters import to_gymnasium
from offer.checkpoint import load_policy, load_proposal
from offer.config import Config, ConfigError
from offer.loading import load_task
from offer.results import load_results, save_results
from offer.tasks import Task, TaskError, make, tasks, with_mlp
from offer.train import Curves, make_train, train

__all__ = [
    "Config",
    "ConfigError",
    "Curves",
    "Task",
    "TaskError",
    "adapters",
    "envvars",
    "load_task",
    "load_policy",
    "load_proposal",
    "load_results",
    "make",
    "make_train",
    "policies",
    "save_results",
    "tasks",
    "to_gymnasium",
    "train",
    "with_mlp",
]
