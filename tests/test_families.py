"""The environment-variable families one by one and mixed in a Product: densities against scipy,
gradients against autodiff and finite differences, sampling, projection, strata, unbiasedness of
importance weighting and the secondary optimisation's closed-form optimum.

Every statistical check has a fixed seed and a tolerance of 4 standard errors, the standard error
computed from the known distribution where it is known and from the sample otherwise.
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest
import scipy.special
import scipy.stats

from offer.core.secondary import secondary_optimisation, trace_cov_grad
from offer.envvars import (
    MAX_STRATA,
    Bernoulli,
    Beta,
    Categorical,
    Normal,
    Product,
    importance_weight,
)

CAT = Categorical((0.7, 0.2, 0.1))
NORMAL = Normal(0.5, 2.0, shape=(3,))
BETA = Beta(2.0, 20.0, low=-1.0, high=3.0)
MIXED = Product(
    gust=Bernoulli(0.01),
    payload=Categorical((0.7, 0.2, 0.1)),
    wind=Normal(0.0, 1.0),
    strength=Beta(1.0, 5.0),
)
FLAG = Bernoulli(0.01)
FAMILIES = {"bernoulli": FLAG, "categorical": CAT, "normal": NORMAL, "beta": BETA, "mixed": MIXED}
N_SAMPLES = 20000


# --- reference densities in float64, from the documented parametrisations --------------------


def _ref_bernoulli(logit_q, z):
    q = scipy.special.expit(logit_q)
    return math.log(q) if z > 0.5 else math.log1p(-q)


def _ref_categorical(logits, z):
    return float(scipy.special.log_softmax(logits)[int(round(z))])


def _ref_normal(psi, z):
    n = len(z)
    return float(scipy.stats.norm.logpdf(z, psi[:n], np.exp(psi[n:])).sum())


def _ref_beta(family, psi, z):
    """The density of x = (z - low)/(high - low), as the module documents (the width cancels)."""
    x = (z - family.low) / (family.high - family.low)
    return float(scipy.stats.beta.logpdf(x, math.exp(psi[0]), math.exp(psi[1])))


def _ref_log_density(name, psi, z):
    """log f_psi(z) (or log p(z) with the true parameters) computed independently with scipy."""
    psi, z = np.asarray(psi, np.float64), np.asarray(z, np.float64)
    if name == "bernoulli":
        return _ref_bernoulli(psi[0], z[0])
    if name == "categorical":
        return _ref_categorical(psi, z[0])
    if name == "normal":
        return _ref_normal(psi, z)
    if name == "beta":
        return _ref_beta(BETA, psi, z[0])
    strength = MIXED.members["strength"]
    return (
        _ref_bernoulli(psi[0], z[0])
        + _ref_categorical(psi[1:4], z[1])
        + _ref_normal(psi[4:6], z[2:3])
        + _ref_beta(strength, psi[6:8], z[3])
    )


# the true distributions' parameters, written out by hand (not taken from psi_true())
TRUE_PSI = {
    "bernoulli": np.array([scipy.special.logit(0.01)]),
    "categorical": np.log([0.7, 0.2, 0.1]),
    "normal": np.array([0.5] * 3 + [math.log(2.0)] * 3),
    "beta": np.log([2.0, 20.0]),
    "mixed": np.array(
        [scipy.special.logit(0.01), *np.log([0.7, 0.2, 0.1]), 0.0, 0.0, 0.0, math.log(5.0)]
    ),
}


def _random_z(name, rng):
    if name == "bernoulli":
        return np.array([rng.integers(2)], np.float32)
    if name == "categorical":
        return np.array([rng.integers(3)], np.float32)
    if name == "normal":
        return rng.normal(0.5, 4.0, size=3).astype(np.float32)
    if name == "beta":
        return np.array([-1.0 + 4.0 * rng.uniform(0.01, 0.99)], np.float32)
    return np.array(
        [rng.integers(2), rng.integers(3), rng.normal(0.0, 2.0), rng.uniform(0.01, 0.99)],
        np.float32,
    )


def _random_psi(family, rng, q_min=0.01):
    psi = np.asarray(family.psi_true()) + rng.normal(scale=1.5, size=family.psi_size)
    return family.project(jnp.asarray(psi, jnp.float32), q_min)


# --- 1. each family: densities, gradients, sampling, projection -------------------------------


@pytest.mark.parametrize("name", list(FAMILIES))
def test_log_densities_match_scipy(name):
    family = FAMILIES[name]
    rng = np.random.default_rng(1)
    for _ in range(8):
        z = _random_z(name, rng)
        psi = _random_psi(family, rng)
        exact_p = _ref_log_density(name, TRUE_PSI[name], z)
        np.testing.assert_allclose(family.log_p(jnp.asarray(z)), exact_p, rtol=1e-5, atol=1e-4)
        # the PG baseline's proposal is p itself
        np.testing.assert_allclose(
            np.exp(family.log_f(family.psi_true(), jnp.asarray(z))), np.exp(exact_p), rtol=1e-4
        )
        np.testing.assert_allclose(
            family.log_f(psi, jnp.asarray(z)),
            _ref_log_density(name, psi, z),
            rtol=1e-5,
            atol=1e-4,
        )


@pytest.mark.parametrize("name", list(FAMILIES))
def test_grad_log_f_matches_autodiff_and_finite_differences(name):
    family = FAMILIES[name]
    rng = np.random.default_rng(2)
    h = 1e-5
    for _ in range(8):
        z = _random_z(name, rng)
        psi = _random_psi(family, rng)
        grad = np.asarray(family.grad_log_f(psi, jnp.asarray(z)))
        assert grad.shape == (family.psi_size,)
        auto = jax.grad(family.log_f)(psi, jnp.asarray(z))
        np.testing.assert_allclose(grad, auto, rtol=1e-4, atol=1e-5)
        psi64 = np.asarray(psi, np.float64)
        fd = np.array(
            [
                (
                    _ref_log_density(name, psi64 + h * e, z)
                    - _ref_log_density(name, psi64 - h * e, z)
                )
                / (2 * h)
                for e in np.eye(family.psi_size)
            ]
        )
        np.testing.assert_allclose(grad, fd, rtol=1e-4, atol=1e-4)


def _within(estimate, exact, se, what):
    assert abs(estimate - exact) < 4 * se, (what, estimate, exact, se)


def _check_bernoulli(z, q, what):
    _within(z.mean(), q, math.sqrt(q * (1 - q) / len(z)), what)


def _check_categorical(z, probs, what):
    assert set(np.unique(z)) <= set(range(len(probs))), what
    for k, q in enumerate(probs):
        _check_bernoulli(z == k, q, f"{what}={k}")


def _check_continuous(z, dist, what):
    """Mean, variance and the frequencies of the quintiles of ``dist`` (a frozen scipy law)."""
    n = len(z)
    mean, var, _, kurt = (float(v) for v in dist.stats("mvsk"))
    _within(z.mean(), mean, math.sqrt(var / n), f"{what} mean")
    mu4 = (kurt + 3.0) * var**2
    _within(z.var(), var, math.sqrt((mu4 - var**2) / n), f"{what} var")
    cuts = dist.ppf([0.2, 0.4, 0.6, 0.8])
    counts = np.bincount(np.searchsorted(cuts, z), minlength=5) / n
    for i, c in enumerate(counts):
        _within(c, 0.2, math.sqrt(0.16 / n), f"{what} quintile {i}")


def _draw(family, psi, seed):
    keys = jax.random.split(jax.random.PRNGKey(seed), N_SAMPLES)
    z = jax.jit(jax.vmap(family.sample_f, (0, None)))(keys, psi)
    assert z.shape == (N_SAMPLES, family.size)
    return np.asarray(z, np.float64)


def test_sample_f_categorical():
    q = np.array([0.5, 0.3, 0.2])
    psi = CAT.project(jnp.asarray(np.log(q) + 0.7, jnp.float32), 0.01)
    _check_categorical(_draw(CAT, psi, 10)[:, 0], q, "categorical")


def test_sample_f_normal():
    mu, sigma = np.array([0.0, 1.5, -2.0]), np.array([2.0, 3.0, 6.0])
    psi = NORMAL.project(jnp.asarray(np.concatenate([mu, np.log(sigma)]), jnp.float32), 0.01)
    z = _draw(NORMAL, psi, 11)
    for i in range(3):
        _check_continuous(z[:, i], scipy.stats.norm(mu[i], sigma[i]), f"normal[{i}]")
    r = np.corrcoef(z.T)[np.triu_indices(3, 1)]
    assert np.all(np.abs(r) < 4 / math.sqrt(N_SAMPLES)), r  # independent entries


def test_sample_f_beta():
    psi = BETA.project(jnp.log(jnp.asarray([1.2, 5.0])), 0.01)
    z = _draw(BETA, psi, 12)[:, 0]
    assert np.all((z >= -1.0) & (z <= 3.0))
    _check_continuous(z, scipy.stats.beta(1.2, 5.0, loc=-1.0, scale=4.0), "beta")


def test_sample_f_mixed_product():
    q_gust, q_payload, wind, strength = 0.3, np.array([0.2, 0.3, 0.5]), (1.0, 1.5), (0.7, 2.0)
    psi = jnp.asarray(
        [
            scipy.special.logit(q_gust),
            *np.log(q_payload),
            wind[0],
            math.log(wind[1]),
            *np.log(strength),
        ],
        jnp.float32,
    )
    psi = MIXED.project(psi, 0.01)
    np.testing.assert_allclose(
        MIXED.report(psi),
        [q_gust, *q_payload, *wind, 0.7 / 2.7, math.sqrt(0.7 * 2 / (2.7**2 * 3.7))],
        rtol=1e-5,
    )
    z = _draw(MIXED, psi, 13)
    _check_bernoulli(z[:, 0], q_gust, "gust")
    _check_categorical(z[:, 1], q_payload, "payload")
    _check_continuous(z[:, 2], scipy.stats.norm(*wind), "wind")
    _check_continuous(z[:, 3], scipy.stats.beta(*strength), "strength")
    # the members are drawn independently (separate keys)
    r = np.corrcoef(z.T)[np.triu_indices(4, 1)]
    assert np.all(np.abs(r) < 4 / math.sqrt(N_SAMPLES)), r


@pytest.mark.parametrize("q_min", [0.01, 1e-3])
def test_project_categorical_bounds_the_weights(q_min):
    rng = np.random.default_rng(3)
    k = 3
    for _ in range(50):
        psi = jnp.asarray(rng.normal(scale=20.0, size=k), jnp.float32)
        f = np.asarray(CAT.report(CAT.project(psi, q_min)), np.float64)
        np.testing.assert_allclose(f.sum(), 1.0, rtol=1e-5)
        assert np.all(f >= q_min / (1 + k * q_min) * (1 - 1e-5)), f
        assert np.max(np.array(CAT.probs) / f) <= (1 + k * q_min) / q_min * (1 + 1e-5)
    # a proposal already inside the bounds is left as it is
    inside = jnp.asarray(np.log([0.5, 0.3, 0.2]) + 3.0, jnp.float32)
    np.testing.assert_allclose(CAT.report(CAT.project(inside, q_min)), [0.5, 0.3, 0.2], rtol=1e-5)


def test_project_normal_keeps_std_and_mean_in_range():
    rng = np.random.default_rng(4)
    for _ in range(50):
        psi = jnp.asarray(
            np.concatenate([rng.normal(0.5, 30.0, 3), rng.normal(math.log(2.0), 3.0, 3)]),
            jnp.float32,
        )
        mu, sigma = np.split(np.asarray(NORMAL.report(NORMAL.project(psi, 0.01))), 2)
        assert np.all((mu >= 0.5 - 12.0 - 1e-5) & (mu <= 0.5 + 12.0 + 1e-5)), mu
        assert np.all((sigma >= 2.0 * (1 - 1e-5)) & (sigma <= 8.0 * (1 + 1e-5))), sigma
    inside = jnp.asarray([0.0, 1.5, -2.0, *np.log([2.5, 3.0, 7.0])], jnp.float32)
    np.testing.assert_allclose(NORMAL.project(inside, 0.01), inside, rtol=1e-6)


def test_project_beta_bounds_the_weights():
    rng = np.random.default_rng(5)
    x = np.linspace(1e-4, 1 - 1e-4, 2001)
    z = jnp.asarray(-1.0 + 4.0 * x, jnp.float32)[:, None]
    log_p = jax.vmap(BETA.log_p)(z)
    for _ in range(20):
        psi = jnp.asarray(rng.normal(0.0, 3.0, 2), jnp.float32)
        a, b = np.exp(np.asarray(BETA.project(psi, 0.01), np.float64))
        assert 0.5 * (1 - 1e-5) <= a <= 2.0 * (1 + 1e-5), a
        assert 0.5 * (1 - 1e-5) <= b <= 20.0 * (1 + 1e-5), b
        # with a' <= a and b' <= b, w <= B(a', b') / B(a, b)
        w = importance_weight(log_p, jax.vmap(BETA.log_f, (None, 0))(BETA.project(psi, 0.01), z))
        bound = math.exp(scipy.special.betaln(a, b) - scipy.special.betaln(2.0, 20.0))
        assert float(jnp.max(w)) <= bound * (1 + 1e-3), (float(jnp.max(w)), bound)
    inside = jnp.log(jnp.asarray([0.8, 7.0]))
    np.testing.assert_allclose(BETA.project(inside, 0.01), inside, rtol=1e-6)


def test_project_product_projects_each_member():
    rng = np.random.default_rng(6)
    psi = jnp.asarray(rng.normal(scale=10.0, size=MIXED.psi_size), jnp.float32)
    projected = np.asarray(MIXED.project(psi, 0.01))
    parts = [
        MIXED.members["gust"].project(psi[0:1], 0.01),
        MIXED.members["payload"].project(psi[1:4], 0.01),
        MIXED.members["wind"].project(psi[4:6], 0.01),
        MIXED.members["strength"].project(psi[6:8], 0.01),
    ]
    np.testing.assert_allclose(projected, np.concatenate(parts), rtol=1e-6)
    q = MIXED.report(MIXED.project(jnp.asarray([50.0, 30.0, 0, 0, 0, 0, 5, 5]), 0.01))
    np.testing.assert_allclose(q[0], 0.99, rtol=1e-5)  # the flag is kept in [q_min, 1 - q_min]


# --- 2. strata ----------------------------------------------------------------------------------

DISCRETE = Product(payload=Categorical((0.7, 0.2, 0.1)), gust=Bernoulli(0.01))
# MIXED has 2 * 3 * 24 * 24 = 3456 strata (> MAX_STRATA): a stratified version with fewer cells
MIXED_SMALL = Product(
    gust=Bernoulli(0.01),
    payload=Categorical((0.7, 0.2, 0.1)),
    wind=Normal(0.0, 1.0, cells=4),
    strength=Beta(1.0, 5.0, cells=4),
)


def test_discrete_strata_enumerate_every_value():
    strata = DISCRETE.strata()
    assert DISCRETE.n_strata == 6 and strata.shape == (6, 2)
    assert len({tuple(r) for r in strata}) == 6
    p = DISCRETE.stratum_p()
    np.testing.assert_allclose(p.sum(), 1.0, rtol=1e-12)
    for s, z in enumerate(strata):
        assert int(DISCRETE.stratum_index(jnp.asarray(z))) == s
        # a stratum's probability is p of its value
        np.testing.assert_allclose(p[s], np.exp(DISCRETE.log_p(jnp.asarray(z))), rtol=1e-5)
        np.testing.assert_allclose(
            DISCRETE.stratum_sample(jax.random.PRNGKey(s), jnp.asarray(s)), z
        )
    names = DISCRETE.stratum_names()
    assert len(set(names)) == 6
    assert names[0] == "payload=0" and names[5] == "payload=2+gust"


@pytest.mark.parametrize("family", [CAT, NORMAL, BETA, MIXED_SMALL], ids=lambda f: repr(f)[:12])
def test_stratum_p_sums_to_one(family):
    p = family.stratum_p()
    assert p.shape == (family.n_strata,) and np.all(p >= 0)
    np.testing.assert_allclose(p.sum(), 1.0, rtol=1e-10)


def _cell_p(dist, edges):
    return np.diff(dist.cdf(np.asarray(edges, np.float64)))


def test_stratum_p_are_the_cells_probabilities():
    np.testing.assert_allclose(
        BETA.stratum_p(), _cell_p(scipy.stats.beta(2.0, 20.0), np.linspace(0, 1, 25)), atol=1e-12
    )
    edges = np.concatenate([[-np.inf], np.linspace(-11.5, 12.5, 25)[1:-1], [np.inf]])
    cells = _cell_p(scipy.stats.norm(0.5, 2.0), edges)
    np.testing.assert_allclose(NORMAL.stratum_p(), np.kron(np.kron(cells, cells), cells))
    # member 0 varies fastest: the outer product taken with the last member outermost
    parts = [
        np.array([0.99, 0.01]),
        np.array([0.7, 0.2, 0.1]),
        _cell_p(scipy.stats.norm(), [-np.inf, -3.0, 0.0, 3.0, np.inf]),
        _cell_p(scipy.stats.beta(1.0, 5.0), [0.0, 0.25, 0.5, 0.75, 1.0]),
    ]
    exact = np.kron(np.kron(np.kron(parts[3], parts[2]), parts[1]), parts[0])
    np.testing.assert_allclose(MIXED_SMALL.stratum_p(), exact, rtol=1e-10, atol=1e-15)


def test_mixed_strata_are_consistent():
    ev = MIXED_SMALL
    assert ev.n_strata == 96 and ev.stratified
    strata = ev.strata()
    assert strata.shape == (96, 4)
    index = jax.jit(jax.vmap(ev.stratum_index))(jnp.asarray(strata))
    np.testing.assert_array_equal(index, np.arange(96))
    assert len(set(ev.stratum_names())) == 96
    # draws within a stratum fall in that stratum
    s = jnp.repeat(jnp.arange(96), 20)
    z = jax.jit(jax.vmap(ev.stratum_sample))(jax.random.split(jax.random.PRNGKey(7), s.size), s)
    np.testing.assert_array_equal(jax.jit(jax.vmap(ev.stratum_index))(z), s)


def _stratified(family, k, seed):
    """k draws from p within every stratum, shape (n_strata, k, size), and the strata's p."""
    s = jnp.repeat(jnp.arange(family.n_strata), k)
    keys = jax.random.split(jax.random.PRNGKey(seed), s.size)
    z = jax.jit(jax.vmap(family.stratum_sample))(keys, s)
    return np.asarray(z, np.float64).reshape(family.n_strata, k, -1), family.stratum_p()


