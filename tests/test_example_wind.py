"""The wind example (examples/cartpole_wind.py): its wind is exactly a force on the cart.

Oracle: CartPole's equations are linear in the force, so a WindyCartPole step with wind F and
the push +10 N (action 1) must equal gymnax's own CartPole step with ``force_mag = 10 + F``, and
with the push -10 N (action 0) the step with ``force_mag = 10 - F``.
"""

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

gymnax = pytest.importorskip("gymnax")

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
from gymnax.environments.classic_control.cartpole import CartPole, EnvState  # noqa: E402

EXAMPLE = Path(__file__).parent.parent / "examples" / "cartpole_wind.py"


def _example():
    spec = importlib.util.spec_from_file_location("cartpole_wind", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("wind", [-7.0, -2.5, 0.0, 3.0, 9.0])
@pytest.mark.parametrize("action", [0, 1])
def test_the_wind_is_a_force_on_the_cart(wind, action):
    example = _example()
    windy, plain = example.WindyCartPole(), CartPole()
    rng = np.random.default_rng(0)
    for _ in range(8):
        x, x_dot, theta, theta_dot = rng.uniform(-0.2, 0.2, 4)
        state = EnvState(x=x, x_dot=x_dot, theta=theta, theta_dot=theta_dot, time=3)
        key = jax.random.key(0)
        params = windy.default_params.replace(wind=wind)
        _, got, _, done, _ = windy.step_env(key, state, action, params)
        force = 10.0 + wind if action == 1 else 10.0 - wind
        _, want, _, want_done, _ = plain.step_env(
            key, state, action, plain.default_params.replace(force_mag=force)
        )
        for field in ("x", "x_dot", "theta", "theta_dot"):
            np.testing.assert_allclose(
                getattr(got, field), getattr(want, field), rtol=1e-5, atol=1e-6
            )
        assert bool(done) == bool(want_done)


def test_the_task_draws_the_wind_from_a_standard_normal_and_falls_cost_the_lost_steps():
    example = _example()
    task = example.make_task()
    assert task.name == "cartpole-wind" and task.envvars.names == ("wind",)
    member = task.envvars.members["wind"]
    assert (member.mean, member.std) == (0.0, 1.0)
    for w in (-1.5, 0.0, 2.0):  # z reaches the dynamics as WIND newtons per std
        state = task.env.reset(jax.random.key(1), jnp.array([w]))
        assert float(state.params.wind) == pytest.approx(example.WIND * w)
    step = type("Step", (), {})()
    step.params = example.WindyCartPole().default_params
    step.done = jnp.array([True, True, False])
    step.next_state = type("S", (), {"time": jnp.array([120, 500, 40])})()
    np.testing.assert_array_equal(example.penalty(step), [380.0, 0.0, 0.0])
