"""OFFER: off-environment reinforcement learning (Ciosek & Whiteson, AAAI 2017) in JAX."""

from offer.config import Config, ConfigError
from offer.results import load_results, save_results
from offer.tasks import Task, make, tasks
from offer.train import Curves, make_train, train

__all__ = [
    "Config",
    "ConfigError",
    "Curves",
    "Task",
    "load_results",
    "make",
    "make_train",
    "save_results",
    "tasks",
    "train",
]