def _check_stratified(values, p, exact, what):
    """values: h(z), shape (n_strata, k)."""
    k = values.shape[1]
    estimate = (p * values.mean(axis=1)).sum()
    se = math.sqrt((p**2 * values.var(axis=1, ddof=1) / k).sum())
    assert se > 0, what
    _within(estimate, exact, se, what)


def test_beta_stratified_sampling_is_unbiased():
    z, p = _stratified(BETA, 2000, 20)
    edges = BETA.edges()
    x = (z[:, :, 0] + 1.0) / 4.0
    assert np.all((x >= edges[:-1, None] - 1e-5) & (x <= edges[1:, None] + 1e-5))
    a, b = 2.0, 20.0
    for h, exact, what in (
        (lambda x: -1.0 + 4.0 * x, -1.0 + 4.0 * a / (a + b), "E z"),
        (lambda x: x**2, a * (a + 1) / ((a + b) * (a + b + 1)), "E x^2"),
        (np.log, scipy.special.digamma(a) - scipy.special.digamma(a + b), "E log x"),
        (lambda x: (x > 0.2).astype(float), scipy.stats.beta.sf(0.2, a, b), "P(x > 0.2)"),
    ):
        _check_stratified(h(x), p, exact, what)


def _mixed_closed_forms(z: np.ndarray) -> list[tuple[np.ndarray, float, str]]:
    """Functions of the mixed product's z (n_strata, k, 4) with their exact means under p."""
    gust, payload, wind, strength = (z[:, :, i] for i in range(4))
    e_s2 = 1.0 * 2.0 / (6.0 * 7.0)  # E strength^2 for Beta(1, 5)
    return [
        (wind**2 + strength, 1.0 + 1.0 / 6.0, "wind^2 + strength"),
        ((payload == 2) * np.exp(wind), 0.1 * math.exp(0.5), "[payload=2] e^wind"),
        (gust + strength * wind, 0.01, "gust + strength wind"),
        ((1 - gust) * strength**2 * np.cos(wind), 0.99 * e_s2 * math.exp(-0.5), "cos"),
        ((payload == 1) * (wind > 1.0), 0.2 * scipy.stats.norm.sf(1.0), "[payload=1, wind>1]"),
        (np.exp(-wind), math.exp(0.5), "e^-wind"),
    ]


