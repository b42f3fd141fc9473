"""The built-in learners, one module each; importing this package registers them
(``core/learner.py``): the paper's (the default) and PGPE."""

from offer.learners import paper, pgpe

__all__ = ["paper", "pgpe"]
