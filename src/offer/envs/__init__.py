"""Functional JAX environments with environment variables ``z`` fixed at reset (gymnax-style).

An environment is any object with ``max_steps: int`` and three pure functions:

- ``reset(key, z) -> state``: a start state for an episode whose environment variables are z;
- ``step(key, state, action) -> (state, penalty, done)``: one transition; once ``done`` the
  state is frozen and the penalty is 0;
- ``observation(state) -> obs``: the float vector the policy's features are computed from.

Penalties are costs (lower is better), as in the paper's experiments.
"""

from offer.envs.helicopter import Helicopter, HelicopterParams, HelicopterState
from offer.envs.mountain_car import MountainCar, MountainCarParams, MountainCarState

__all__ = [
    "Helicopter",
    "HelicopterParams",
    "HelicopterState",
    "MountainCar",
    "MountainCarParams",
    "MountainCarState",
]