def test_mixed_product_stratified_sampling_is_unbiased():
    z, p = _stratified(MIXED_SMALL, 400, 21)
    for values, exact, what in _mixed_closed_forms(z):
        _check_stratified(values, p, exact, what)


def test_beyond_max_strata_only_the_discrete_values_are_strata():
    """MIXED's cells would make 3456 strata: its 6 discrete values are the strata and the
    continuous members are drawn from p within each; the stratified estimate stays unbiased."""
    assert MIXED.stratified and MIXED.n_strata == 6
    assert MIXED.stratum_names() == (
        "payload=0",
        "gust+payload=0",
        "payload=1",
        "gust+payload=1",
        "payload=2",
        "gust+payload=2",
    )
    z, p = _stratified(MIXED, 2000, 22)
    for values, exact, what in _mixed_closed_forms(z):
        _check_stratified(values, p, exact, what)
    index = jax.vmap(MIXED.stratum_index)(jnp.asarray(z.reshape(-1, 4), jnp.float32))
    np.testing.assert_array_equal(index, np.repeat(np.arange(6), 2000))


def test_products_beyond_max_strata_draw_from_p():
    ev = Product(w=Normal(0.0, 1.0, shape=(2,)))
    assert ev.members["w"].n_strata == 576 > MAX_STRATA
    assert ev.n_strata == 1 and not ev.stratified
    np.testing.assert_array_equal(ev.stratum_p(), [1.0])
    assert ev.stratum_names() == ("all",)
    keys = jax.random.split(jax.random.PRNGKey(8), N_SAMPLES)
    z = np.asarray(jax.vmap(ev.stratum_sample, (0, None))(keys, jnp.asarray(0)), np.float64)
    assert int(ev.stratum_index(jnp.asarray(z[0]))) == 0
    for i in range(2):
        _check_continuous(z[:, i], scipy.stats.norm(0.0, 1.0), f"w[{i}]")
    assert abs(np.corrcoef(z.T)[0, 1]) < 4 / math.sqrt(N_SAMPLES)


