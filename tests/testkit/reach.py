"""A one-step task whose expected return is quadratic in the policy's mean action, so that the
sigma-smoothed gradient and the optimum under p are known in closed form.

The linear Gaussian policy reads a constant feature (bias 1; the observation is 0), so its mean
action is theta[1]; the penalty is ||a - c_z||^2 with c_z = TARGETS[rare] + OFFSETS[kind] for a
rare flag and (optionally) a Categorical kind. With action noise sigma_a n, E[J | z] =
-||theta[1] - c_z||^2 - A sigma_a^2 and the gradient in theta[1] is -2 (theta[1] - c_z)
(theta[0] does not matter); under p the optimum is theta[1] = E_p[c_z].
"""

from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

import offer
from offer.envvars import Bernoulli, Categorical, Product
from offer.features import Linear
from offer.policies import LinearGaussian

TARGETS = np.asarray([[0.5, -0.25], [-3.0, 4.0]], np.float32)  # normal, rare
OFFSETS = np.asarray([[0.0, 0.0], [0.3, 0.1], [-0.2, 0.6]], np.float32)  # per kind
P_RARE = 0.05
P_KIND = (0.6, 0.3, 0.1)


class Here(NamedTuple):
    z: dict
    done: jax.Array


@dataclass(frozen=True)
class Reach:
    """One step: the penalty ||a - c_z||^2, c_z from the rare flag."""

    max_steps: int = 1

    def reset(self, key, z):
        return Here(z, jnp.array(False))

    def step(self, key, state, action):
        target = jnp.asarray(TARGETS)[state.z["rare"].astype(jnp.int32)]
        if "kind" in state.z:
            target = target + jnp.asarray(OFFSETS)[state.z["kind"]]
        return Here(state.z, jnp.array(True)), jnp.sum((action - target) ** 2), jnp.array(True)

    def observation(self, state):
        return jnp.zeros((1,))


def reach_task(sigma_a: float = 0.1, kinds: bool = True) -> offer.Task:
    """The task with P(rare) = ``P_RARE``, the kind (if ``kinds``) ~ ``P_KIND`` and action
    noise ``sigma_a``."""
    features = Linear((0.0,), (1.0,))
    policy = LinearGaussian(features.dim, 2, sigma=sigma_a)
    envvars = (
        Product(rare=Bernoulli(P_RARE), kind=Categorical(P_KIND))
        if kinds
        else Product(rare=Bernoulli(P_RARE))
    )
    return offer.Task("reach", Reach(), envvars, features, policy)


def strata(kinds: bool = True) -> list[tuple[float, np.ndarray]]:
    """Every value of z with its probability under p and its target c_z."""
    if not kinds:
        return [(1.0 - P_RARE, TARGETS[0]), (P_RARE, TARGETS[1])]
    return [
        ((P_RARE if r else 1.0 - P_RARE) * pk, TARGETS[r] + OFFSETS[k])
        for r in (0, 1)
        for k, pk in enumerate(P_KIND)
    ]


def expected_gradient(theta: np.ndarray, kinds: bool = True) -> np.ndarray:
    """d E_p[J] / d theta by exact enumeration over z (theta of shape (2, 2))."""
    grad = np.zeros_like(theta)
    for p, target in strata(kinds):
        grad[1] += p * -2.0 * (theta[1] - target)
    return grad


def optimum(kinds: bool = True) -> np.ndarray:
    """theta[1] maximising E_p[J]: E_p[c_z]."""
    return sum(p * target for p, target in strata(kinds))
