"""A Normal's equal-probability evaluation cells (``spacing="quantile"``) against the default
equal-width ones.

Quantile cell c of K holds the p-quantiles [c/K, (c+1)/K]: each has probability 1/K, the draws
of ``stratum_sample`` lie in their cell and follow p restricted to it (the truncated Normal).
On tasks with a known answer, at the same episodes per cell, the stratified evaluation's
standard error is the design's exact one (numerical integration) and is smaller with quantile
cells where the penalty varies over the body of p, smaller with equal-width cells (24 over
mean +- 6 std, the tails folded into the end cells) where it lives in a tail. Every
statistical check has a fixed seed and a tolerance of 4 standard errors.
"""

from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.integrate
import scipy.stats

import offer
from offer.core.evaluate import combine_strata, combined_se, evaluate_strata
from offer.envvars import Bernoulli, Normal, Product
from offer.features import Linear
from offer.policies import LinearSoftmax

WALL = Normal(3.0, 0.6, spacing="quantile")  # robot-arm-continuous's wall, in quantile cells


def _draws(family, k: int, seed: int) -> np.ndarray:
    """k draws of ``stratum_sample`` in every stratum, shape (n_strata, k, size)."""
    s = jnp.repeat(jnp.arange(family.n_strata), k)
    keys = jax.random.split(jax.random.PRNGKey(seed), s.size)
    z = jax.jit(jax.vmap(family.stratum_sample))(keys, s)
    return np.asarray(z).reshape(family.n_strata, k, -1)


def _quantile_edges(cells: int) -> np.ndarray:
    """The cells' edges in standard units, computed here by scipy (-inf and +inf at the ends)."""
    return scipy.stats.norm.ppf(np.arange(cells + 1) / cells)


@pytest.mark.parametrize(
    "family",
    [
        WALL,
        Normal(-1.0, 2.0, cells=5, spacing="quantile"),
        Normal(0.5, 0.1, shape=(2,), cells=4, spacing="quantile"),
        Normal(0.0, 1.0, spacing="quantile"),
    ],
    ids=lambda f: f"K{f.cells}x{f.size}",
)
def test_each_cell_has_probability_one_over_k(family):
    p = family.stratum_p()
    assert p.shape == (family.n_strata,) == (family.cells**family.size,)
    np.testing.assert_allclose(p.sum(), 1.0, rtol=1e-12)
    np.testing.assert_allclose(p, family.cells ** (-family.size), rtol=1e-12)
    # the product sees the same cells (a Normal of 24 cells is 24 strata, <= MAX_STRATA)
    ev = Product(x=family)
    np.testing.assert_allclose(ev.stratum_p(), p, rtol=1e-12)


@pytest.mark.parametrize(
    "family",
    [
        WALL,
        Normal(-1.0, 2.0, cells=5, spacing="quantile"),
        Normal(0.0, 1.0, cells=2, spacing="quantile"),
    ],
    ids=lambda f: f"K{f.cells}",
)
def test_draws_lie_in_their_cell_and_follow_the_truncated_normal(family):
    k = 4000
    z = _draws(family, k, seed=family.cells)[:, :, 0].astype(np.float64)
    assert np.all(np.isfinite(z))
    # every draw, the unbounded end cells' included, is in its own cell by stratum_index ...
    index = jax.jit(jax.vmap(family.stratum_index))(jnp.asarray(z.reshape(-1, 1), jnp.float32))
    np.testing.assert_array_equal(
        np.asarray(index).reshape(z.shape),
        np.broadcast_to(np.arange(family.cells)[:, None], z.shape),
    )
    # ... and between the quantile edges computed here
    edges = _quantile_edges(family.cells)
    x = (z - family.mean) / family.std
    assert np.all(x >= edges[:-1, None] - 1e-5) and np.all(x <= edges[1:, None] + 1e-5)
    for c in range(family.cells):
        truncated = scipy.stats.truncnorm(edges[c], edges[c + 1])
        ks = scipy.stats.kstest(x[c], truncated.cdf)
        assert ks.pvalue > 1e-4, (c, ks)
        se = truncated.std() / np.sqrt(k)
        assert abs(x[c].mean() - truncated.mean()) < 4 * se, (c, x[c].mean(), truncated.mean())
    # the end cells reach into the tails: of k draws in a cell of mass 1/K, the extreme ones lie
    # beyond the quantile 10/(K k) but for a chance of e^-10
    tail = scipy.stats.norm.ppf(10 / (family.cells * k))
    assert x.min() < tail and x.max() > -tail, (x.min(), x.max(), tail)