# --- 3. importance weighting is unbiased ------------------------------------------------------

SMALL = Product(a=Categorical((0.85, 0.1, 0.05)), b=Bernoulli(0.05))
C = np.array(
    [[1.0, -2.0, 0.5], [3.0, 1.0, -1.0], [-20.0, 5.0, 2.0], [10.0, 0.0, 4.0], [0.0, 30.0, -8.0]]
    + [[50.0, -40.0, 20.0]]
)
SIGMA = np.array([1.0, 2.0, 5.0, 3.0, 10.0, 20.0])


def _weighted(ev, psi, g, n, seed):
    """w and g(z, noise) for z ~ f_psi."""

    @jax.jit
    def draw(key, psi):
        k_z, k_g = jax.random.split(key)
        z = jax.vmap(ev.sample_f, (0, None))(jax.random.split(k_z, n), psi)
        w = jax.vmap(lambda z: importance_weight(ev.log_p(z), ev.log_f(psi, z)))(z)
        return w, jax.vmap(g)(z, jax.random.normal(k_g, (n, 3)))

    w, gs = draw(jax.random.PRNGKey(seed), psi)
    return np.asarray(w, np.float64), np.asarray(gs, np.float64)


def _agree(estimate, exact, exact_var=0.0):
    """|z-scores| of the sample mean of ``estimate`` (n, 3) against ``exact``."""
    se = np.sqrt(estimate.var(axis=0, ddof=1) / len(estimate) + exact_var)
    return np.abs(estimate.mean(axis=0) - exact) / se


