"""Small tasks of the users' JAX protocol: a 1-D walk with a rare flag, and a one-step dock
whose penalty reads every variable by name."""

from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp

import offer
from offer.envvars import Bernoulli, Categorical, Normal, Product
from offer.features import Linear
from offer.policies import LinearSoftmax


class S(NamedTuple):
    x: jax.Array
    z: jax.Array
    done: jax.Array


@dataclass(frozen=True)
class Walk:
    """A 1-D walk to the right; the rare flag doubles the cost per step."""

    max_steps: int = 20

    def reset(self, key, z):
        return S(jnp.zeros((1,)), z, jnp.array(False))

    def step(self, key, state, action):
        x = state.x + (action - 0.5)
        done = x[0] >= 3.0
        return S(x, state.z, done), 1.0 + state.z["rare"], done

    def observation(self, state):
        return state.x


def walk_task(env=None, **changes) -> offer.Task:
    features = Linear((0.0,), (3.0,))
    parts = {
        "name": "walk",
        "env": env or Walk(),
        "envvars": Product(rare=Bernoulli(0.1)),
        "features": features,
        "policy": LinearSoftmax(features.dim, 2),
    }
    return offer.Task(**{**parts, **changes})


class Dock(NamedTuple):
    z: dict
    done: jax.Array


@dataclass(frozen=True)
class NamedDock:
    """One step whose penalty reads every variable by name: 100 ice + 10 berth + wind."""

    max_steps: int = 1

    def reset(self, key, z):
        return Dock(z, jnp.array(False))

    def step(self, key, state, action):
        z = state.z
        penalty = 100.0 * z["ice"] + 10.0 * z["berth"].astype(jnp.float32) + z["wind"]
        return Dock(z, jnp.array(True)), penalty, jnp.array(True)

    def observation(self, state):
        return jnp.zeros((1,))


def dock_task(env=None) -> offer.Task:
    features = Linear((0.0,), (1.0,))
    envvars = Product(
        ice=Bernoulli(0.02), berth=Categorical((0.5, 0.3, 0.2)), wind=Normal(0.0, 1.0)
    )
    return offer.Task("dock", env or NamedDock(), envvars, features, LinearSoftmax(features.dim, 2))
