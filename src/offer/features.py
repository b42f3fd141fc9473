"""Tile coding over a box of continuous inputs, as sparse binary features (the paper's theta).

Features are returned sparsely as ``(idx, val)``: the indices of the active features and their
values, one per tiling. Indices within one call are distinct, which the policies rely on. A
feature map whose indices are the same for every state says so with ``fixed_indices`` (the
dense ones below); a learner may then use them as a constant (PPO: XLA slices instead of
gathering, docs/performance.md). A map without the attribute is taken to vary.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from offer.errors import InputError


@dataclass(frozen=True)
class TileCoding:
    """``tilings`` offset grids of ``tiles`` per dimension over [low, high]; ``copies`` sets.

    With ``copies > 1`` the observation entry after the tiled dimensions selects which copy of
    the tile coding is active (the mountain car's unaliased task duplicates it per event).
    Tiling i is offset by i/tilings of a tile, times (1, 3, 5, ...) along the dimensions, so
    each grid has ``tiles + 1`` cells per dimension.
    """

    low: tuple[float, ...]
    high: tuple[float, ...]
    tiles: int = 6
    tilings: int = 4
    copies: int = 1

    @property
    def cells_per_tiling(self) -> int:
        """Number of cells of one offset grid."""
        return (self.tiles + 1) ** len(self.low)

    @property
    def dim(self) -> int:
        """Total number of features."""
        return self.copies * self.tilings * self.cells_per_tiling

    def __call__(self, obs: jax.Array) -> tuple[jax.Array, jax.Array]:
        """Indices (int32[tilings]) and values (float32[tilings]) of the active tiles."""
        n = len(self.low)
        low = jnp.asarray(self.low, jnp.float32)
        high = jnp.asarray(self.high, jnp.float32)
        scaled = (jnp.clip(obs[:n], low, high) - low) / (high - low) * self.tiles
        odd = jnp.asarray(2 * np.arange(n) + 1, jnp.float32)
        offsets = jnp.arange(self.tilings, dtype=jnp.float32)[:, None] * odd / self.tilings
        cells = jnp.floor(scaled + (offsets % 1.0)).astype(jnp.int32)
        cells = jnp.clip(cells, 0, self.tiles)
        strides = jnp.asarray((self.tiles + 1) ** np.arange(n)[::-1].copy(), jnp.int32)
        idx = jnp.sum(cells * strides, axis=1)
        idx = idx + jnp.arange(self.tilings, dtype=jnp.int32) * self.cells_per_tiling
        if self.copies > 1:
            copy = jnp.clip(obs[n].astype(jnp.int32), 0, self.copies - 1)
            idx = idx + copy * self.tilings * self.cells_per_tiling
        return idx, jnp.ones((self.tilings,), jnp.float32)


@dataclass(frozen=True)
class ModulatedTileCoding:
    """A tile coding shared by all inputs plus a copy whose values scale with one input.

    The copy's features have value ``m = clip((mod_high - obs[mod_index]) / (mod_high -
    mod_low), 0, 1)``: 0 when that input is at ``mod_high`` (a far wall), 1 at ``mod_low`` (a
    near one). Parameters of the shared part are used in every episode, so what is learned far
    from the wall carries over to near-wall episodes, and the copy learns the correction. With
    ``shared=False`` the first part's values scale with 1 - m instead: at a far wall (m = 0) and a
    near one (m = 1) the two parts are separate policies that share nothing.
    """

    tiling: TileCoding
    mod_index: int
    mod_low: float
    mod_high: float
    shared: bool = True

    @property
    def dim(self) -> int:
        """Total number of features."""
        return 2 * self.tiling.dim

    def __call__(self, obs: jax.Array) -> tuple[jax.Array, jax.Array]:
        """Indices and values of the shared tiles and of their modulated copy."""
        idx, val = self.tiling(obs)
        m = jnp.clip((self.mod_high - obs[self.mod_index]) / (self.mod_high - self.mod_low), 0, 1)
        first = val if self.shared else (1 - m) * val
        return jnp.concatenate([idx, idx + self.tiling.dim]), jnp.concatenate([first, m * val])


MAX_TILES = 1_000_000
UNBOUNDED = 1e30  # spaces often write "no bound" as +-float32 max rather than inf


def bounded(x: np.ndarray) -> np.ndarray:
    """Which bounds are real ones (finite and below ``UNBOUNDED`` in size)."""
    return np.isfinite(x) & (np.abs(x) < UNBOUNDED)


def tile_coding_from_bounds(
    low, high, tiles: int = 6, tilings: int = 4, copies: int = 1
) -> TileCoding:
    """A tile coding over the box [low, high]; every bound must be finite (pass your own)."""
    low, high = np.asarray(low, np.float64).reshape(-1), np.asarray(high, np.float64).reshape(-1)
    if low.shape != high.shape:
        raise InputError(f"bounds of different shapes: low {low.shape}, high {high.shape}")
    bad = np.flatnonzero(~(bounded(low) & bounded(high))).tolist()
    if bad:
        raise InputError(
            f"observation entries {bad} have infinite bounds; give finite bounds "
            "(features=TileCoding(low, high)) or use dense features (features=Linear(...))"
        )
    if np.any(high <= low):
        raise InputError(f"every high bound must exceed its low bound: low {low}, high {high}")
    coding = TileCoding(tuple(low.tolist()), tuple(high.tolist()), tiles, tilings, copies)
    if coding.dim > MAX_TILES:
        raise InputError(
            f"a tile coding of {low.size} inputs with {tiles} tiles has {coding.dim} features "
            f"(over {MAX_TILES}); use fewer tiles or dense features (Linear)"
        )
    return coding


@dataclass(frozen=True)
class Linear:
    """Dense features: the normalised observation (obs - center) / scale, and a bias of 1.

    ``copies`` works as for ``TileCoding``: the observation entry after the normalised ones
    selects which copy of the weights is active (an observed event gets weights of its own).
    """

    center: tuple[float, ...]
    scale: tuple[float, ...]
    copies: int = 1

    @classmethod
    def from_bounds(cls, low, high, copies: int = 1) -> Linear:
        """Centre and half-width from the bounds; entries without finite bounds are unscaled."""
        low, high = (
            np.asarray(low, np.float64).reshape(-1),
            np.asarray(high, np.float64).reshape(-1),
        )
        finite = bounded(low) & bounded(high) & (high > low)
        low, high = np.where(finite, low, -1.0), np.where(finite, high, 1.0)
        center, scale = (low + high) / 2, (high - low) / 2  # 0 and 1 where unbounded
        return cls(tuple(center.tolist()), tuple(scale.tolist()), copies)

    @property
    def dim(self) -> int:
        """(inputs + 1) per copy."""
        return self.copies * (len(self.center) + 1)

    @property
    def fixed_indices(self) -> np.ndarray | None:
        """0..n for one copy (every state's indices); None with copies (they move with it)."""
        return np.arange(self.dim, dtype=np.int32) if self.copies == 1 else None

    def __call__(self, obs: jax.Array) -> tuple[jax.Array, jax.Array]:
        """Indices 0..n (shifted to the active copy) and the values (normalised obs, 1)."""
        n = len(self.center)
        x = (obs[:n] - jnp.asarray(self.center, jnp.float32)) / jnp.asarray(self.scale, jnp.float32)
        idx = jnp.arange(n + 1, dtype=jnp.int32)
        if self.copies > 1:
            idx = idx + jnp.clip(obs[n].astype(jnp.int32), 0, self.copies - 1) * (n + 1)
        return idx, jnp.concatenate([x, jnp.ones((1,), jnp.float32)])


@dataclass(frozen=True)
class Raw:
    """The observation itself, unscaled: indices 0..n-1 and values obs[:n] (for networks)."""

    n: int

    @property
    def dim(self) -> int:
        """n inputs."""
        return self.n

    @property
    def fixed_indices(self) -> np.ndarray:
        """0..n-1, every state's indices."""
        return np.arange(self.n, dtype=np.int32)

    def __call__(self, obs: jax.Array) -> tuple[jax.Array, jax.Array]:
        """Indices 0..n-1 and the observation's first n entries as float32."""
        return jnp.arange(self.n, dtype=jnp.int32), obs[: self.n].astype(jnp.float32)
