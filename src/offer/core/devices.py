"""The per-device split of a batch of runs: independent runs stepped on several devices."""

from __future__ import annotations

from collections.abc import Callable
from typing import TypeVar

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P

S = TypeVar("S")


def parallel_over_runs(
    fn: Callable[[S], tuple[S, object]], states: S, devices: int | None
) -> tuple[Callable[[S], tuple[S, object]], S]:
    """jit ``fn`` (over a batch of runs) split across devices along the runs axis.

    Runs are independent, so each device steps its share with no communication. ``devices``
    defaults to the largest number of local devices that divides the runs; on a CPU, ``offer``'s
    command line exposes one device per core (see ``cli.use_all_cores``).
    """
    runs = states.key.shape[0]
    available = jax.local_devices()
    limit = len(available) if devices is None else min(devices, len(available))
    n = max(d for d in range(1, limit + 1) if runs % d == 0)
    if n == 1:
        return jax.jit(fn, donate_argnums=0), states
    mesh = Mesh(np.array(available[:n]), ("runs",))
    sharded = jax.shard_map(fn, mesh=mesh, in_specs=P("runs"), out_specs=P("runs"), check_vma=False)
    # out_shardings too: XLA would replicate a zero-size leaf, which a compiled call then refuses
    runs_axis = NamedSharding(mesh, P("runs"))
    return jax.jit(sharded, donate_argnums=0, out_shardings=runs_axis), jax.device_put(
        states, runs_axis
    )