def test_weighted_mean_is_unbiased_by_exact_enumeration():
    ev = SMALL
    assert ev.n_strata == 6
    psi = ev.project(
        jnp.asarray([*np.log([0.2, 0.3, 0.5]), scipy.special.logit(0.6)], jnp.float32), 1e-3
    )
    strata = jnp.asarray(ev.strata())
    p = ev.stratum_p()
    f = np.exp(np.asarray(jax.vmap(ev.log_f, (None, 0))(psi, strata), np.float64))
    w_s = np.asarray(
        jax.vmap(lambda z: importance_weight(ev.log_p(z), ev.log_f(psi, z)))(strata), np.float64
    )
    np.testing.assert_allclose(f.sum(), 1.0, rtol=1e-5)
    np.testing.assert_allclose(f * w_s, p, rtol=1e-5)
    exact = p @ C

    def g(z, noise):
        s = ev.stratum_index(z)
        return jnp.asarray(C, jnp.float32)[s] + jnp.asarray(SIGMA, jnp.float32)[s] * noise

    w, gs = _weighted(ev, psi, g, N_SAMPLES, 30)
    z_weighted = _agree(w[:, None] * gs, exact)
    assert np.all(z_weighted < 4), z_weighted
    z_plain = _agree(gs, exact)
    assert np.max(z_plain) > 5, z_plain  # power: without the weights it is badly off


