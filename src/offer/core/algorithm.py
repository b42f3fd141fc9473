"""The training algorithms over the shared loop of Alg. 3, and the table of them by name.

Every algorithm draws z from its proposal, rolls out the policy and takes the primary step of
Alg. 4 on the weighted gradient; what differs is said by an ``Algorithm``: where psi starts, how
z is drawn, the episodes' weights, and the proposal's own step. The algorithms themselves live
in ``offer.algos`` (one module each), which registers them in this module's ``Registry``.
"""

from __future__ import annotations

from typing import Any, Protocol

import jax
import optax

from offer.core.registry import Registry


class Algorithm(Protocol):
    """One training algorithm's proposal, weighting and proposal step (see the module doc)."""

    name: str
    defaults: dict[str, Any]  # fields the method needs set (EPOpt's batch size), under --set

    def psi_init(self, envvars: Any, config: Any) -> jax.Array:
        """The proposal's initial parameters psi (``envvars`` a Product, ``config`` a Config)."""
        ...

    def proposal_state(self, optimizer: optax.GradientTransformation, psi: jax.Array) -> Any:
        """The proposal step's own state at the start (Alg. 5's Adam state, say)."""
        ...

    def sample(self, envvars: Any, config: Any, key: jax.Array, psi: jax.Array) -> jax.Array:
        """One episode's environment variables z from the algorithm's proposal (Alg. 3 line 1)."""
        ...

    def log_q(self, envvars: Any, config: Any, psi: jax.Array, z: jax.Array) -> jax.Array:
        """log of the probability that ``sample`` draws z (systematic allocation's strata)."""
        ...

    def weights(self, envvars: Any, config: Any, psi: jax.Array, trajs: Any) -> jax.Array:
        """The weight of each of a batch of episodes in Alg. 4 (``trajs`` a ``Trajectory``
        with a leading axis m: its z, and its penalties for a method that selects by them)."""
        ...

    def proposal_step(
        self,
        envvars: Any,
        config: Any,
        optimizer: optax.GradientTransformation,
        opt_state: optax.OptState,
        psi: jax.Array,
        z: jax.Array,
        w: jax.Array,
        g_sqnorm: jax.Array,
    ) -> tuple[jax.Array, optax.OptState]:
        """The proposal after a batch: its episodes' z, weights and ||g_raw||^2 (Alg. 3 line 6)."""
        ...


ALGORITHMS: Registry[Algorithm] = Registry("offer.algos")
register = ALGORITHMS.register  # ``Config.algo`` selects an algorithm by its name
algorithms = ALGORITHMS.names
get_algorithm = ALGORITHMS.get


def with_algorithm(config: Any, name: str) -> Any:
    """``config`` for the algorithm ``name``: its ``defaults`` applied, then ``algo``."""
    return config.replace(**{**get_algorithm(name).defaults, "algo": name})
