"""Systematic allocation of a batch's z over the proposal's strata (core/allocation.py): each
stratum's count floor or ceil of m q_s, each draw marginally z ~ q (by exact integration over
the one uniform and a random order), so the weighted mean stays E_p's; every sampler's q is
the one it samples; iid the default; continuous variables refused by name."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import offer
from offer.core.algorithm import algorithms, get_algorithm
from offer.core.allocation import draw_z, systematic
from offer.envvars import Bernoulli, Categorical, Normal, Product, importance_weight

DISCRETE = Product(kind=Categorical((0.7, 0.2, 0.1)), rare=Bernoulli(0.02))
GRID = 20_000  # midpoints of [0, 1) for the exact integral over u


def counts(index: jax.Array, n: int) -> np.ndarray:
    return np.bincount(np.asarray(index), minlength=n)


@settings(max_examples=40, deadline=None)
@given(
    q=st.lists(st.floats(0.001, 1.0), min_size=2, max_size=8),
    m=st.integers(1, 64),
    u=st.floats(0.0, 0.999),
)
def test_every_stratum_gets_floor_or_ceil_of_m_q(q, m, u):
    q = np.asarray(q) / np.sum(q)
    got = counts(systematic(jnp.float32(u), jnp.asarray(q, jnp.float32), m), len(q))
    assert got.sum() == m
    assert np.all(got >= np.floor(m * q - 1e-4)) and np.all(got <= np.ceil(m * q + 1e-4))


def test_a_draw_in_random_order_is_marginally_q_by_integration_over_u():
    """E_u[count_s] = m q_s: a draw at a uniformly random position (``systematic_indices``
    permutes the batch) is stratum s with probability q_s."""
    q = np.asarray([0.55, 0.3, 0.1, 0.05])
    m = 7
    u = (jnp.arange(GRID) + 0.5) / GRID
    index = np.asarray(jax.vmap(lambda x: systematic(x, jnp.asarray(q, jnp.float32), m))(u))
    share = np.asarray([np.mean(index == s) for s in range(len(q))])
    np.testing.assert_allclose(share, q, atol=2 / GRID)


def proposal(algo: str) -> tuple[offer.Config, jax.Array]:
    """A config and a proposal far from p for each sampler (defensive where it mixes)."""
    lam = {"offer": 0.2, "fixed-is": 0.2, "active-is": 0.1}.get(algo, 0.0)
    config = offer.Config(algo=algo, batch_size=50, defensive=lam)
    psi = jnp.asarray(get_algorithm(algo).psi_init(DISCRETE, config))
    if algo not in ("pg", "epopt"):  # their psi is p's own
        psi = psi + jnp.linspace(-1.0, 1.5, psi.shape[0])
    return config, psi


def closed_form_q(algo: str, config: offer.Config, psi: jax.Array) -> np.ndarray:
    """The proposal's probability of every stratum from its parameters: softmax of the kind's
    logits times the flag's sigmoid, mixed with p at lam (not through ``log_q``)."""
    values = np.asarray(DISCRETE.strata())
    kind = np.asarray(jax.nn.softmax(psi[:3]))[values[:, 0].astype(int)]
    rare = np.asarray(jax.nn.sigmoid(psi[3]))
    f = kind * np.where(values[:, 1] == 1, rare, 1 - rare)
    lam = config.defensive
    return lam * DISCRETE.stratum_p() + (1 - lam) * f if lam else f


@pytest.mark.parametrize("algo", ["offer", "pg", "oversample", "fixed-is", "epopt", "active-is"])
def test_every_sampler_allocates_over_the_proposal_it_samples(algo):
    assert algo in algorithms()
    config, psi = proposal(algo)
    q = closed_form_q(algo, config, psi)
    algorithm = get_algorithm(algo)
    m = 50
    z = draw_z(
        algorithm, DISCRETE, config.replace(allocation="systematic"), jax.random.key(3), psi, m
    )
    got = counts(jax.vmap(DISCRETE.stratum_index)(z), len(q))
    assert np.all(got >= np.floor(m * q - 1e-4)) and np.all(got <= np.ceil(m * q + 1e-4))
    iid = draw_z(algorithm, DISCRETE, config, jax.random.key(3), psi, 4000)  # the same q, i.i.d.
    share = counts(jax.vmap(DISCRETE.stratum_index)(iid), len(q)) / 4000
    assert np.all(np.abs(share - q) <= 4 * np.sqrt(q * (1 - q) / 4000) + 1e-3)


def test_the_weighted_mean_over_a_systematic_batch_is_unbiased_and_not_without_weights():
    """E_u[mean_j w_j g(z_j)] = E_p[g] exactly (integrated over u), for OFFER's defensive q."""
    config, psi = proposal("offer")
    values = jnp.asarray(DISCRETE.strata())
    g = values[:, 0] ** 2 + 30.0 * values[:, 1]
    log_q = jax.vmap(lambda z: get_algorithm("offer").log_q(DISCRETE, config, psi, z))(values)
    w = importance_weight(jax.vmap(DISCRETE.log_p)(values), log_q)
    m = 10
    u = (jnp.arange(GRID) + 0.5) / GRID
    index = jax.vmap(lambda x: systematic(x, jnp.exp(log_q), m))(u)
    weighted = float(jnp.mean(jnp.mean((w * g)[index], axis=1)))
    truth = float(DISCRETE.stratum_p() @ np.asarray(g))
    assert abs(weighted - truth) < 1e-3 * truth
    assert abs(float(jnp.mean(g[index])) - truth) > 0.5  # power: unweighted is E_q[g]


def test_iid_is_the_default_and_an_unknown_allocation_is_named():
    assert offer.Config().allocation == "iid"
    with pytest.raises(offer.ConfigError, match="unknown allocation 'stratified'.*systematic"):
        offer.Config().replace(allocation="stratified")


def test_continuous_variables_are_refused_by_name():
    from testkit.user_tasks import walk_task

    task = walk_task(envvars=Product(rare=Bernoulli(0.1), wind=Normal(0.0, 1.0)))
    config = offer.Config(episodes=1, eval_every=1, allocation="systematic")
    with pytest.raises(offer.ConfigError, match="'wind' are continuous.*allocation='iid'"):
        offer.train(task, config, runs=1)