def _g_mixed(z, noise):
    gust, payload, wind, strength = z[0], z[1], z[2], z[3]
    mean = jnp.stack(
        [
            wind**2 + 10.0 * gust,
            jnp.where(jnp.round(payload) == 2, jnp.exp(0.5 * wind), 0.0) + strength,
            strength * wind + 5.0 * gust * (payload == 1),
        ]
    )
    return mean + (1.0 + strength) * noise


@pytest.mark.slow
def test_weighted_mean_is_unbiased_with_continuous_members():
    ev = MIXED
    n_f, n_p = N_SAMPLES, 200000
    w_p, g_p = _weighted(ev, ev.psi_true(), _g_mixed, n_p, 40)
    np.testing.assert_allclose(w_p, 1.0, rtol=1e-5)
    exact, exact_var = g_p.mean(axis=0), g_p.var(axis=0, ddof=1) / n_p
    psi = ev.project(
        jnp.asarray(
            [0.0, *np.log([0.2, 0.3, 0.5]), 1.0, math.log(2.0), math.log(0.5), 0.0], jnp.float32
        ),
        1e-3,
    )
    w, g = _weighted(ev, psi, _g_mixed, n_f, 41)
    _within(w.mean(), 1.0, w.std(ddof=1) / math.sqrt(n_f), "E_f w")
    z_weighted = _agree(w[:, None] * g, exact, exact_var)
    assert np.all(z_weighted < 4), z_weighted
    z_plain = _agree(g, exact, exact_var)
    assert np.max(z_plain) > 5, z_plain