def test_cell_values_are_the_conditional_medians():
    values = WALL.stratum_values()[:, 0]
    medians = scipy.stats.norm.ppf((np.arange(24) + 0.5) / 24, 3.0, 0.6)
    np.testing.assert_allclose(values, medians, rtol=1e-6)
    index = jax.vmap(WALL.stratum_index)(jnp.asarray(values[:, None]))
    np.testing.assert_array_equal(index, np.arange(24))
    labels = WALL.stratum_labels("wall")
    assert labels[0] == "wall@1.78" and labels[-1] == "wall@4.22" and len(set(labels)) == 24
    # narrow cells get as many decimals as it takes to tell them apart
    narrow = Normal(0.0, 0.01, spacing="quantile").stratum_labels("w")
    assert len(set(narrow)) == 24


def test_stratum_index_is_floor_k_phi():
    rng = np.random.default_rng(0)
    z = rng.normal(3.0, 1.5, size=5000).astype(np.float32)
    index = np.asarray(jax.vmap(WALL.stratum_index)(jnp.asarray(z[:, None])))
    expected = np.clip(np.floor(24 * scipy.stats.norm.cdf(z.astype(np.float64), 3.0, 0.6)), 0, 23)
    # (the float32 z can sit on an edge to within rounding: allow a rounding's worth there)
    phi = 24 * scipy.stats.norm.cdf(z.astype(np.float64), 3.0, 0.6)
    off_edge = np.abs(phi - np.round(phi)) > 1e-5
    np.testing.assert_array_equal(index[off_edge], expected[off_edge])
    assert np.all(np.abs(index - expected) <= 1)


def test_one_cell_draws_from_p():
    """``cells=1`` (the helicopter's wind): one stratum, z ~ p."""
    wind = Normal(0.0, 0.2, shape=(2,), cells=1)
    assert wind.n_strata == 1
    np.testing.assert_array_equal(wind.stratum_p(), [1.0])
    np.testing.assert_array_equal(wind.stratum_values(), [[0.0, 0.0]])
    z = _draws(wind, 20000, seed=5)[0].astype(np.float64)
    assert np.all(np.isfinite(z))
    for i in range(2):
        assert scipy.stats.kstest(z[:, i], scipy.stats.norm(0.0, 0.2).cdf).pvalue > 1e-4
    index = jax.vmap(wind.stratum_index)(jnp.asarray(z[:50], jnp.float32))
    np.testing.assert_array_equal(index, 0)


# --- the evaluation's standard error on tasks with a known answer ---------------------------


class S(NamedTuple):
    z: jax.Array  # (x, rare)
    done: jax.Array


def body(x):
    """A penalty that varies over the whole of p: (x - 1)^2, E = 2 for x ~ N(0, 1)."""
    return (x - 1.0) ** 2


def tail(x):
    """A penalty that lives in a tail: 100 when x < -2.5 (p = 0.6%), like the arm's wall."""
    return 100.0 * (x < -2.5)


@dataclass(frozen=True)
class OneStep:
    """Ends after one step with penalty h(x) + 10 [rare]; the action changes nothing."""

    h: object = body
    max_steps: int = 1

    def reset(self, key, z):
        x, rare = jnp.reshape(z["x"], ()), jnp.reshape(z["rare"], ())
        return S(jnp.stack([x, rare]).astype(jnp.float32), jnp.array(False))

    def step(self, key, state, action):
        x, rare = state.z[0], state.z[1]
        return S(state.z, jnp.array(True)), self.h(x) + 10.0 * rare, jnp.array(True)

    def observation(self, state):
        return state.z[:1]


RARE = 0.01
EXACT = {body: 2.0 + 10.0 * RARE, tail: 100.0 * scipy.stats.norm.cdf(-2.5) + 10.0 * RARE}
EPISODES = 16  # per stratum
RUNS = 64


