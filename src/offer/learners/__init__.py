"""The built-in learners, one module each; importing this package registers them
(``core/learner.py``): the paper's (the default), PGPE and PPO."""

from offer.learners import paper, pgpe, ppo

__all__ = ["paper", "pgpe", "ppo"]