# --- 4. the secondary optimisation's closed-form optimum ----------------------------------------

P_OPT = (0.9, 0.08, 0.02)
SIGMA_OPT = np.array([1.0, 10.0, 100.0])
EV_OPT = Product(x=Categorical(P_OPT))
SEEDS = 32


def _optimise(key, steps, q_min=1e-3):
    """One run of the secondary optimisation from psi_init, as train.py does it (batch of 1)."""
    opt = optax.adam(lambda t: 0.05 / jnp.sqrt(1.0 + t / 100.0))
    psi = EV_OPT.psi_init(0.5, q_min)
    sigma = jnp.asarray(SIGMA_OPT, jnp.float32)

    def body(carry, k):
        psi, state = carry
        k_z, k_g = jax.random.split(k)
        z = EV_OPT.sample_f(k_z, psi)
        g = sigma[EV_OPT.stratum_index(z)] * jax.random.normal(k_g, (4,))
        w = importance_weight(EV_OPT.log_p(z), EV_OPT.log_f(psi, z))
        grad = trace_cov_grad(w[None], jnp.sum(g**2)[None], EV_OPT.grad_log_f(psi, z)[None])
        psi, state = secondary_optimisation(opt, state, psi, grad, EV_OPT, q_min)
        return (psi, state), EV_OPT.report(psi)

    _, q = jax.lax.scan(body, (psi, opt.init(psi)), jax.random.split(key, steps))
    return q


