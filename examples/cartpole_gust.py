"""OFFER on a simulator we did not write: gymnax's CartPole with a rare, strong gust.

In 1% of episodes (``gust = 1``) a steady gust pushes the pole over: it adds ``GUST``
rad/s^2 to the pole's angular acceleration for the whole episode (a bit over half of what the
cart's push can give). The policy sees whether it is gusty (``observe``), so it can learn to
lean into the gust, but it must first see gusts to learn it. A fall costs the steps it lost
(500 - t); a fall in a gust costs ``GUST_COST`` times as much (the crash in a storm that the
controller must avoid), which makes the gust a *significant* rare event: it dominates the
expected cost of a policy that cannot handle it.

Run it:  offer run examples/cartpole_gust.py:make_task --runs 16 --episodes 5000
"""

from __future__ import annotations

import jax.numpy as jnp
from flax import struct
from gymnax.environments.classic_control.cartpole import CartPole, EnvParams

import offer
from offer.envvars import Bernoulli, Product

GUST = 2.0  # rad/s^2 on the pole while it is gusty
GUST_COST = 100.0  # a fall in a gust costs this many times a normal fall
P_GUST = 0.01


@struct.dataclass
class GustParams(EnvParams):
    """CartPole-v1's parameters and the gust's push on the pole (0 when calm)."""

    gust: float = 0.0


class GustyCartPole(CartPole):
    """gymnax CartPole-v1 whose pole is pushed by ``params.gust`` (rad/s^2) every step."""

    @property
    def default_params(self) -> GustParams:
        return GustParams()

    def step_env(self, key, state, action, params):
        obs, state, reward, done, info = super().step_env(key, state, action, params)
        state = state.replace(theta_dot=state.theta_dot + params.tau * params.gust)
        done = self.is_terminal(state, params)
        return self.get_obs(state), state, reward, done, info


def penalty(step) -> jnp.ndarray:
    """The steps lost when the pole falls (500 - t), GUST_COST times that in a gust."""
    cap = step.params.max_steps_in_episode
    fell = step.done & (step.next_state.time < cap)
    lost = jnp.where(fell, cap - step.next_state.time, 0).astype(jnp.float32)
    return lost * jnp.where(step.z["gust"] > 0.5, GUST_COST, 1.0)


def make_task() -> offer.Task:
    """The task: GustyCartPole, gust ~ Bernoulli(0.01), observed by the policy."""
    return offer.adapters.gymnax(
        GustyCartPole(),
        Product(gust=Bernoulli(P_GUST, labels=("calm", "gust"))),
        apply=lambda params, z: params.replace(gust=GUST * z["gust"]),
        penalty=penalty,
        observe=("gust",),
        name="cartpole-gust",
        # PGPE's Adam step, the best measured (docs/pgpe/README.md, "The other tasks")
        learner_defaults={"pgpe": {"adam_lr": 0.1}},
        description="gymnax CartPole-v1 with a rare (1%) gust that pushes the pole over; "
        "a fall costs the steps lost, 100x in a gust",
    )
