"""Environment-variable families and their product: log f, gradients, weights, strata."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from offer.envvars import Bernoulli, Normal, Product, importance_weight

EV = Product(a=Bernoulli(0.01), b=Bernoulli(0.3), c=Bernoulli(0.9))


def _psi(q):
    return jnp.asarray(np.log(q) - np.log1p(-np.asarray(q)), jnp.float32)


def test_grad_log_f_equals_autodiff():
    rng = np.random.default_rng(0)
    for _ in range(10):
        psi = jnp.asarray(rng.normal(size=3) * 2, jnp.float32)
        z = jnp.asarray(rng.integers(2, size=3), jnp.float32)
        np.testing.assert_allclose(EV.grad_log_f(psi, z), jax.grad(EV.log_f)(psi, z), atol=1e-6)


def test_log_probs_and_importance_weight():
    z = jnp.array([1.0, 0.0, 1.0])
    q = np.array([0.5, 0.2, 0.6])
    psi = _psi(q)
    np.testing.assert_allclose(np.exp(EV.log_p(z)), 0.01 * 0.7 * 0.9, rtol=1e-5)
    np.testing.assert_allclose(np.exp(EV.log_f(psi, z)), 0.5 * 0.8 * 0.6, rtol=1e-5)
    w = importance_weight(EV.log_p(z), EV.log_f(psi, z))
    np.testing.assert_allclose(w, (0.01 * 0.7 * 0.9) / (0.5 * 0.8 * 0.6), rtol=1e-5)
    np.testing.assert_allclose(EV.report(EV.psi_true()), [0.01, 0.3, 0.9], rtol=1e-5)


def test_strata_enumerate_every_z_with_p_summing_to_one():
    strata = EV.strata()
    assert strata.shape == (8, 3)
    assert len({tuple(r) for r in strata}) == 8
    for s, z in enumerate(strata):
        assert int(EV.stratum_index(jnp.asarray(z))) == s
    np.testing.assert_allclose(EV.stratum_p().sum(), 1.0, rtol=1e-12)
    np.testing.assert_allclose(EV.stratum_p()[0b101], 0.01 * 0.7 * 0.9)
    assert EV.stratum_names()[0b101] == "a+c" and EV.stratum_names()[0] == "none"


def test_sample_frequencies(key):
    psi = _psi(np.array([0.2, 0.5, 0.95]))
    z = jax.vmap(EV.sample_f, (0, None))(jax.random.split(key, 20000), psi)
    q = np.array([0.2, 0.5, 0.95])
    se = np.sqrt(q * (1 - q) / 20000)
    assert np.all(np.abs(np.asarray(z).mean(0) - q) < 4 * se)


def test_project_confines_probabilities():
    q = EV.report(EV.project(jnp.array([-50.0, 0.3, 50.0]), 0.01))
    np.testing.assert_allclose(q, [0.01, float(jax.nn.sigmoid(0.3)), 0.99], rtol=1e-4)


def test_bad_probabilities_are_refused():
    with pytest.raises(ValueError, match="outside \\[0, 1\\]"):
        Bernoulli(1.5)
    with pytest.raises(ValueError, match="outside \\[0, 1\\]"):
        EV.with_p(b=-0.1)
    with pytest.raises(ValueError, match="unknown environment variable"):
        EV.with_p(wind=0.1)


def test_normal_proposal_log_f_gradient_strata_and_projection():
    ev = Product(wall=Normal(3.0, 0.6))
    rng = np.random.default_rng(0)
    for _ in range(5):
        psi = jnp.asarray([rng.normal(2.5, 0.5), np.log(rng.uniform(0.6, 2.0))], jnp.float32)
        z = jnp.asarray([rng.normal(2.5, 1.0)], jnp.float32)
        np.testing.assert_allclose(ev.grad_log_f(psi, z), jax.grad(ev.log_f)(psi, z), rtol=1e-4)
    np.testing.assert_allclose(
        ev.log_f(ev.psi_true(), jnp.array([2.0])), ev.log_p(jnp.array([2.0]))
    )
    from math import erf, sqrt

    np.testing.assert_allclose(
        np.exp(ev.log_p(jnp.array([2.0]))),
        np.exp(-0.5 * (1 / 0.6) ** 2) / (0.6 * sqrt(2 * np.pi)),
        rtol=1e-5,
    )
    p_z = ev.stratum_p()
    np.testing.assert_allclose(p_z.sum(), 1.0, rtol=1e-12)
    # the cells below 1.5 carry P(wall < 1.5) = Phi(-2.5)
    mids = ev.strata()[:, 0]
    width = mids[1] - mids[0]
    below = mids + width / 2 <= 1.5 + 1e-6
    np.testing.assert_allclose(p_z[below].sum(), 0.5 * (1 + erf(-2.5 / sqrt(2))), rtol=1e-4)
    for s, m in enumerate(mids):
        assert int(ev.stratum_index(jnp.asarray([m]))) == s
    q = ev.report(ev.project(jnp.array([100.0, -5.0]), 0.0))
    np.testing.assert_allclose(q, [3.0 + 6 * 0.6, 0.6], rtol=1e-5)
    z = jax.vmap(ev.sample_f, (0, None))(
        jax.random.split(jax.random.PRNGKey(0), 20000), jnp.asarray([2.0, np.log(1.2)])
    )
    assert abs(float(z.mean()) - 2.0) < 4 * 1.2 / np.sqrt(20000)


def test_normal_stratified_sampling_is_unbiased():
    """Draws from p within each cell, combined with the cells' probabilities, give E_p[h(z)]."""
    from math import erf, sqrt

    ev = Product(wall=Normal(3.0, 0.6))
    k = 2000
    strata = jnp.repeat(jnp.arange(ev.n_strata), k)
    keys = jax.random.split(jax.random.PRNGKey(3), strata.size)
    z = np.asarray(jax.vmap(ev.stratum_sample)(keys, strata))[:, 0].reshape(ev.n_strata, k)
    edges = np.concatenate([[-np.inf], ev.members["wall"].edges()[1:-1], [np.inf]])
    assert np.all((z >= edges[:-1, None] - 1e-5) & (z <= edges[1:, None] + 1e-5))
    p = ev.stratum_p()
    for h, exact in (
        (lambda x: x**2, 3.0**2 + 0.6**2),
        (lambda x: (x < 1.5).astype(float), 0.5 * (1 + erf(-2.5 / sqrt(2)))),
        (lambda x: np.exp(-x), np.exp(-3.0 + 0.6**2 / 2)),
    ):
        values = h(z.astype(np.float64))
        estimate = (p * values.mean(axis=1)).sum()
        se = np.sqrt((p**2 * values.var(axis=1, ddof=1) / k).sum())
        # (1.5 is a cell edge, so the indicator is constant per cell, se = 0, and only rounding
        # is left: hence the 1e-6 relative allowance)
        assert abs(estimate - exact) < 4 * se + 1e-6 * abs(exact), (estimate, exact, se)