def test_secondary_optimisation_reaches_the_trace_minimising_categorical():
    """Minimising sum_k p_k^2 E||g||^2|k / f_k over the simplex gives f*_k proportional to
    p_k sqrt(E||g||^2|k) = 2 p_k sigma_k (Owen 2013, ch. 9)."""
    f_star = np.array(P_OPT) * SIGMA_OPT / (np.array(P_OPT) @ SIGMA_OPT)
    np.testing.assert_allclose(EV_OPT.report(EV_OPT.psi_init(0.5, 1e-3)), [1 / 3] * 3, rtol=1e-5)
    keys = jax.random.split(jax.random.PRNGKey(50), SEEDS)
    q = jax.jit(jax.vmap(lambda k: _optimise(k, 20000)))(keys)
    final = np.asarray(q[:, -2000:].mean(axis=1), np.float64)
    se = final.std(axis=0, ddof=1) / math.sqrt(SEEDS)
    assert np.all(np.abs(final.mean(axis=0) - f_star) < 4 * se), (final.mean(0), f_star, se)
    # and the test has power: the start (uniform) and p are far away
    assert np.all(np.abs(final.mean(axis=0) - np.array(P_OPT)) > 0.1)
    assert np.max(np.abs(final.mean(axis=0) - 1 / 3)) > 0.1


def test_a_member_of_one_cell_adds_no_label_to_the_strata():
    """The helicopter's wind (Normal, one cell) next to its gust flag: strata calm and gust."""
    ev = Product(wind=Normal(0.0, 0.2, shape=(2,), cells=1), gust=Bernoulli(0.01, ("calm", "gust")))
    assert ev.n_strata == 2 and ev.stratum_names() == ("calm", "gust")
    np.testing.assert_allclose(ev.stratum_p(), [0.99, 0.01])


def test_an_uncontrolled_variable_is_always_drawn_from_p():
    """Uncontrolled(Normal): no proposal parameters, f = p for it (its weight factor is 1), its
    draws follow p under any psi, and only the other members are learned and reported."""
    from offer.envvars import Uncontrolled, importance_weight

    ev = Product(wind=Uncontrolled(Normal(0.0, 0.2, shape=(2,))), gust=Bernoulli(0.01))
    assert ev.psi_size == 1 and ev.report_names() == ("gust",)
    psi = ev.psi_init(0.5, 1e-3)
    keys = jax.random.split(jax.random.PRNGKey(3), N_SAMPLES)
    z = np.asarray(jax.vmap(ev.sample_f, (0, None))(keys, psi), np.float64)
    for i in range(2):
        _check_continuous(z[:, i], scipy.stats.norm(0.0, 0.2), f"wind[{i}]")
    w = jax.vmap(lambda z: importance_weight(ev.log_p(z), ev.log_f(psi, z)))(jnp.asarray(z))
    np.testing.assert_allclose(w, np.where(z[:, 2] > 0.5, 0.01 / 0.5, 0.99 / 0.5), rtol=1e-5)
    assert ev.grad_log_f(psi, jnp.asarray(z[0])).shape == (1,)
    assert ev.describe()["variables"]["wind"]["uncontrolled"] is True
    flagged = Product(gust=Uncontrolled(Bernoulli(0.01, ("calm", "gust")))).with_p(gust=0.05)
    member = flagged.members["gust"]
    assert isinstance(member, Uncontrolled) and member.variable.p == 0.05
    assert member.variable.labels == ("calm", "gust")