def _one_step_task(h, spacing: str) -> offer.Task:
    features = Linear((0.0,), (3.0,))
    return offer.Task(
        name="one-step",
        env=OneStep(h),
        envvars=Product(x=Normal(0.0, 1.0, spacing=spacing), rare=Bernoulli(RARE)),
        features=features,
        policy=LinearSoftmax(features.dim, 2),
    )


def _design_se(h, edges: np.ndarray, episodes: int) -> float:
    """The stratified estimate's exact s.e. with cells ``edges`` of x ~ N(0, 1) (x's part of the
    penalty; the flag's part is exact in every stratum) and ``episodes`` per stratum:
    sqrt(sum_s p_s^2 var_s / episodes), var_s by numerical integration."""

    def moment(g, a, b):
        edge = [-2.5] if np.isfinite(a) and np.isfinite(b) and a < -2.5 < b else None
        density = lambda x: g(x) * scipy.stats.norm.pdf(x)  # noqa: E731
        return scipy.integrate.quad(density, a, b, limit=200, points=edge)[0]

    total = 0.0
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        p = scipy.stats.norm.cdf(b) - scipy.stats.norm.cdf(a)
        m1 = moment(lambda x: float(h(x)), a, b) / p
        m2 = moment(lambda x: float(h(x)) ** 2, a, b) / p
        total += p**2 * max(m2 - m1**2, 0.0)
    flag = (1 - RARE) ** 2 + RARE**2  # each cell is two strata, p_s = p_cell p_flag
    return float(np.sqrt(total * flag / episodes))


def _width_edges(cells: int = 24) -> np.ndarray:
    """The default design in standard units: equal width over +-6 std, the tails folded in."""
    edges = np.linspace(-6.0, 6.0, cells + 1)
    edges[0], edges[-1] = -np.inf, np.inf
    return edges


def _evaluated_se(h, spacing: str) -> float:
    """The evaluation's own s.e. pooled over runs (checking its estimate is unbiased)."""
    task = _one_step_task(h, spacing)
    assert task.envvars.n_strata == 48 and task.envvars.stratified
    keys = jax.random.split(jax.random.PRNGKey(11), RUNS)
    theta = jax.vmap(task.policy.init)(keys)
    est = jax.jit(lambda k, th: evaluate_strata(k, task, th, EPISODES))(keys, theta)
    combined = np.asarray(combine_strata(task, est.mean), np.float64)
    se = np.asarray(combined_se(task, est.var, EPISODES), np.float64)
    assert combined.shape == se.shape == (RUNS,)
    pooled = np.sqrt(np.mean(se**2) / RUNS)
    assert abs(combined.mean() - EXACT[h]) < 4 * pooled + 1e-6, (combined.mean(), pooled)
    return float(np.sqrt(np.mean(se**2)))


@pytest.mark.slow
@pytest.mark.parametrize(("h", "better"), [(body, "quantile"), (tail, "width")])
def test_each_spacing_evaluates_with_the_smaller_standard_error_where_it_should(h, better):
    exact = {
        "width": _design_se(h, _width_edges(), EPISODES),
        "quantile": _design_se(h, _quantile_edges(24), EPISODES),
    }
    worse = "width" if better == "quantile" else "quantile"
    assert exact[better] < exact[worse], exact
    measured = {spacing: _evaluated_se(h, spacing) for spacing in exact}
    assert measured[better] < measured[worse], measured
    # the evaluation reports its design's s.e. (an estimate from 16 episodes per cell)
    for spacing in ("quantile",) if h is tail else ("quantile", "width"):
        assert abs(measured[spacing] - exact[spacing]) < 0.15 * exact[spacing], (measured, exact)


def test_the_default_spacing_keeps_the_equal_width_cells():
    wall = Normal(3.0, 0.6)
    assert wall.spacing == "width" and "spacing" not in wall.describe()
    np.testing.assert_allclose(wall.edges()[[0, -1]], [3.0 - 3.6, 3.0 + 3.6])
    assert Normal(0.0, 1.0, spacing="quantile").describe()["spacing"] == "quantile"
    with pytest.raises(offer.errors.InputError, match="spacing must be one of"):
        Normal(0.0, 1.0, spacing="log")
