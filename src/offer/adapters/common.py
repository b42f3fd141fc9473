"""What the adapters share: observed variables, default features and policies from spaces."""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from offer.core.config import ConfigError
from offer.envvars import Product
from offer.features import Linear, TileCoding, bounded, tile_coding_from_bounds
from offer.policies import LinearGaussian, LinearSoftmax

SIGMA_FRACTION = 0.25  # default Gaussian exploration: a quarter of the action range's half-width


def check_observed(envvars: Product, observe: tuple[str, ...]) -> int:
    """The number of joint values of the observed variables (all must be discrete)."""
    count = 1
    for name in observe:
        member = envvars.members.get(name)
        if member is None:
            raise ConfigError(f"observe names {name!r}, not one of {list(envvars.names)}")
        if member.continuous:
            raise ConfigError(f"observe takes discrete variables; {name!r} is continuous")
        count *= member.n_strata
    return count


def observed_index(envvars: Product, observe: tuple[str, ...], z: jax.Array) -> jax.Array:
    """The joint value of the observed variables (mixed radix, the first fastest) as a float."""
    values = envvars.unflatten(z)
    index, stride = jnp.zeros((), jnp.int32), 1
    for name in observe:
        index = index + stride * values[name].astype(jnp.int32)
        stride *= envvars.members[name].n_strata
    return index.astype(jnp.float32)


def default_features(low: np.ndarray, high: np.ndarray, copies: int) -> TileCoding | Linear:
    """Tile coding over the observation bounds where all are finite (and not too many tiles),
    else dense normalised features; ``copies`` per joint value of the observed variables."""
    try:
        return tile_coding_from_bounds(low, high, copies=copies)
    except ValueError:  # an unbounded entry, or too many tiles
        return Linear.from_bounds(low, high, copies=copies)


def default_policy(dim: int, space: Any) -> LinearSoftmax | LinearGaussian:
    """Linear softmax for a discrete action space, linear Gaussian for a box."""
    if hasattr(space, "n"):
        return LinearSoftmax(dim, int(space.n))
    low, high = np.asarray(space.low, np.float64), np.asarray(space.high, np.float64)
    if len(space.shape) != 1:
        raise ConfigError(f"box action spaces must be 1-D, got shape {space.shape}")
    width = np.where(bounded(low) & bounded(high), (high - low) / 2, 1.0)
    return LinearGaussian(dim, int(space.shape[0]), sigma=float(SIGMA_FRACTION * width.mean()))


def strong(tree: Any) -> Any:
    """Leaves as arrays of their own dtype (no weak types, so loop carries keep their types)."""
    return jax.tree.map(lambda x: jnp.asarray(x, dtype=jnp.asarray(x).dtype), tree)
