"""OFFER on gymnax's CartPole with a steady wind whose strong values are rare.

A steady horizontal wind pushes the cart for the whole episode: ``WIND * w`` newtons with
w ~ Normal(0, 1), unobserved (the policy must infer it from how the cart drifts). The cart's
own push is 10 N: a wind within 2 std (5 N) is held by a policy that balances in calm air,
a wind beyond about 3.5 std (8.75 N) made every policy we trained fall (the cart can only
cancel it by pushing one way 94% of the time), and in between it takes a policy that has
learned to lean against it. A fall
costs the steps it lost (500 - t). A policy that balances in calm and moderate wind has an
expected penalty made almost wholly of the strong winds of the tails (|w| > 2 std: 4.6% of
episodes), which makes the tail a *significant* rare event of a continuous variable: PG sees
few of its episodes, while OFFER, ``oversample`` and ``fixed-is`` can widen the wind's proposal.

The wind enters CartPole's equations as an extra force on the cart, and they are linear in the
force: ``step_env`` adds its contribution to the accelerations of gymnax's Euler step (the same
as adding it to the cart's push before the step).

Run it:  offer run examples/cartpole_wind.py:make_task --runs 16 --episodes 5000
"""

from __future__ import annotations

import jax.numpy as jnp
from flax import struct
from gymnax.environments.classic_control.cartpole import CartPole, EnvParams

import offer
from offer.envvars import Normal, Product

WIND = 2.5  # newtons on the cart per std of w (the cart's own push is 10 N)


@struct.dataclass
class WindParams(EnvParams):
    """CartPole-v1's parameters and the wind's force on the cart (N, 0 when calm)."""

    wind: float = 0.0


class WindyCartPole(CartPole):
    """gymnax CartPole-v1 whose cart is pushed by a steady ``params.wind`` (N) every step."""

    @property
    def default_params(self) -> WindParams:
        return WindParams()

    def step_env(self, key, state, action, params):
        obs, after, reward, done, info = super().step_env(key, state, action, params)
        cos = jnp.cos(state.theta)
        push = params.wind / params.total_mass
        theta_acc = (
            -cos
            * push
            / (params.length * (4.0 / 3.0 - params.masspole * cos**2 / params.total_mass))
        )
        x_acc = push - params.polemass_length * theta_acc * cos / params.total_mass
        after = after.replace(
            x_dot=after.x_dot + params.tau * x_acc,
            theta_dot=after.theta_dot + params.tau * theta_acc,
        )
        return self.get_obs(after), after, reward, self.is_terminal(after, params), info


def penalty(step) -> jnp.ndarray:
    """The steps lost when the pole falls or the cart leaves the track (500 - t)."""
    cap = step.params.max_steps_in_episode
    fell = step.done & (step.next_state.time < cap)
    return jnp.where(fell, cap - step.next_state.time, 0).astype(jnp.float32)


def make_task() -> offer.Task:
    """The task: WindyCartPole, w ~ Normal(0, 1), the wind WIND * w unobserved."""
    return offer.adapters.gymnax(
        WindyCartPole(),
        Product(wind=Normal(0.0, 1.0)),
        apply=lambda params, z: params.replace(wind=WIND * z["wind"]),
        penalty=penalty,
        name="cartpole-wind",
        # PGPE's Adam step, the best measured (docs/pgpe/README.md, "The other tasks")
        learner_defaults={"pgpe": {"adam_lr": 0.3}},
        description="gymnax CartPole-v1 with a steady unobserved wind on the cart, "
        "Normal(0, 2.5 N); winds beyond 2 std (4.6%) make most of a good policy's falls",
    )
