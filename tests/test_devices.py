"""The per-device split of runs (core/devices.py) on the suite's two CPU devices."""

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from offer.core.devices import parallel_over_runs


class State(NamedTuple):
    key: jax.Array  # (runs, 2): what parallel_over_runs counts the runs by
    x: jax.Array  # (runs,)
    empty: jax.Array  # (runs, 0): a task with no discrete combination has such a leaf


def step(s: State) -> tuple[State, jax.Array]:
    return s._replace(x=s.x + 1.0), s.x.sum(keepdims=True)


@pytest.mark.skipif(jax.local_device_count() < 2, reason="needs two devices")
def test_a_compiled_split_takes_its_own_output_back_with_a_zero_size_leaf():
    """An ahead-of-time compiled chunk (offer bench) is called again on the state it returned:
    every leaf, the zero-size one included, must come back split over the runs, or the call
    is refused for disagreeing shardings (robot-arm-continuous under offer bench did)."""
    runs = 4
    states = State(
        jnp.zeros((runs, 2), jnp.uint32), jnp.arange(runs, dtype=jnp.float32), jnp.zeros((runs, 0))
    )
    fn, states = parallel_over_runs(step, states, None)
    compiled = fn.lower(states).compile()
    for _ in range(3):
        states, per_device = compiled(states)
    assert all(leaf.sharding.spec == jax.sharding.PartitionSpec("runs") for leaf in states)
    np.testing.assert_array_equal(states.x, np.arange(runs) + 3.0)
    # the third call sums x = 2, 3 on one device and 4, 5 on the other
    np.testing.assert_array_equal(per_device, [2.0 + 3.0, 4.0 + 5.0])
